"""Study `orbit`: when do orbital dynamics change the optimal design?

For each slew time t_m (t_f = 3 t_m) the weights are recalibrated on the uniform start in
orbit (`csid_jax.calibrate_weights` at `initial_design("uniform")`: xi = 1, the paper's
Table 2 gains; each integral term 111.73 / 3 there), and cases 1 (CU, a = 0) and 10 (CU,
a = 0.1 per kg) are optimized from the uniform start twice with those same weights: with
the orbit and without it (mu = 0). Each optimum is then flown in both worlds: the cost of
ignoring the orbit is J_orbit(design optimized without orbit) - J_orbit(design optimized
with orbit).

    python -m experiments.studies orbit [--quick]
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from distributed import Client

import csid_jax as cj

from ..engine.tasks import Run, evaluate, mapping
from ..paper import LAYOUT, MASS_WEIGHT
from ._common import StudySettings, compute, optimize, save_figure, write_outputs

NAME = "orbit"
CASES = {"1": MASS_WEIGHT["no_mass"], "10": MASS_WEIGHT["full"]}  # case -> a, per kg
WORLDS = ("orbit", "no-orbit")
THRESHOLD = 0.01  # "the designs differ": some variable differs by more than 1 % (relative)


@dataclasses.dataclass(frozen=True)
class Plan:
    """What the study runs: its `name`, the slew times t_m (s; t_f = 3 t_m), the cases
    (of `CASES`), and the optimizer's gtol and iteration limit."""

    name: str
    slew_times: tuple[float, ...]
    cases: tuple[str, ...] = tuple(CASES)
    gtol: float = 1e-3
    max_iter: int = 200


PLANS = {
    "full": Plan("full", (60.0, 120.0, 300.0, 600.0, 1200.0)),
    "quick": Plan("quick", (60.0, 120.0), ("1",), max_iter=40),
}


def slew_physics(spec: dict) -> dict:
    """The task of one slew time: the weights calibrated on the uniform start in the
    world of `spec["scenario"]` (the orbit), the reference torque T* = 4 dTheta I* / t_m^2 and the
    gravity-gradient torque scale 3/2 n^2 (I* - J3) (I* the uniform rigid spacecraft's
    in-plane inertia about its mass centre, J3 the hub's own: I* - J3 is the inertia of
    the mass spread along the beam axis, the part the gravity gradient acts on; the torque
    is this times sin 2 Theta, largest at the start's 45 degrees)."""
    scenario = cj.scenario_from_mapping(spec["scenario"], "orbit study")
    n = scenario.n_sections
    calibrated = cj.calibrate_weights(scenario, np.asarray(cj.initial_design("uniform")))
    uniform = cj.beam_model(np.ones(n), scenario)
    inertia = float(cj.rigid_inertia(uniform, scenario))
    rate2 = float(scenario.mu) / float(scenario.orbit_radius) ** 3
    # The uniform beam: what reference = "design" (a scenario file's default) needs.
    t_star = float(cj.reference_torque_amplitude(scenario, uniform))
    t_gg = 1.5 * rate2 * (inertia - float(scenario.hub_inertia))
    t_final = float(scenario.t_final)
    return {
        "t_m": float(scenario.slew_time),
        "t_f": t_final,
        "w_q": float(calibrated.w_q),
        "w_r": float(calibrated.w_r),
        "w_s": float(calibrated.w_s),
        "I_star": inertia,
        "orbital_rate": math.sqrt(rate2),
        "orbit_angle_over_tf": math.sqrt(rate2) * t_final,  # rad the local vertical turns
        "T_star": t_star,
        "T_gg": t_gg,
        "T_gg_over_T_star": t_gg / abs(t_star) if t_star else math.inf,
        "sin_2_theta0": math.sin(2 * float(scenario.theta0)),
    }


def _key(case: str, t_m: float, world: str) -> str:
    return f"case{case}-tm{t_m:g}-{world}"


