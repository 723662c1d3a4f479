"""Study `actuators`: what a saturating wheel, the placement of the tip actuator and its
sensor, and a damping floor do to the paper's case 1 (CU, a = 0).

1. Case 1 optimized as the sweep runs it (`experiments.cases.case_run`): its peak
   commanded hub torque, tip force, and its margins (`csid_jax.linearize` at the initial
   equilibrium and at the end of the slew: the least damping ratio above 0.1 rad/s, the
   attitude loop's phase and gain margins).
2. A sweep of hub-torque limits (`Scenario.torque_limit`) from above that peak down past
   the reference torque T*, where the commanded slew becomes infeasible
   (`csid_jax.slew_check`): at each limit the case-1 optimum flown as it is, and
   case 1 re-optimized from it under the limit.
3. Placement: J of the case-1 optimum with the actuator and the sensor together at
   points along the beam, then both positions optimized for that design (L-BFGS-B on
   dJ/dx, bounds inside the beam), then areas, gains and both positions optimized
   together (`Scenario.design_positions = "both"`) from there.
4. Case 1 re-optimized with a damping floor on every mode above 0.1 rad/s
   (`csid_jax.MarginFloor`, a penalty), and the margins before and after.

    python -m experiments.studies actuators [--quick]
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
from distributed import Client

import csid_jax as cj

from ..cases import RunOptions, case_run
from ..engine.tasks import Run, mapping
from ._common import StudySettings, compute, optimize, save_figure, write_outputs

NAME = "actuators"
ABOVE = 0.1  # rad/s: the modes the margins judge (the flexible ones, not the orbit's)


@dataclasses.dataclass(frozen=True)
class Plan:
    """`limits`: how many torque limits, geometric from 1.2 times the case-1 optimum's
    peak commanded torque down to 0.6 T*; `positions`: the collocated placements scanned
    (fractions of the beam length); `min_damping`: the damping floor; the optimizer's
    `gtol` and `max_iter`; and the tests' reductions: `overrides` of the scenario (a
    shorter manoeuvre, fewer modes)."""

    name: str
    limits: int = 6
    positions: tuple[float, ...] = (0.25, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    min_damping: float = 0.05
    gtol: float = 1e-3
    max_iter: int = 200
    overrides: dict = dataclasses.field(default_factory=dict)


PLANS = {
    "full": Plan("full", limits=5, max_iter=100),
    "quick": Plan(
        "quick",
        limits=2,
        positions=(0.5, 1.0),
        max_iter=3,
        overrides={"slew_time": 30.0, "t_final": 40.0},
    ),
}


def check(settings: StudySettings, plan: Plan) -> None:
    """Placement is the planar model's: a 3-D `--scenario` is refused."""
    del plan
    if isinstance(settings.scenario, cj.SpatialScenario):
        raise ValueError(
            "the actuators study places the tip actuator and sensor: planar spacecraft only."
        )


def flight(spec: dict) -> dict:
    """The task of one flight of design `spec["gamma"]` in `spec["scenario"]`: `J`,
    `succeeded`, the peak commanded and applied hub torque (N m) and tip force (N), the
    reference torque's peak `T_star` (N m), the slew check (`within_limits`,
    `shortest_slew_time` s, None without a limit), and at the initial equilibrium and at
    the slew's end the least damping ratio above 0.1 rad/s (`zeta_*`, its frequency and
    mode) and the attitude loop's phase margin (deg) and gain margin (dB, inf: none)."""
    import jax.numpy as jnp

    scenario = cj.scenario_from_mapping(spec["scenario"], "actuators flight")
    gamma = jnp.asarray(spec["gamma"], dtype=jnp.float64)
    tr = cj.simulate(gamma, scenario, throw=False)
    out = {
        "J": float(cj.performance_index(gamma, scenario, throw=False)),
        "succeeded": bool(tr.succeeded),
        "peak_commanded_torque": float(jnp.max(jnp.abs(tr.commanded_torque))),
        "peak_applied_torque": float(jnp.max(jnp.abs(tr.torque))),
        "peak_commanded_force": float(jnp.max(jnp.abs(tr.commanded_force))),
        "peak_applied_force": float(jnp.max(jnp.abs(tr.force))),
        "T_star": float(cj.closed_loop(gamma, scenario).reference_torque_peak()),
    }
    if not np.isfinite(out["J"]):
        out["J"] = None
    check = cj.slew_check(gamma, scenario)
    out["within_limits"] = bool(check.within_limits)
    out["shortest_slew_time"] = (
        None if check.shortest_slew_time is None else float(check.shortest_slew_time)
    )
    for at in ("initial", "end"):
        lin = cj.linearize(gamma, scenario, at=at)
        least = int(lin.least_damped(above=ABOVE))
        margins = lin.margins()
        gain = float(margins.gain_margin[0])
        out[at] = {
            "succeeded": bool(lin.succeeded),
            "zeta": float(lin.damping_ratios[least]),
            "zeta_rad_s": float(lin.frequencies[least]),
            "zeta_mode": lin.labels()[least],
            "phase_margin_deg": float(margins.phase_margin[0]),
            "gain_margin_db": 20 * np.log10(gain) if np.isfinite(gain) and gain > 0 else None,
        }
    return out


