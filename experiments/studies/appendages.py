"""Study `appendages`: a hub with two mirrored solar-array wings and a boom, co-designed for
a 3-axis slew, against the one-beam spacecraft of the same beam mass.

- `appendages`: wings of 8 m along +-a2 (one set of 5 areas for the pair, a tip actuator
  each) and a 12 m boom along a1 (4 areas, no tip actuator), all of the paper's
  aluminium section, on a 300 kg hub of inertias 150/220/260 kg m^2 in a 500 km orbit,
  slewing 30 degrees about the hub axis (1, 1, 2) in 60 s (90 s in all);
- `one-beam`: the same hub with one 28 m beam of the same section along a1 (10 areas, a
  tip actuator): the same total length, so the same beam mass at the uniform design.

Both under CC (the box 0.5 .. 1.5 and the beam mass fixed at the uniform design's 5.6
kg: `csid_jax.ConstraintSet.mass_target` for the appendages, whose areas carry unequal
masses), from the uniform areas and the own-spacecraft starting gains, with the weights
of J calibrated once on the appendage spacecraft and used for both (so the two J's are
in the same units), `reference = "design"`. The question: how does the optimum share the
mass between the wings and the boom, and what do three appendages buy against one beam?

    python -m experiments.studies appendages [--quick]
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np
from distributed import Client

import csid_jax as cj

from ..engine.tasks import Run
from ._common import StudySettings, areas_figure, compute, optimize, save_figure, write_outputs

NAME = "appendages"
WING_LENGTH, BOOM_LENGTH = 8.0, 12.0
HUB = dict(hub_mass=300.0, hub_inertia_1=150.0, hub_inertia_2=220.0, hub_inertia=260.0)
MANOEUVRE = dict(
    slew_axis=(1.0, 1.0, 2.0),
    slew_angle=math.radians(30.0),
    slew_time=60.0,
    t_final=90.0,
    reference="design",
    n_modes=3,
    n_modes_out=2,
)


@dataclasses.dataclass(frozen=True)
class Plan:
    """The optimizer's gtol and iteration limit, the trajectory points saved per flight,
    and the tests' reductions: `scale` multiplies the manoeuvre's times (slew_time,
    t_final), `modes` (in-plane, out-of-plane per beam) and `elements_per_section`."""

    name: str
    gtol: float = 1e-3
    max_iter: int = 100
    points: int = 181
    scale: float = 1.0
    modes: tuple[int, int] = (3, 2)
    elements_per_section: int = 2


PLANS = {"full": Plan("full"), "quick": Plan("quick", max_iter=3, points=61)}


# Gains that the optimum no longer needs fall towards 0 (log G to -inf), where the
# Gauss-Newton curvature vanishes faster than the gradient: the Levenberg step limit caps
# those directions alone instead of shrinking the whole step with them. With most areas
# on their bounds under the mass target, the step's descent is judged by the gradient
# less its multiplier, as the active set is (`csid_jax.ProjectedGaussNewton`'s
# `step_limit` and `multiplier_descent`).
OPTIMIZER_OPTIONS = {"step_limit": "levenberg", "multiplier_descent": True}

THREE_D = True  # the CLI's banner: a 3-D study whatever --scenario says


def check(settings: StudySettings, plan: Plan) -> None:
    """The study flies its own two spacecraft: a `--scenario` file is refused."""
    if settings.scenario_path is not None:
        raise ValueError(
            f"the {NAME} study flies its own two spacecraft (experiments/studies/appendages.py); "
            "it takes no --scenario."
        )


def spacecraft(plan: Plan) -> dict[str, cj.Scenario]:
    """`{"appendages": ..., "one-beam": ...}`: the two spacecraft (module doc), at the
    paper's weights (the study calibrates its own)."""
    times = dict(
        slew_time=MANOEUVRE["slew_time"] * plan.scale, t_final=MANOEUVRE["t_final"] * plan.scale
    )
    kw = {**HUB, **MANOEUVRE, **times, "orbit_radius": cj.EARTH_RADIUS + 500e3}
    kw.update(n_modes=plan.modes[0], n_modes_out=plan.modes[1])
    kw["elements_per_section"] = plan.elements_per_section
    wing = dict(areas="wings", beam_length=WING_LENGTH, n_sections=5)
    appendages = cj.AppendageScenario(
        (
            cj.Appendage("wing+", mount=(0.0, 1.0, 0.0), axis=(0.0, 1.0, 0.0), **wing),
            cj.Appendage("wing-", mount=(0.0, -1.0, 0.0), axis=(0.0, -1.0, 0.0), **wing),
            cj.Appendage(
                "boom",
                mount=(1.0, 0.0, 0.0),
                axis=(1.0, 0.0, 0.0),
                beam_length=BOOM_LENGTH,
                n_sections=4,
                tip_actuator=False,
            ),
        ),
        **kw,
    )
    one_beam = cj.SpatialScenario(**kw, beam_length=2 * WING_LENGTH + BOOM_LENGTH, n_sections=10)
    return {"appendages": appendages, "one-beam": one_beam}


