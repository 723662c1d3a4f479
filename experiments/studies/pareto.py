"""Study `pareto`: the mass-performance front of CU and UU over the mass weight a.

At each a of a log grid, CU (box 0.5 <= xi <= 1.5, projected Gauss-Newton) and UU
(xi >= 0.05 only, projected BFGS) are optimized, each set as one chain warm-started from
its neighbouring a, **from the largest a down**: at a = 100 per kg the mass term (~400
at the uniform beam's 4 kg) dominates, so the first optimum is a light beam that is easy
to reach from the uniform start; each smaller a then adds mass to the previous optimum
step by step. The other direction would start UU at a = 0.01, where J is nearly flat along
the mass ray (a = 0 has no finite minimizer at all), on a long and ill-conditioned way
out. UU at a = 0 is run too, from the uniform start with the mass-ray stop (the sweep's
case 7), to show the contrast; and CU at a = 0 (case 1) ends the CU chain.

    python -m experiments.studies pareto [--quick]
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from distributed import Client

import csid_jax as cj

from ..engine.tasks import Run, mapping
from ..paper import DEFAULT_OPTIMIZER
from ._common import StudySettings, optimize, save_figure, write_outputs

NAME = "pareto"
SETS = ("CU", "UU")
FLOOR = 0.05  # UU's area floor (csid_jax.ConstraintSet's default xi_floor)
# A line through 2 points in log-log fits exactly and tests nothing: a power law needs 3.
MIN_FIT_POINTS = 3
FULL_MAX_ITER = 250  # the full version's iteration limit per optimization


@dataclasses.dataclass(frozen=True)
class Plan:
    """What the study runs: its `name`, the mass weights a (per kg, largest first), the
    optimizer's gtol and iteration limit, and `overrides`: Scenario fields set on the base
    spacecraft."""

    name: str
    weights: tuple[float, ...]
    gtol: float = 1e-3
    max_iter: int = FULL_MAX_ITER
    overrides: dict = dataclasses.field(default_factory=dict)


PLANS = {
    "full": Plan(
        "full", tuple(float(f"{v:.6g}") for v in np.logspace(2, -2, 9))
    ),  # 100, 31.6, ..., 0.01
    "quick": Plan("quick", (100.0, 1.0, 0.01), max_iter=60),
}


def converged(p: dict | None) -> bool:
    """Whether the run of point `p` stopped on the gradient tolerance (an optimum);
    the front's findings rest on these points only."""
    return p is not None and p["reason"] == cj.StopReason.GRADIENT_TOLERANCE


def key(constraints: str, a: float) -> str:
    return f"{constraints}-a{a:g}"


def runs_of(settings: StudySettings, plan: Plan) -> list[Run]:
    """Both chains (largest a first, each after the previous a), CU at a = 0 at the end
    of its chain, and UU at a = 0 from the uniform start."""
    gamma0 = tuple(float(v) for v in np.asarray(cj.initial_design("uniform")))

    def one(constraints, a, previous, **more):
        return Run(
            key(constraints, a),
            mapping(settings.scenario, mass_weight=a, **plan.overrides),
            constraints,
            gamma0 if previous is None else None,
            after=previous,
            optimizer=DEFAULT_OPTIMIZER[constraints],
            gtol=plan.gtol,
            max_iter=plan.max_iter,
            **more,
        )

    out = []
    for constraints in SETS:
        previous = None
        for a in plan.weights:
            out.append(one(constraints, a, previous))
            previous = out[-1].key
        if constraints == "CU":
            out.append(one("CU", 0.0, previous))  # case 1 (a = 0, bounded by the box)
    # UU without a mass term: the sweep's case 7 (uniform start, the mass-ray stop).
    return [*out, one("UU", 0.0, None, mass_ray_stop=True)]


def power_law(weights, masses) -> dict | None:
    """Least-squares fit of log M = log C + p log a; None with fewer than
    `MIN_FIT_POINTS` (3) points. Also the local exponents between neighbouring a and the
    largest residual, to judge whether it is a power law."""
    a, m = np.asarray(weights, dtype=float), np.asarray(masses, dtype=float)
    if a.size < MIN_FIT_POINTS:
        return None
    x, y = np.log(a), np.log(m)
    p, c = np.polyfit(x, y, 1)
    residual = y - (c + p * x)
    order = np.argsort(a)
    local = np.diff(y[order]) / np.diff(x[order])
    return {
        "exponent": float(p),
        "coefficient": float(math.exp(c)),
        "max_log_residual": float(np.max(np.abs(residual))),
        "local_exponents": [float(v) for v in local],
        "a_range": [float(a.min()), float(a.max())],
    }


