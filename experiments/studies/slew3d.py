"""Study `slew3d`: case 1's problem (CU, uniform start, a = 0) in the 3-D model, for three
manoeuvres the planar model cannot fly differently:

- `in-plane`: the paper's slew about the orbit normal a3, in the 3-D model (it must give
  case 1's optimum back);
- `out-of-plane`: the same -45 deg about a2, which swings the beam across the orbit plane
  and bends it out of it;
- `eigenaxis`: -45 deg about the body axis (0.3, -0.5, 1.0) from a rolled and pitched
  start, where the roll-yaw gravity-gradient coupling acts.

The planar case 1 runs beside them, and every optimum (the planar one too) is flown on
every manoeuvre: what the planar design costs on the 3-D manoeuvres. The paper's weights
and reference torque throughout (the J's of different manoeuvres are in the same units).

    python -m experiments.studies slew3d [--quick]
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
from distributed import Client

import csid_jax as cj

from ..engine.tasks import Run, mapping
from ._common import StudySettings, areas_figure, compute, optimize, save_figure, write_outputs

NAME = "slew3d"
MANOEUVRES = {
    "in-plane": {"slew_axis": [0.0, 0.0, 1.0]},
    "out-of-plane": {"slew_axis": [0.0, 1.0, 0.0]},
    "eigenaxis": {"slew_axis": [0.3, -0.5, 1.0], "roll0": 0.05, "pitch0": -0.03},
}
PLANAR = "planar"


@dataclasses.dataclass(frozen=True)
class Plan:
    """The manoeuvres (of `MANOEUVRES`), the optimizer's gtol and iteration limit, and
    the number of trajectory points saved per flight."""

    name: str
    manoeuvres: tuple[str, ...] = tuple(MANOEUVRES)
    gtol: float = 1e-3
    max_iter: int = 200
    points: int = 181


PLANS = {"full": Plan("full"), "quick": Plan("quick", max_iter=4, points=61)}


def spatial_base(scenario: cj.Scenario) -> dict:
    """The 3-D scenario's mapping with `scenario`'s planar fields (a SpatialScenario's
    own fields are kept)."""
    fields = cj.scenario_to_mapping(scenario)
    if fields.get("model") == "spatial":
        return fields
    return cj.scenario_to_mapping(cj.SpatialScenario(**{k: v for k, v in fields.items()}))


def flight(spec: dict) -> dict:
    """The task of one flight: J's terms of design `spec["gamma"]` in the scenario of
    `spec["scenario"]`, and its trajectory at `spec["points"]` times: `t` s, the tip's
    in-plane `v` and out-of-plane `w` deflections m, the attitude error |phi| rad."""
    import jax.numpy as jnp

    scenario = cj.scenario_from_mapping(spec["scenario"], "slew3d flight")
    gamma = jnp.asarray(spec["gamma"], dtype=jnp.float64)
    terms = cj.cost_breakdown(gamma, scenario, throw=False)
    out = {name: float(getattr(terms, name)) for name in ("total", "mass", "q", "r", "s")}
    out["J"] = out.pop("total") if bool(terms.succeeded) else None
    out["succeeded"] = bool(terms.succeeded)
    if spec.get("points"):
        ts = jnp.linspace(0.0, 1.0, spec["points"]) * scenario.t_final
        tr = cj.simulate(gamma, scenario, ts, throw=False)
        tip = np.asarray(tr.tip_deflection)
        out.update(
            t=np.asarray(ts).tolist(),
            v=tip[:, 0].tolist(),
            w=tip[:, 1].tolist(),
            phi=np.linalg.norm(np.asarray(tr.attitude_error), axis=1).tolist(),
        )
    return out


def run(client: Client, settings: StudySettings, plan: Plan) -> list[Path]:
    start = time.perf_counter()
    gamma0 = tuple(float(v) for v in np.asarray(cj.initial_design("uniform")))
    planar = (
        cj.scenario_to_mapping(settings.scenario)
        if not isinstance(settings.scenario, cj.SpatialScenario)
        else None
    )
    base = spatial_base(settings.scenario)
    worlds = {
        name: mapping(cj.scenario_from_mapping(base), **MANOEUVRES[name])
        for name in plan.manoeuvres
    }
    runs = [
        Run(
            f"case1-{name}",
            world,
            "CU",
            gamma0,
            gtol=plan.gtol,
            max_iter=plan.max_iter,
            labels={"manoeuvre": name},
        )
        for name, world in worlds.items()
    ]
    if planar is not None:
        runs.append(
            Run(f"case1-{PLANAR}", planar, "CU", gamma0, gtol=plan.gtol, max_iter=plan.max_iter)
        )
    results = optimize(client, settings, runs, f"{NAME}: optimization")
    designs = {r.key.removeprefix("case1-"): results[r.key] for r in runs if r.key in results}

    # Every optimum flown on every manoeuvre; the trajectory of each on its own.
    specs = [
        {
            "kind": "flight",
            "scenario": worlds[m],
            "gamma": designs[d].gamma,
            "points": plan.points if d == m else 0,
        }
        for d in designs
        for m in worlds
    ]
    flown = iter(compute(client, settings, flight, specs))
    flights = {d: {m: next(flown) for m in worlds} for d in designs}
    for d, row in flights.items():
        for m, f in row.items():
            if not f["succeeded"]:
                settings.failures.append(
                    f"{NAME}: the {d} optimum flown on the {m} manoeuvre failed"
                )

    def final(d):
        return designs[d].final

    data = {
        "study": NAME,
        "mode": plan.name,
        "manoeuvres": {m: MANOEUVRES[m] for m in worlds},
        "gtol": plan.gtol,
        "max_iter": plan.max_iter,
        "scenario_source": settings.scenario_source,
        "designs": {
            d: {
                k: final(d)[k]
                for k in ("xi", "gains", "J0", "Jf", "iterations", "reason", "beam_mass")
            }
            for d in designs
        },
        "flights": {
            d: {
                m: {k: v for k, v in f.items() if k not in ("t", "v", "w", "phi")}
                for m, f in row.items()
            }
            for d, row in flights.items()
        },
        "trajectories": {
            m: {k: flights[m][m][k] for k in ("t", "v", "w", "phi")} for m in worlds if m in flights
        },
    }
    if PLANAR in designs and "in-plane" in designs:
        a, b = final(PLANAR), final("in-plane")
        data["in_plane_reproduces_case1"] = {
            "Jf_planar": a["Jf"],
            "Jf_in_plane_3d": b["Jf"],
            "Jf_rel_diff": abs(b["Jf"] - a["Jf"]) / abs(a["Jf"]),
            "max_dxi": float(np.max(np.abs(np.subtract(a["xi"], b["xi"])))),
            "max_dG_rel": float(
                np.max(np.abs(np.subtract(a["gains"], b["gains"])) / np.abs(a["gains"]))
            ),
        }
    if PLANAR in flights:
        data["planar_design_penalty"] = {
            m: {
                "J_planar_design": flights[PLANAR][m]["J"],
                "J_own_optimum": flights[m][m]["J"] if m in flights else None,
                "penalty_rel": None
                if m not in flights or flights[PLANAR][m]["J"] is None or flights[m][m]["J"] is None
                else flights[PLANAR][m]["J"] / flights[m][m]["J"] - 1,
            }
            for m in worlds
        }
    data["wall_s"] = time.perf_counter() - start
    data["failures"] = list(settings.failures)
    figures = _figures(settings, data)
    return write_outputs(settings, NAME, data, _markdown(data, figures)) + figures


def _figures(settings: StudySettings, data: dict) -> list[Path]:
    import matplotlib.pyplot as plt

    paths = []
    paths.append(
        areas_figure(
            settings,
            {d: design["xi"] for d, design in data["designs"].items()},
            f"{NAME}_areas.png",
        )
    )
    for m, tr in data["trajectories"].items():
        fig, ax = plt.subplots(figsize=(6, 3.4))
        ax.plot(tr["t"], np.asarray(tr["v"]) * 100, label="v(L), in the orbit plane")
        ax.plot(tr["t"], np.asarray(tr["w"]) * 100, label="w(L), out of it")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("tip deflection (cm)")
        ax.set_title(f"{m} slew, its optimum")
        ax.legend()
        ax.grid(alpha=0.3)
        paths.append(save_figure(fig, settings, f"{NAME}_tip_{m}.png"))
    return paths


def _markdown(data: dict, figures: list[Path]) -> str:
    lines = [
        f"### 3-D slews: case 1 for three manoeuvres ({data['mode']} run)",
        "",
        "Case 1's problem (CU, uniform start, a = 0, the paper's weights and reference torque) "
        "optimized in the 3-D model (`csid_jax.SpatialScenario`) for each manoeuvre, and the planar "
        f"case 1 beside them (gauss-newton, gtol {data['gtol']:g}, at most {data['max_iter']} iterations).",
        "",
        "| design | J0 | Jf | iterations | stop | xi (root .. tip) | G1, G2, G3, G4 |",
        "|---|---|---|---|---|---|---|",
    ]
    for d, design in data["designs"].items():
        xi = ", ".join(f"{v:.3f}" for v in design["xi"])
        gains = ", ".join(f"{v:.4g}" for v in design["gains"])
        lines.append(
            f"| {d} | {design['J0']:.4f} | {design['Jf']:.4f} | {design['iterations']} | {design['reason']} | {xi} | {gains} |"
        )
    lines += [
        "",
        "J's terms of each optimum on its own manoeuvre (a M_B + Q + R + S):",
        "",
        "| manoeuvre | J | Q | R | S |",
        "|---|---|---|---|---|",
    ]
    for m in data["manoeuvres"]:
        f = data["flights"].get(m, {}).get(m)
        if f is not None and f["J"] is not None:
            lines.append(f"| {m} | {f['J']:.4f} | {f['q']:.4f} | {f['r']:.4f} | {f['s']:.4f} |")
    reproduced = data.get("in_plane_reproduces_case1")
    if reproduced:
        lines += [
            "",
            f"The in-plane slew in the 3-D model ends at J = {reproduced['Jf_in_plane_3d']:.6f} against the planar "
            f"case 1's {reproduced['Jf_planar']:.6f} (relative difference {reproduced['Jf_rel_diff']:.1e}; areas within "
            f"{reproduced['max_dxi']:.1e}, gains within {100 * reproduced['max_dG_rel']:.2g} %).",
        ]
    penalty = data.get("planar_design_penalty")
    if penalty:
        lines += [
            "",
            "What the planar optimum costs when flown on each manoeuvre:",
            "",
            "| manoeuvre | J of the planar optimum | J of its own optimum | penalty (relative) |",
            "|---|---|---|---|",
        ]
        for m, p in penalty.items():
            own = "-" if p["J_own_optimum"] is None else f"{p['J_own_optimum']:.4f}"
            pen = "-" if p["penalty_rel"] is None else f"{p['penalty_rel']:+.1e}"
            jp = "failed" if p["J_planar_design"] is None else f"{p['J_planar_design']:.4f}"
            lines.append(f"| {m} | {jp} | {own} | {pen} |")
    lines += [""] + [f"![{p.stem}]({p.name})" for p in figures]
    if data["failures"]:
        lines += ["", "Failures: " + "; ".join(data["failures"])]
    return "\n".join(lines) + "\n"