def calibration(spec: dict) -> dict:
    """The task that calibrates J's weights on `spec["scenario"]`
    (`csid_jax.starting_point`): the weights and the start design, plain values."""
    scenario = cj.scenario_from_mapping(spec["scenario"], "appendages calibration")
    calibrated, gamma0 = cj.starting_point(scenario)
    return {
        "w_q": float(calibrated.w_q),
        "w_r": float(calibrated.w_r),
        "w_s": float(calibrated.w_s),
        "gamma0": [float(v) for v in np.asarray(gamma0)],
    }


def flight(spec: dict) -> dict:
    """The task of one flight: J's terms of design `spec["gamma"]` in `spec["scenario"]`,
    at `spec["points"]` times `t` (s) the largest tip deflection |(v, w)| of each
    appendage (m) and the attitude error |phi| (rad), and the least damping ratio
    `least_damping_ratio` of the closed loop's eigenvalues of |lambda| > 0.1 rad/s (the
    flexible modes, not the rigid attitude loop nor the orbit) at the initial
    equilibrium (`csid_jax.linearize`), with its `least_damped_rad_s` |lambda| and its
    `least_damped_mode` label: J over a 90 s flight does not see a mode that grows slowly."""
    import jax.numpy as jnp

    scenario = cj.scenario_from_mapping(spec["scenario"], "appendages flight")
    gamma = jnp.asarray(spec["gamma"], dtype=jnp.float64)
    terms = cj.cost_breakdown(gamma, scenario, throw=False)
    out = {name: float(getattr(terms, name)) for name in ("total", "mass", "q", "r", "s")}
    out["J"] = out.pop("total") if bool(terms.succeeded) else None
    out["succeeded"] = bool(terms.succeeded)
    ts = jnp.linspace(0.0, 1.0, spec["points"]) * scenario.t_final
    tr = cj.simulate(gamma, scenario, ts, throw=False)
    tip = np.asarray(tr.tip_deflection)
    tip = tip[:, None, :] if tip.ndim == 2 else tip  # (times, appendages, 2)
    out["t"] = np.asarray(ts).tolist()
    out["tip"] = np.linalg.norm(tip, axis=-1).T.tolist()  # (appendages, times)
    out["phi"] = np.linalg.norm(np.asarray(tr.attitude_error), axis=1).tolist()
    lin = cj.linearize(gamma, scenario, "initial")
    least = int(lin.least_damped(above=0.1))
    out["least_damping_ratio"] = float(lin.damping_ratios[least])
    out["least_damped_rad_s"] = float(lin.frequencies[least])
    out["least_damped_mode"] = lin.labels()[least]
    return out