def run(client: Client, settings: StudySettings, plan: Plan) -> list[Path]:
    start = time.perf_counter()
    results = optimize(client, settings, runs_of(settings, plan), f"{NAME}: optimization")

    def point(constraints, a):
        r = results.get(key(constraints, a))
        if r is None:
            return None
        f, xi = r.final, np.asarray(r.final["xi"])
        return {
            "a": a,
            "beam_mass": f["beam_mass"],
            "integral": f["Jf"] - a * f["beam_mass"],  # J less a M_B
            "J": f["Jf"],
            "xi": f["xi"],
            "gains": f["gains"],
            "at_floor": int(np.sum(xi <= FLOOR * (1 + 1e-9)))
            if constraints == "UU"
            else int(np.sum(xi <= 0.5 + 1e-9)),
            "at_ceiling": 0 if constraints == "UU" else int(np.sum(xi >= 1.5 - 1e-9)),
            "iterations": f["iterations"],
            "reason": f["reason"],
            "pg_norm": f["pg_norm"],
            "elapsed": r.record["elapsed"],
            "J0": f["J0"],
        }

    data = {
        "study": NAME,
        "mode": plan.name,
        "weights": list(plan.weights),
        "gtol": plan.gtol,
        "max_iter": plan.max_iter,
        "overrides": dict(plan.overrides),
        "optimizers": {c: DEFAULT_OPTIMIZER[c] for c in SETS},
        "chain": "largest a first; each a warm-started from the previous (larger) a's optimum",
        "scenario_source": settings.scenario_source,
        "fronts": {c: [p for a in plan.weights if (p := point(c, a)) is not None] for c in SETS},
        "a_zero": {c: point(c, 0.0) for c in SETS},
        "failures": list(settings.failures),
        "wall_s": time.perf_counter() - start,
        "workers": len(client.scheduler_info().get("workers", {})),
    }
    return outputs(settings, data)


def outputs(settings: StudySettings, data: dict) -> list[Path]:
    """From the study's `data` (its fronts and runs): the analysis of the fronts (into
    `data`), the figures, `pareto.json` and `pareto.md`; **returns** the paths written."""
    data.update(_analysis(data["fronts"], settings.scenario.n_sections))
    written = _figures(settings, data) if data["fronts"]["CU"] or data["fronts"]["UU"] else []
    return write_outputs(settings, NAME, data, _markdown(data, settings)) + written


def _analysis(fronts: dict, n: int) -> dict:
    """From the converged points only (the others are no optima): whether M_B*(a) is
    non-increasing in a along each front (to 0.1 %; None with fewer than 2 converged
    points), and power-law fits of UU's M_B*(a) (None with fewer than 3 points): over
    every a whose optimum is not all at the floor, and over a <= 1 (the small-a end, where
    the set of floored sections has settled). `unconverged`: the a of the other points."""
    monotone = {}
    for c, front in fronts.items():
        front = [p for p in front if converged(p)]
        masses = [p["beam_mass"] for p in front]
        drops = [
            (front[i]["a"], front[i + 1]["a"], masses[i] - masses[i + 1])
            for i in range(len(masses) - 1)
            if masses[i + 1] < masses[i] * (1 - 1e-3)
        ]
        monotone[c] = {
            "non_increasing_in_a": None if len(front) < 2 else not drops,
            "violations": drops,
        }
    interior = [p for p in fronts.get("UU", []) if p["at_floor"] < n and converged(p)]
    small = [p for p in interior if p["a"] <= 1.0]
    return {
        "unconverged": {
            c: [p["a"] for p in front if not converged(p)] for c, front in fronts.items()
        },
        "monotone": monotone,
        "uu_power_law": power_law([p["a"] for p in interior], [p["beam_mass"] for p in interior]),
        "uu_power_law_small_a": power_law([p["a"] for p in small], [p["beam_mass"] for p in small]),
    }