def compare(xi_o, g_o, xi_n, g_n) -> dict:
    """How far the no-orbit optimum (xi_n, g_n) is from the orbit one (xi_o, g_o):
    areas absolute (|d xi|, xi being a ratio to the nominal area) and relative to the
    orbit optimum's area, gains relative to the orbit optimum's gain."""
    xi_o, g_o, xi_n, g_n = (np.asarray(v, dtype=float) for v in (xi_o, g_o, xi_n, g_n))
    dxi = np.abs(xi_n - xi_o)
    dxi_rel = dxi / np.abs(xi_o)
    dg_rel = np.abs(g_n - g_o) / np.abs(g_o)
    k, kr, j = int(np.argmax(dxi)), int(np.argmax(dxi_rel)), int(np.argmax(dg_rel))
    largest = max(float(dxi_rel[kr]), float(dg_rel[j]))
    return {
        "max_dxi_abs": float(dxi[k]),
        "max_dxi_abs_section": k + 1,
        "max_dxi_rel": float(dxi_rel[kr]),
        "max_dxi_rel_section": kr + 1,
        "max_dG_rel": float(dg_rel[j]),
        "max_dG_rel_gain": LAYOUT.gain_names[j],
        "dG_rel": [float(v) for v in dg_rel],
        "largest_relative_difference": largest,
        "differs": bool(largest > THRESHOLD),
    }


def run(client: Client, settings: StudySettings, plan: Plan) -> list[Path]:
    start = time.perf_counter()
    base = settings.scenario
    gamma0 = tuple(float(v) for v in np.asarray(cj.initial_design("uniform")))
    slew_times = list(plan.slew_times)
    worlds = [
        {
            "kind": "slew_physics",
            "scenario": mapping(base, slew_time=t, t_final=3 * t, mass_weight=0.0),
        }
        for t in slew_times
    ]
    physics = dict(zip(slew_times, compute(client, settings, slew_physics, worlds)))

    def world(t_m: float, case: str, name: str) -> dict:
        p = physics[t_m]
        overrides = {"w_q": p["w_q"], "w_r": p["w_r"], "w_s": p["w_s"], "mass_weight": CASES[case]}
        if name == "no-orbit":
            overrides["mu"] = 0.0
        return mapping(base, slew_time=t_m, t_final=3 * t_m, **overrides)

    runs = [
        Run(
            _key(case, t_m, name),
            world(t_m, case, name),
            "CU",
            gamma0,
            gtol=plan.gtol,
            max_iter=plan.max_iter,
        )
        # The longest slews first: Dask starts them first, so they do not finish last alone.
        for t_m in sorted(slew_times, reverse=True)
        for case in plan.cases
        for name in WORLDS
    ]
    results = optimize(client, settings, runs, f"{NAME}: optimization")

    # Each pair's two optima, each flown in both worlds.
    pairs = [
        (t_m, case)
        for t_m in slew_times
        for case in plan.cases
        if all(_key(case, t_m, w) in results for w in WORLDS)
    ]
    specs = [
        {
            "kind": "flight",
            "scenario": world(t_m, case, flown),
            "gamma": results[_key(case, t_m, design)].gamma,
        }
        for t_m, case in pairs
        for design in WORLDS
        for flown in WORLDS
    ]
    flights = iter(compute(client, settings, evaluate, specs))
    comparisons = []
    for t_m, case in pairs:
        # J[design][flown in]
        J = {d: {f: next(flights) for f in WORLDS} for d in WORLDS}
        for d in WORLDS:
            for f in WORLDS:
                if not J[d][f]["succeeded"]:
                    settings.failures.append(
                        f"{NAME}: case {case}, t_m = {t_m:g} s: the {d} optimum flown in the {f} world failed"
                    )
        go, gn = results[_key(case, t_m, "orbit")].final, results[_key(case, t_m, "no-orbit")].final
        row = {"t_m": t_m, "case": case, "mass_weight": CASES[case]}
        row.update(compare(go["xi"], go["gains"], gn["xi"], gn["gains"]))
        own_o, own_n = J["orbit"]["orbit"]["J"], J["no-orbit"]["no-orbit"]["J"]
        row.update(
            {
                "J_orbit_of_orbit_design": own_o,
                "J_orbit_of_no_orbit_design": J["no-orbit"]["orbit"]["J"],
                "J_no_orbit_of_no_orbit_design": own_n,
                "J_no_orbit_of_orbit_design": J["orbit"]["no-orbit"]["J"],
                "cost_of_ignoring_orbit": J["no-orbit"]["orbit"]["J"] - own_o,
                "cost_of_ignoring_orbit_rel": (J["no-orbit"]["orbit"]["J"] - own_o) / own_o,
                "cost_of_assuming_orbit_in_no_orbit_world": J["orbit"]["no-orbit"]["J"] - own_n,
                # A design flown in its own world gives its own optimizer's J back.
                "own_J_mismatch_rel": max(
                    abs(own_o - go["Jf"]) / abs(own_o), abs(own_n - gn["Jf"]) / abs(own_n)
                ),
                "num_steps_orbit": J["orbit"]["orbit"]["num_steps"],
                "num_steps_no_orbit": J["no-orbit"]["no-orbit"]["num_steps"],
                "flights": J,
            }
        )
        comparisons.append(row)
    first = {}
    for case in plan.cases:
        rows = [r for r in comparisons if r["case"] == case and r["differs"]]
        first[case] = min((r["t_m"] for r in rows), default=None)

    wall = time.perf_counter() - start
    workers = len(client.scheduler_info().get("workers", {}))
    data = {
        "study": NAME,
        "mode": plan.name,
        "slew_times": slew_times,
        "gtol": plan.gtol,
        "max_iter": plan.max_iter,
        "threshold": THRESHOLD,
        "cases": {
            c: {"constraints": "CU", "mass_weight": CASES[c], "start": "uniform"}
            for c in plan.cases
        },
        "optimizer": "gauss-newton",
        "scenario_source": settings.scenario_source,
        "physics": [physics[t] for t in slew_times],
        "runs": {
            r.key: {**results[r.key].final, "elapsed": results[r.key].record["elapsed"]}
            | {name: r.scenario[name] for name in ("mu", "mass_weight")}
            | {"t_m": r.scenario["slew_time"]}
            for r in runs
            if r.key in results
        },
        "comparisons": comparisons,
        "first_t_m_differing": first,
        "failures": list(settings.failures),
        "wall_s": wall,
        "workers": workers,
        "max_steps": settings.scenario.max_steps,
    }
    written = []
    if comparisons:
        written.append(_figure(settings, comparisons, physics))
    data["run_keys"] = [r.key for r in runs]
    markdown = _markdown(data)
    return write_outputs(settings, NAME, data, markdown) + written