def placement(spec: dict) -> dict:
    """The task of the placement of design `spec["gamma"]` in `spec["scenario"]`: J with
    the actuator and the sensor together at each `spec["fractions"]` of the beam, then
    both positions optimized (L-BFGS-B on J and its exact gradient, each in [0.05 L, L],
    from the tip): `best` (actuator, sensor, m), `J_best`, `J_tip`, and dJ/dx at the
    tip (per m, actuator then sensor)."""
    import jax
    import jax.numpy as jnp
    import scipy.optimize

    scenario = cj.scenario_from_mapping(spec["scenario"], "actuators placement")
    gamma = jnp.asarray(spec["gamma"], dtype=jnp.float64)
    length = float(scenario.beam_length)
    fields = _floats(scenario)

    def j_at(x):
        placed = cj.Scenario(**fields, actuator_position=x[0], sensor_position=x[1])
        return cj.performance_index(gamma, placed)

    value_and_grad = jax.jit(jax.value_and_grad(j_at))
    scan = [float(value_and_grad(jnp.full(2, f * length))[0]) for f in spec["fractions"]]
    j_tip, g_tip = value_and_grad(jnp.full(2, length))
    result = scipy.optimize.minimize(
        lambda x: tuple(np.asarray(v, dtype=float) for v in value_and_grad(jnp.asarray(x))),
        np.full(2, length),
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.05 * length, length)] * 2,
        options={"maxiter": 50},
    )
    return {
        "fractions": list(spec["fractions"]),
        "J_collocated": scan,
        "J_tip": float(j_tip),
        "dJ_dx_tip": [float(v) for v in g_tip],
        "best": [float(v) for v in result.x],
        "J_best": float(result.fun),
        "placement_iterations": int(result.nit),
        "placement_message": str(result.message),
    }


def _floats(scenario: cj.Scenario) -> dict:
    """The keyword fields of a planar `scenario`, its placement left out."""
    fields = cj.scenario_to_mapping(scenario)
    return {k: v for k, v in fields.items() if k not in ("actuator_position", "sensor_position")}