def _plot_front(ax, c, marker, pts, x, y, label):
    """One set's front: a line through every point, the converged points filled, the
    others open, with a legend entry of their own (they are no optima)."""
    (line,) = ax.loglog([x(p) for p in pts], [y(p) for p in pts], "-", lw=1)
    done = [p for p in pts if converged(p)]
    other = [p for p in pts if not converged(p)]
    if done:
        ax.loglog(
            [x(p) for p in done], [y(p) for p in done], marker, color=line.get_color(), label=label
        )
    else:
        line.set_label(label)
    if other:
        reasons = ", ".join(sorted({p["reason"] for p in other}))
        ax.loglog(
            [x(p) for p in other],
            [y(p) for p in other],
            marker,
            color=line.get_color(),
            mfc="none",
            ms=8,
            mew=1.5,
            label=f"{c}, a > 0: not converged ({reasons})",
        )


def _zero_label(c: str, p: dict) -> tuple[str, bool]:
    """The legend text of a set's a = 0 run, and whether its run supports it (False:
    drawn open)."""
    name = f"{c}, a = 0" + (" (case 1)" if c == "CU" else "")
    if c == "UU" and p["reason"] == cj.StopReason.NO_FINITE_MINIMIZER:
        return f"{name}: stopped, no finite minimizer", True
    if converged(p):
        return name, True
    return f"{name}: not converged ({p['reason']})", False