def _figure(settings, comparisons, physics):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(14, 4))
    t = sorted(physics)
    axes[0].loglog(t, [physics[x]["T_gg_over_T_star"] for x in t], "ko-")
    axes[0].set_ylabel("3/2 n^2 (I* - J3) / T*")
    axes[0].set_title("gravity-gradient torque scale / slew torque")
    floor = 1e-9
    for case, style in (("1", "o-"), ("10", "s--")):
        rows = sorted((r for r in comparisons if r["case"] == case), key=lambda r: r["t_m"])
        if not rows:
            continue
        x = [r["t_m"] for r in rows]
        axes[1].loglog(
            x,
            [max(r["max_dxi_rel"], floor) for r in rows],
            style,
            label=f"case {case}: max |d xi| / xi",
        )
        axes[1].loglog(
            x,
            [max(r["max_dG_rel"], floor) for r in rows],
            style,
            label=f"case {case}: max |d G| / G",
        )
        cost = [max(100 * r["cost_of_ignoring_orbit_rel"], floor) for r in rows]
        axes[2].loglog(x, cost, style, label=f"case {case}")
    axes[1].axhline(THRESHOLD, color="grey", lw=0.8, ls=":", label="1 %")
    axes[1].set_ylabel("no-orbit optimum vs orbit optimum (relative)")
    axes[1].set_title("design difference")
    axes[2].set_ylabel("J_orbit(no-orbit design) / J_orbit(orbit design) - 1, %")
    axes[2].set_title(f"cost of ignoring the orbit (floored at {floor:g} %)")
    for ax in axes:
        ax.set_xlabel("slew time t_m (s), t_f = 3 t_m")
        ax.grid(True, which="both", alpha=0.3)
    axes[1].legend(fontsize=7)
    axes[2].legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, settings, f"{NAME}_design_difference.png")