def mass_shares(scenario: cj.Scenario, xi) -> dict:
    """Each area set's mass (kg) at areas `xi`: the wings' pair and the boom, or the one
    beam."""
    xi = np.asarray(xi, dtype=np.float64)
    if not isinstance(scenario, cj.AppendageScenario):
        return {"beam": float(cj.beam_mass(xi, scenario))}
    per_area = np.asarray(scenario.section_masses())
    out, start = {}, 0
    for name, n in scenario.area_sets:
        out[name] = float(per_area[start : start + n] @ xi[start : start + n])
        start += n
    return out


def run(client: Client, settings: StudySettings, plan: Plan) -> list[Path]:
    start = time.perf_counter()
    craft = spacecraft(plan)
    base = {name: cj.scenario_to_mapping(s) for name, s in craft.items()}
    (weights,) = compute(client, settings, calibration, [{"scenario": base["appendages"]}])
    worlds = {
        name: {**mapping, **{k: weights[k] for k in ("w_q", "w_r", "w_s")}}
        for name, mapping in base.items()
    }
    gains = weights["gamma0"][-4:]
    starts = {name: tuple([1.0] * s.design.n_sections + list(gains)) for name, s in craft.items()}
    uniform = {name: mass_shares(s, [1.0] * s.design.n_sections) for name, s in craft.items()}
    target = sum(uniform["appendages"].values())
    runs = [
        Run(
            name,
            worlds[name],
            "CC",
            starts[name],
            beam_mass=target if name == "appendages" else None,
            optimizer_options=OPTIMIZER_OPTIONS,
            gtol=plan.gtol,
            max_iter=plan.max_iter,
        )
        for name in craft
    ]
    results = optimize(client, settings, runs, f"{NAME}: optimization")
    designs = {name: results[name] for name in craft if name in results}
    specs = [
        {
            "kind": "flight",
            "scenario": worlds[name],
            "gamma": designs[name].gamma,
            "points": plan.points,
            "damping": "linearize",  # the flight reports its least damped mode
        }
        for name in designs
    ]
    flown = dict(zip(designs, compute(client, settings, flight, specs), strict=True))
    for name, f in flown.items():
        if not f["succeeded"]:
            settings.failures.append(f"{NAME}: the {name} optimum's flight failed")

    data = {
        "study": NAME,
        "mode": plan.name,
        "gtol": plan.gtol,
        "max_iter": plan.max_iter,
        "manoeuvre": {**MANOEUVRE, "slew_time": MANOEUVRE["slew_time"] * plan.scale,
                      "t_final": MANOEUVRE["t_final"] * plan.scale},
        "weights": {k: weights[k] for k in ("w_q", "w_r", "w_s")},
        "beam_mass_target": target,
        "designs": {},
        "flights": {n: {k: v for k, v in f.items() if k not in ("t", "tip", "phi")} for n, f in flown.items()},
        "trajectories": {n: {k: f[k] for k in ("t", "tip", "phi")} for n, f in flown.items()},
    }  # fmt: skip
    for name, result in designs.items():
        final = result.final
        layout = craft[name].design
        xi = final["xi"]
        data["designs"][name] = {
            **{k: final[k] for k in ("gains", "J0", "Jf", "iterations", "reason", "beam_mass")},
            "xi": dict(zip(layout.names[: layout.n_sections], xi, strict=True)),
            "mass": mass_shares(craft[name], xi),
            "mass_uniform": uniform[name],
            "converged": final["reason"] == str(cj.StopReason.GRADIENT_TOLERANCE),
        }
    data["finding"] = _finding(data)
    data["wall_s"] = time.perf_counter() - start
    data["failures"] = list(settings.failures)
    figures = _figures(settings, data, craft)
    return write_outputs(settings, NAME, data, _markdown(data, figures)) + figures