def _figures(settings, data):
    import matplotlib.pyplot as plt

    out = []
    fig, ax = plt.subplots(figsize=(7.5, 5))
    for c, marker in (("CU", "o"), ("UU", "s")):
        pts = data["fronts"][c]
        if not pts:
            continue
        _plot_front(
            ax, c, marker, pts, lambda p: p["beam_mass"], lambda p: p["integral"], f"{c}, a > 0"
        )
        labelled = None
        for p in pts:
            # Label a point unless it sits on the last labelled one (CU's small-a end).
            if labelled is not None and abs(p["beam_mass"] / labelled - 1) < 0.05:
                continue
            labelled = p["beam_mass"]
            ax.annotate(
                f"a={p['a']:.3g}",
                (p["beam_mass"], p["integral"]),
                fontsize=7,
                textcoords="offset points",
                xytext=(4, 4 if c == "CU" else -10),
            )
    for c, marker in (("CU", "D"), ("UU", "X")):
        p = data["a_zero"][c]
        if p is None:
            continue
        label, solid = _zero_label(c, p)
        ax.loglog(
            [p["beam_mass"]],
            [p["integral"]],
            marker,
            ms=9,
            label=label,
            **({} if solid else {"mfc": "none"}),
        )
    ax.set_xlabel("beam mass M_B (kg)")
    ax.set_ylabel("integral index J - a M_B")
    ax.set_title("mass-performance front")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    out.append(save_figure(fig, settings, f"{NAME}_front.png"))

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for c, marker in (("CU", "o"), ("UU", "s")):
        pts = data["fronts"][c]
        if pts:
            _plot_front(
                ax, c, marker, pts, lambda p: p["a"], lambda p: p["beam_mass"], f"{c}: M_B*(a)"
            )
    for name, style in (("uu_power_law", "k:"), ("uu_power_law_small_a", "k--")):
        fit = data.get(name)
        if fit is None:
            continue
        a = np.logspace(math.log10(fit["a_range"][0]), math.log10(fit["a_range"][1]), 50)
        ax.loglog(
            a,
            fit["coefficient"] * a ** fit["exponent"],
            style,
            lw=1,
            label=f"UU fit, a {fit['a_range'][0]:.3g}-{fit['a_range'][1]:.3g}: "
            f"{fit['coefficient']:.3g} a^{fit['exponent']:.3f}",
        )
    p = data["a_zero"]["UU"]
    if p is not None:
        label, solid = _zero_label("UU", p)
        ax.axhline(
            p["beam_mass"],
            color="C3",
            ls="--" if solid else ":",
            lw=1,
            label=f"{label}: {p['beam_mass']:.3g} kg when stopped",
        )
    ax.set_xlabel("mass weight a (per kg)")
    ax.set_ylabel("optimal beam mass M_B* (kg)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    out.append(save_figure(fig, settings, f"{NAME}_mass.png"))
    return out


def _points(points: list[dict]) -> str:
    return ", ".join(f"{p['a']:.3g}" for p in points)


def _findings(data, settings) -> list[str]:
    """The findings' lines, each resting only on the runs that support it: the fronts'
    on their converged points (3 at least for a fit), UU at a = 0's on its mass-ray
    stop; where the runs do not support one, a line says so."""
    n = settings.scenario.n_sections
    fronts, zero = data["fronts"], data["a_zero"]
    uniform = float(cj.beam_mass(np.ones(n), settings.scenario))
    done = {c: [p for p in fronts[c] if converged(p)] for c in SETS}
    lines = []
    for c in SETS:
        other = [p for p in fronts[c] if not converged(p)]
        if other:
            lines.append(
                f"- **{c} did not converge** at a = "
                + ", ".join(
                    f"{p['a']:.3g} ('{p['reason']}' after {p['iterations']} iterations)"
                    for p in other
                )
                + ": those points are no optima (open markers in the figures), and no finding below rests on them"
                + (
                    f"; the full version allows {FULL_MAX_ITER} iterations."
                    if data["mode"] != "full"
                    else "."
                )
            )
    uu, cu = done["UU"], done["CU"]
    if uu and len(uu) == len(fronts["UU"]):
        lines.append(
            f"- UU has a finite minimizer at every a > 0 of the grid ({len(uu)} values, each run stopped on the "
            f"gradient tolerance; J >= a M_B bounds it below and charges mass): M_B* grows from {uu[0]['beam_mass']:.3g} kg at "
            f"a = {uu[0]['a']:.3g} to {uu[-1]['beam_mass']:.3g} kg at a = {uu[-1]['a']:.3g} per kg (the uniform beam is "
            f"{uniform:.3g} kg)."
        )
    elif uu:
        lines.append(
            f"- UU converged to a minimizer only at a = {_points(uu)} (M_B* "
            + ", ".join(f"{p['beam_mass']:.3g}" for p in uu)
            + f" kg; the uniform beam is {uniform:.3g} kg): the runs at the other a do not show one."
        )
    elif fronts["UU"]:
        lines.append("- No UU run with a > 0 converged: these runs show no minimizer at any a.")
    interior = [p for p in uu if p["at_floor"] < n]
    for label, fit, points in (
        ("over every a", data["uu_power_law"], interior),
        (
            "at the small-a end, a <= 1",
            data.get("uu_power_law_small_a"),
            [p for p in interior if p["a"] <= 1.0],
        ),
    ):
        if fit is None:
            lines.append(
                f"- No power law is fitted to UU's M_B*(a) {label}: {len(points)} converged point(s) with an area off "
                f"the floor, fewer than the {MIN_FIT_POINTS} a fit needs (a line through 2 points fits exactly and tests "
                "nothing)."
            )
            continue
        lines.append(
            f"- UU's M_B*(a) {label} ({fit['a_range'][0]:.3g} to {fit['a_range'][1]:.3g}): least squares in log-log "
            f"gives {fit['coefficient']:.3g} a^{fit['exponent']:.3f} kg, largest residual "
            f"{100 * (math.exp(fit['max_log_residual']) - 1):.2g} %; local exponents between neighbouring a, from the "
            "smallest a up: " + ", ".join(f"{v:.3f}" for v in fit["local_exponents"]) + "."
        )
    fit = data.get("uu_power_law_small_a") or data["uu_power_law"]
    if fit is not None and -1 < fit["exponent"] < 0:
        lines.append(
            f"- A power law M_B* ~ a^p with p = {fit['exponent']:.3f} is what an integral index falling as M_B^-q with "
            f"q = {-1 / fit['exponent'] - 1:.2f} gives (a M_B + C M_B^-q is least at M_B ~ a^(-1/(q+1))); at large a "
            "the exponent is smaller in size because more sections sit on the floor (column 'UU areas at floor')."
        )
    if len(cu) >= 2:
        against = (
            f", against UU's {uu[0]['integral']:.4g} to {uu[-1]['integral']:.4g}"
            if len(uu) >= 2
            else ""
        )
        lines.append(
            f"- CU's box caps the mass: M_B* from {cu[0]['beam_mass']:.3g} kg (a = {cu[0]['a']:.3g}) to "
            f"{cu[-1]['beam_mass']:.3g} kg (a = {cu[-1]['a']:.3g}; box limits {0.5 * uniform:.3g}-{1.5 * uniform:.3g} kg); "
            f"its integral index from {cu[0]['integral']:.4g} to {cu[-1]['integral']:.4g}{against}."
        )
    for c in SETS:
        m = data["monotone"][c]
        if m["non_increasing_in_a"] is None:
            lines.append(
                f"- {c}: whether M_B* is monotone in a is not judged: fewer than 2 converged points."
            )
        elif m["non_increasing_in_a"]:
            lines.append(
                f"- {c}: M_B* is non-increasing in a along the converged front (to 0.1 %)."
            )
        else:
            lines.append(
                f"- {c}: M_B* is NOT monotone in a: "
                + "; ".join(
                    f"from a = {x:.3g} to {y:.3g} it falls by {d:.3g} kg"
                    for x, y, d in m["violations"]
                )
            )
    if zero["UU"] is not None:
        p = zero["UU"]
        head = (
            f"- UU at a = 0 (uniform start, projected BFGS with the mass-ray stop): '{p['reason']}' after "
            f"{p['iterations']} iterations, at M_B = {p['beam_mass']:.3g} kg and J = {p['J']:.4g}"
        )
        if p["reason"] == cj.StopReason.NO_FINITE_MINIMIZER:
            every = uu and len(uu) == len(fronts["UU"])
            lines.append(
                head
                + ", where J still falls as the areas are scaled up: without a mass term it has no finite minimizer"
                + (", while every a > 0 above converged to one." if every else ".")
            )
        else:
            lines.append(
                head
                + ": the mass-ray stop did not fire, so this run does not show whether J has a finite minimizer "
                "without a mass term."
            )
    if zero["CU"] is not None:
        p = zero["CU"]
        lines.append(
            f"- CU at a = 0 (case 1): M_B = {p['beam_mass']:.3g} kg, J = {p['J']:.5g}, '{p['reason']}'"
            + ("." if converged(p) else ": not converged, no optimum.")
        )
    return lines


def _markdown(data, settings) -> str:
    n = settings.scenario.n_sections
    fronts, zero = data["fronts"], data["a_zero"]
    lines = [
        "### Pareto: the mass-performance front",
        "",
        f"Version: {data['mode']}. Base spacecraft: {data['scenario_source']} (its weights w_Q, w_R, w_S; "
        f"t_m = {data['overrides'].get('slew_time', float(settings.scenario.slew_time)):g} s). "
        "Mass weights a = " + ", ".join(f"{a:.3g}" for a in data["weights"]) + " per kg. "
        "CU (0.5 <= xi <= 1.5) with projected Gauss-Newton, UU (xi >= 0.05 only) with projected BFGS, "
        f"gtol {data['gtol']:g}, at most {data['max_iter']} iterations. Each set is one chain **from the largest a "
        "down**, each a warm-started from the previous optimum (the first from the uniform start): at large a the mass "
        "term dominates and the light optimum is easy to reach; each smaller a then adds mass to a nearby design, "
        "instead of starting UU where J is nearly flat along the mass ray. The integral index is J - a M_B.",
        "",
        "| a (per kg) | CU M_B (kg) | CU J - a M_B | CU J | CU it., stop | UU M_B (kg) | UU J - a M_B | UU J | UU it., stop | UU areas at floor |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    by_a = {c: {p["a"]: p for p in fronts[c]} for c in SETS}

    def cells(p, uu=False):
        if p is None:
            return "FAILED | - | - | -" + (" | -" if uu else "")
        out = f"{p['beam_mass']:.4g} | {p['integral']:.5g} | {p['J']:.5g} | {p['iterations']}, {p['reason']}"
        return out + (f" | {p['at_floor']}/{n}" if uu else "")

    for a in data["weights"] + [0.0]:
        cu = by_a["CU"].get(a) if a else zero["CU"]
        uu = by_a["UU"].get(a) if a else zero["UU"]
        lines.append(f"| {a:.3g} | {cells(cu)} | {cells(uu, True)} |")
    lines += ["", "**Findings.**", "", *_findings(data, settings)]
    lines += [
        "",
        f"![front]({NAME}_front.png) ![optimal mass]({NAME}_mass.png)",
        "",
        "Commands: `python -m experiments.studies pareto` (this full version: a = 100 down to 0.01 per kg, 9 values) and "
        "`python -m experiments.studies pareto --quick` (a = 100, 1, 0.01). "
        f"This {data['mode']} run took {data['wall_s']:.0f} s on {data['workers']} Dask worker(s); "
        "the optimizations' own wall times are in `pareto.json` (`elapsed`).",
    ]
    if data["failures"]:
        lines += ["", "Failures:", ""] + [f"- {f}" for f in data["failures"]]
    return "\n".join(line for line in lines if line is not None) + "\n"