def _markdown(data) -> str:
    mode = data["mode"]
    lines = [
        "### Orbit: when does the orbit change the optimal design?",
        "",
        f"Version: {mode}. Base spacecraft: {data['scenario_source']}. Slew times t_m = "
        + ", ".join(f"{t:g}" for t in data["slew_times"])
        + " s, t_f = 3 t_m. At each t_m the weights w_Q, w_R, w_S are **recalibrated on the uniform start in orbit** "
        '(`csid_jax.calibrate_weights` at `initial_design("uniform")`: xi = 1, the paper\'s Table 2 gains; each integral '
        "term 111.73/3 there) and the same weights serve the orbit and the no-orbit (mu = 0) optimization. "
        + "Optimized: "
        + " and ".join(f"case {c} (CU, a = {CASES[c]:g} per kg)" for c in data["cases"])
        + ", uniform start, projected Gauss-Newton, "
        f"gtol {data['gtol']:g} on the projected-gradient norm in scaled variables"
        + (
            " (tighter than the sweep's 1e-3, so that 1 % differences are resolved)"
            if data["gtol"] < 1e-3
            else ""
        )
        + f", at most {data['max_iter']} iterations.",
        "",
        "**The designs differ** when some variable differs by more than 1 % relative to the orbit optimum's value: "
        "an area |xi_noorbit - xi_orbit| / xi_orbit or a gain |G_noorbit - G_orbit| / G_orbit. "
        "The cost of ignoring the orbit is J_orbit(design optimized without orbit) - J_orbit(design optimized with orbit), "
        "both flown in the orbit world.",
        "",
        "| t_m (s) | w_Q | w_R | w_S | T* (N m) | 3/2 n^2 (I* - J3) (N m) | ratio | n t_f (rad) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in data["physics"]:
        lines.append(
            f"| {p['t_m']:g} | {p['w_q']:.4g} | {p['w_r']:.4g} | {p['w_s']:.4g} | {abs(p['T_star']):.4g} | "
            f"{p['T_gg']:.4g} | {p['T_gg_over_T_star']:.3g} | {p['orbit_angle_over_tf']:.3g} |"
        )
    lines += [
        "",
        f"I* = {data['physics'][0]['I_star']:.2f} kg m^2 (uniform rigid spacecraft), n = {data['physics'][0]['orbital_rate']:.4g} rad/s. "
        "T* falls as 1/t_m^2 while the gravity-gradient torque does not depend on t_m (it is this scale times sin 2 Theta, "
        "its largest at the start's 45 degrees), and over t_f the local vertical turns by n t_f.",
        "",
    ]
    for case in data["cases"]:
        rows = sorted((r for r in data["comparisons"] if r["case"] == case), key=lambda r: r["t_m"])
        lines += [
            f"**Case {case}** (a = {CASES[case]:g} per kg):",
            "",
            "| t_m (s) | max abs d xi (section) | max rel d xi (section) | max rel d G (gain) | J_orbit(orbit opt.) | "
            "J_orbit(no-orbit opt.) | cost of ignoring the orbit | % | J_no-orbit(no-orbit opt.) | J_no-orbit(orbit opt.) | differ > 1 % |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            lines.append(
                f"| {r['t_m']:g} | {r['max_dxi_abs']:.3g} (xi{r['max_dxi_abs_section']}) | {r['max_dxi_rel']:.3g} "
                f"(xi{r['max_dxi_rel_section']}) | {r['max_dG_rel']:.3g} ({r['max_dG_rel_gain']}) | "
                f"{r['J_orbit_of_orbit_design']:.6g} | {r['J_orbit_of_no_orbit_design']:.6g} | {r['cost_of_ignoring_orbit']:.3g} | "
                f"{100 * r['cost_of_ignoring_orbit_rel']:.3g} | {r['J_no_orbit_of_no_orbit_design']:.6g} | "
                f"{r['J_no_orbit_of_orbit_design']:.6g} | {'yes' if r['differs'] else 'no'} |"
            )
        lines.append("")
    lines += ["**Findings.**", ""]
    for case in data["cases"]:
        rows = sorted((r for r in data["comparisons"] if r["case"] == case), key=lambda r: r["t_m"])
        if not rows:
            continue
        last = rows[-1]
        first = data["first_t_m_differing"][case]
        lines.append(
            f"- Case {case}: at t_m = {last['t_m']:g} s the two optima differ by {last['max_dxi_abs']:.3g} in "
            f"xi{last['max_dxi_abs_section']} and by {100 * last['max_dG_rel']:.3g} % in {last['max_dG_rel_gain']}; "
            f"ignoring the orbit costs {last['cost_of_ignoring_orbit']:.3g} ({100 * last['cost_of_ignoring_orbit_rel']:.3g} %) of J_orbit. "
            + (
                f"The designs first differ by more than 1 % at t_m = {first:g} s."
                if first is not None
                else "They differ by less than 1 % in every variable at every t_m studied."
            )
            + " By t_m: the largest relative difference "
            + ", ".join(
                f"{r['t_m']:g} s: {100 * r['largest_relative_difference']:.2g} %" for r in rows
            )
            + "; cost of ignoring the orbit "
            + ", ".join(f"{100 * r['cost_of_ignoring_orbit_rel']:.2g} %" for r in rows)
            + "."
        )
    for case in data["cases"]:
        rows = sorted((r for r in data["comparisons"] if r["case"] == case), key=lambda r: r["t_m"])
        if rows:
            lines.append(
                f"- Case {case}: the orbit changes J itself far more than the design: each optimum in its own world, "
                "J_no-orbit / J_orbit - 1 = "
                + ", ".join(
                    f"{r['t_m']:g} s: {100 * (r['J_no_orbit_of_no_orbit_design'] / r['J_orbit_of_orbit_design'] - 1):.2g} %"
                    for r in rows
                )
                + " (the weights are the orbit world's, calibrated so that J_orbit = 111.73 at the uniform start)."
            )
    steps = {r["t_m"]: r["num_steps_orbit"] for r in data["comparisons"] if r["case"] == "1"}
    if steps:
        lines.append(
            "- Solver steps per flight (case 1's orbit optimum, in orbit): "
            + ", ".join(f"{t:g} s: {s}" for t, s in sorted(steps.items()))
            + f" (Scenario.max_steps = {data.get('max_steps', cj.Scenario().max_steps)})."
        )
    if data["comparisons"]:
        shortest = min(data["slew_times"])
        scatter = max(
            r["largest_relative_difference"] for r in data["comparisons"] if r["t_m"] == shortest
        )
        lines.append(
            f"- Resolution at gtol {data['gtol']:g}: at t_m = {shortest:g} s, where the orbit matters least, the two "
            f"independently optimized designs agree to {100 * scatter:.2g} % in every variable; this bounds the "
            "optimizer's own scatter, "
            + (
                "so differences of 1 % are resolved."
                if scatter < 0.25 * THRESHOLD
                else "which is NOT well below 1 %."
            )
        )
    mismatch = max((r["own_J_mismatch_rel"] for r in data["comparisons"]), default=float("nan"))
    lines.append(
        f"- Each optimum flown again in its own world gives its optimizer's J back to {mismatch:.1g} relative."
    )
    lines += [
        "",
        "Optimizations (J0 at the uniform start, the optimum's J, iterations, stop, projected-gradient norm, wall time):",
        "",
    ]
    lines += [
        "| run | J0 | J | beam mass (kg) | iterations | stop | pg norm | wall (s) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for k in data.get("run_keys", list(data["runs"])):
        r = data["runs"].get(k)
        if r is None:
            lines.append(f"| {k} | - | - | - | - | FAILED | - | - |")
            continue
        lines.append(
            f"| {k} | {r['J0']:.6g} | {r['Jf']:.6g} | {r['beam_mass']:.4g} | {r['iterations']} | {r['reason']} | "
            f"{r['pg_norm']:.2g} | {r['elapsed']:.0f} |"
        )
    lines += [
        "",
        f"![orbit study]({NAME}_design_difference.png)",
        "",
        "Commands: `python -m experiments.studies orbit` (the full version: t_m = 60, 120, 300, 600, 1200 s, cases 1 and 10) "
        "and `python -m experiments.studies orbit --quick` (t_m = 60, 120 s, case 1 only). "
        f"This {mode} run took {data['wall_s']:.0f} s on {data['workers']} Dask worker(s) (runs reused from an earlier "
        "invocation are not counted again).",
    ]
    if data["failures"]:
        lines += ["", "Failures:", ""] + [f"- {f}" for f in data["failures"]]
    return "\n".join(lines) + "\n"