def run(client: Client, settings: StudySettings, plan: Plan) -> list[Path]:
    start = time.perf_counter()
    nominal = settings.scenario_path is None and not plan.overrides
    options = RunOptions(
        max_iter=plan.max_iter,
        gtol=plan.gtol,
        overrides=dict(plan.overrides),
        scenario=None if nominal else cj.scenario_to_mapping(settings.scenario),
    )
    case1 = case_run("1", options)
    base = cj.scenario_from_mapping(case1.scenario, "actuators case 1")
    results = optimize(client, settings, [case1], f"{NAME}: case 1")
    if "1" not in results:
        return _write(settings, plan, {"case1": None}, start)
    optimum = results["1"].gamma
    (flown,) = compute(
        client, settings, flight, [{"kind": "flight", "scenario": case1.scenario, "gamma": optimum}]
    )
    limits = np.geomspace(1.2 * flown["peak_commanded_torque"], 0.6 * flown["T_star"], plan.limits)
    limited = {f"limit-{i}": mapping(base, torque_limit=float(v)) for i, v in enumerate(limits)}
    (placed,) = compute(
        client,
        settings,
        placement,
        [
            {
                "kind": "placement",
                "scenario": case1.scenario,
                "gamma": optimum,
                "fractions": plan.positions,
            }
        ],
    )
    # The positions join the design (s = x / L after the gains), starting at the best
    # positions for the case-1 design.
    placed_world = mapping(
        base,
        design_positions="both",
        actuator_position=placed["best"][0],
        sensor_position=placed["best"][1],
    )
    worlds = {**limited, "placed": placed_world, "damping-floor": case1.scenario}
    starts = {
        key: tuple(optimum)
        + tuple(
            float(s)
            for s in cj.scenario_from_mapping(scenario, f"actuators {key}").starting_positions()
        )
        for key, scenario in worlds.items()
    }
    floor = {
        "min_damping": plan.min_damping,
        "above": ABOVE,
        "weight": 1e3 * results["1"].final["Jf"],
    }
    runs = [
        Run(
            key,
            scenario,
            "CU",
            starts[key],
            area_sum=case1.area_sum,
            gtol=plan.gtol,
            max_iter=plan.max_iter,
            margin_floor=floor if key == "damping-floor" else None,
        )
        for key, scenario in worlds.items()
    ]
    reoptimized = optimize(client, settings, runs, f"{NAME}: re-optimization")
    specs = [
        {"kind": "flight", "scenario": worlds[key], "gamma": design}
        for key in limited
        for design in (optimum, *([reoptimized[key].gamma] if key in reoptimized else []))
    ]
    specs += [
        {"kind": "flight", "scenario": worlds[key], "gamma": reoptimized[key].gamma}
        for key in ("placed", "damping-floor")
        if key in reoptimized
    ]
    flights = iter(compute(client, settings, flight, specs))
    data = {
        "case1": {**_design(results["1"]), "flight": flown},
        "limits": [],
        "placement": placed,
    }
    for (key, scenario), limit in zip(limited.items(), limits, strict=True):
        row = {"key": key, "torque_limit": float(limit), "as_is": next(flights)}
        if key in reoptimized:
            row["reoptimized"] = {**_design(reoptimized[key]), "flight": next(flights)}
        data["limits"].append(row)
    for key in ("placed", "damping-floor"):
        if key in reoptimized:
            data[key] = {**_design(reoptimized[key]), "flight": next(flights)}
    for name, f in _all_flights(data):
        if not f["succeeded"]:
            settings.failures.append(f"{NAME}: the flight of {name} failed")
    data["min_damping"] = plan.min_damping
    return _write(settings, plan, data, start)


def _design(result) -> dict:
    final = result.final
    return {
        "gamma": [float(v) for v in result.gamma],
        **{k: final[k] for k in ("J0", "Jf", "iterations", "reason")},
        **({"positions": final["positions"]} if "positions" in final else {}),
        "converged": final["reason"] == str(cj.StopReason.GRADIENT_TOLERANCE),
    }


def _all_flights(data: dict):
    if data.get("case1"):
        yield "the case-1 optimum", data["case1"]["flight"]
    for row in data.get("limits", []):
        yield f"{row['key']} as is", row["as_is"]
        if "reoptimized" in row:
            yield f"{row['key']} re-optimized", row["reoptimized"]["flight"]
    for key in ("placed", "damping-floor"):
        if key in data:
            yield key, data[key]["flight"]


def _write(settings: StudySettings, plan: Plan, data: dict, start: float) -> list[Path]:
    data = {"study": NAME, "mode": plan.name, "gtol": plan.gtol, "max_iter": plan.max_iter, **data}
    data["wall_s"] = time.perf_counter() - start
    data["failures"] = list(settings.failures)
    figures = _figures(settings, data) if data.get("case1") else []
    return write_outputs(settings, NAME, data, _markdown(data, figures)) + figures


def _figures(settings: StudySettings, data: dict) -> list[Path]:
    import matplotlib.pyplot as plt

    paths = []
    case1 = data["case1"]
    t_star = case1["flight"]["T_star"]
    fig, ax = plt.subplots(figsize=(6, 3.4))
    rows = data["limits"]
    limits = [r["torque_limit"] / t_star for r in rows]
    ax.semilogy(
        limits, [r["as_is"]["J"] or np.nan for r in rows], "o-", label="case-1 optimum as is"
    )
    again = [r.get("reoptimized", {}).get("Jf", np.nan) for r in rows]
    ax.semilogy(limits, again, "s-", label="re-optimized under the limit")
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.axhline(case1["Jf"], color="gray", lw=0.8, label="no limit")
    ax.set_xlabel("torque limit / T* (below 1 the commanded slew is infeasible)")
    ax.set_ylabel("J")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    paths.append(save_figure(fig, settings, f"{NAME}_torque_limit.png"))
    placed = data["placement"]
    fig, ax = plt.subplots(figsize=(6, 3.4))
    ax.plot(placed["fractions"], placed["J_collocated"], "o-")
    ax.set_xlabel("actuator and sensor position / beam length (1: the tip)")
    ax.set_ylabel("J of the case-1 optimum")
    ax.grid(alpha=0.3)
    paths.append(save_figure(fig, settings, f"{NAME}_placement.png"))
    return paths