def _finding(data: dict) -> str | None:
    """What the converged runs support, or None (a run that did not converge supports
    no finding)."""
    designs = data["designs"]
    if set(designs) != {"appendages", "one-beam"} or not all(
        d["converged"] for d in designs.values()
    ):
        return None
    a, b = designs["appendages"], designs["one-beam"]
    wings, boom = a["mass"]["wings"], a["mass"]["boom"]
    share = wings / (wings + boom)
    uniform_share = a["mass_uniform"]["wings"] / sum(a["mass_uniform"].values())
    return (
        f"The co-designed wings carry {100 * share:.1f} % of the {wings + boom:.3g} kg beam mass "
        f"(uniform: {100 * uniform_share:.1f} %), the boom {100 * (1 - share):.1f} %; J = {a['Jf']:.4f} "
        f"against {b['Jf']:.4f} for the one 28 m beam of the same mass ({a['Jf'] / b['Jf'] - 1:+.1%})."
    )


def _figures(settings: StudySettings, data: dict, craft: dict) -> list[Path]:
    import matplotlib.pyplot as plt

    paths = []
    for name, design in data["designs"].items():
        paths.append(
            areas_figure(
                settings,
                {
                    f"{name} optimum": list(design["xi"].values()),
                    "start": [1.0] * len(design["xi"]),
                },
                f"{NAME}_areas_{name}.png",
                title=f"{name}: area ratios (" + ", ".join(design["mass"]) + " in turn)",
            )
        )
    fig, ax = plt.subplots(figsize=(6, 3.4))
    for name, tr in data["trajectories"].items():
        labels = (
            [a.name for a in craft[name].appendages]
            if isinstance(craft[name], cj.AppendageScenario)
            else ["beam"]
        )
        for label, tip in zip(labels, tr["tip"], strict=True):
            ax.plot(tr["t"], np.asarray(tip) * 100, label=f"{name}: {label}")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("tip deflection |(v, w)| (cm)")
    ax.set_title("the optima's tip deflections")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    paths.append(save_figure(fig, settings, f"{NAME}_tips.png"))
    return paths


def _markdown(data: dict, figures: list[Path]) -> str:
    lines = [
        f"### Several appendages: two wings and a boom against one beam ({data['mode']} run)",
        "",
        "Both spacecraft under CC with the beam mass fixed at "
        f"{data['beam_mass_target']:.3g} kg, from the uniform areas, the weights of J calibrated on the "
        f"appendage spacecraft for both (w_Q = {data['weights']['w_q']:.4g}, w_R = {data['weights']['w_r']:.4g}, "
        f"w_S = {data['weights']['w_s']:.4g}); gauss-newton with the Levenberg step limit, gtol "
        f"{data['gtol']:g}, at most {data['max_iter']} iterations. The least damping ratio is "
        "that of the optimum's closed-loop eigenvalues above 0.1 rad/s (the flexible modes) at "
        "the initial equilibrium; below 0 a mode grows.",
        "",
        "| spacecraft | J0 | Jf | iterations | stop | mass per area set at the optimum (uniform), kg | G1, G2, G3, G4 | least damping ratio (rad/s, mode) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, d in data["designs"].items():
        masses = ", ".join(
            f"{k} {v:.3f} ({d['mass_uniform'][k]:.3f})" for k, v in d["mass"].items()
        )
        gains = ", ".join(f"{g:.4g}" for g in d["gains"])
        f = data["flights"].get(name, {})
        damping = (
            f"{f['least_damping_ratio']:.2g} ({f['least_damped_rad_s']:.3g}, {f.get('least_damped_mode', '?')})"
            if "least_damping_ratio" in f
            else "-"
        )
        lines.append(
            f"| {name} | {d['J0']:.4f} | {d['Jf']:.4f} | {d['iterations']} | {d['reason']} | {masses} | {gains} | {damping} |"
        )
    lines += [""]
    if data["finding"] is None:
        lines.append(
            "No finding: a run did not converge (its stop is not gtol), so the designs above are "
            "where the iterations stopped, not optima."
        )
    else:
        lines.append(data["finding"])
    lines += [""] + [f"![{p.stem}]({p.name})" for p in figures]
    if data["failures"]:
        lines += ["", "Failures: " + "; ".join(data["failures"])]
    return "\n".join(lines) + "\n"