def _margins(f: dict) -> str:
    def one(m):
        gain = "none" if m["gain_margin_db"] is None else f"{m['gain_margin_db']:.3g} dB"
        # No gain crossover: a wheel saturated at that state gives the loop no gain.
        phase = (
            "none (no gain crossover)"
            if m["phase_margin_deg"] == float("inf")
            else f"{m['phase_margin_deg']:.3g} deg"
        )
        return (
            f"zeta {m['zeta']:.3g} ({m['zeta_mode']}, {m['zeta_rad_s']:.3g} rad/s), "
            f"PM {phase}, GM {gain}"
        )

    return f"at t = 0: {one(f['initial'])}; at the slew's end: {one(f['end'])}"


def _markdown(data: dict, figures: list[Path]) -> str:
    lines = [
        f"### Actuators: a saturating wheel, placement and a damping floor on case 1 ({data['mode']} run)",
        "",
    ]
    case1 = data.get("case1")
    if not case1:
        return "\n".join(lines + ["Case 1 did not finish: nothing to report."]) + "\n"
    f1 = case1["flight"]
    lines += [
        f"Case 1 (CU, a = 0) optimized as the sweep runs it: J = {case1['Jf']:.4f} after {case1['iterations']} "
        f"iterations ({case1['reason']}). It commands at most {f1['peak_commanded_torque']:.4g} N m of hub "
        f"torque (the reference torque T* = {f1['T_star']:.4g} N m of it) and {f1['peak_commanded_force']:.4g} N "
        f"of tip force. Its margins ({_margins(f1)}).",
        "",
        "| torque limit, N m | limit / T* | slew feasible | shortest t_m, s | J of the case-1 optimum | J re-optimized | iterations | stop |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for row in data["limits"]:
        a = row["as_is"]
        r = row.get("reoptimized")
        j_as_is = "failed" if a["J"] is None else f"{a['J']:.4f}"
        shortest = "-" if a["shortest_slew_time"] is None else f"{a['shortest_slew_time']:.4g}"
        lines.append(
            f"| {row['torque_limit']:.4g} | {row['torque_limit'] / f1['T_star']:.3g} | "
            f"{'yes' if a['within_limits'] else 'no'} | {shortest} | {j_as_is} | "
            + (f"{r['Jf']:.4f} | {r['iterations']} | {r['reason']} |" if r else "- | - | - |")
        )
    p = data["placement"]
    lines += [
        "",
        f"Placement (the case-1 design held): J = {p['J_tip']:.4f} with both at the tip, dJ/dx there "
        f"{p['dJ_dx_tip'][0]:.4g} (actuator) and {p['dJ_dx_tip'][1]:.4g} (sensor) per m; the positions "
        f"optimized: actuator {p['best'][0]:.3f} m, sensor {p['best'][1]:.3f} m, J = {p['J_best']:.4f} "
        f"({p['placement_message']}).",
    ]
    if "placed" in data:
        d = data["placed"]
        where = d.get("positions", {})
        at = ", ".join(f"{n} = x / L = {s:.4f}" for n, s in where.items())
        lines.append(
            'Areas, gains and both positions optimized together (`design_positions = "both"`, '
            f"from those positions): J = {d['Jf']:.4f} ({d['iterations']} iterations, {d['reason']}), "
            f"{at}; against {case1['Jf']:.4f} with both at the tip."
        )
    if "damping-floor" in data:
        d = data["damping-floor"]
        lines += [
            "",
            f"With a damping floor of {data['min_damping']:g} on every mode above {ABOVE:g} rad/s "
            f"(a penalty of weight 1000 J0): J = {d['flight']['J']:.4f} ({d['iterations']} iterations, "
            f"{d['reason']}); margins {_margins(d['flight'])}.",
        ]
    lines += [
        "",
        "Each phase margin is the least phase change, lag or lead, that puts the attitude loop "
        "on -1 at any of its gain crossovers (`cj.Margins`); GM none: no phase crossover "
        "above the loop's gain, which may grow without bound.",
    ]
    lines += [""] + [f"![{path.stem}]({path.name})" for path in figures]
    if data["failures"]:
        lines += ["", "Failures: " + "; ".join(data["failures"])]
    return "\n".join(lines) + "\n"
