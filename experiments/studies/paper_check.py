"""paper-check: is the published table consistent with this model?

Every design the paper publishes with a J (the two Table 2 starts, the final designs of
Tables 4-6 with their gains, and case 11's start: case 5's published areas with the Table
2 gains) is flown in this model. J is linear in the weights, J = a M_B + 1/2 (w_Q Q + w_R R
+ w_S S) with Q, R, S the unweighted integrals of the trajectory (which the weights do not
change), so the weights that best reproduce all published J values follow from one
non-negative least-squares fit, for each reading of the control term (R on the feedback
torque T - T_rb, the default, or on the total torque T, the paper-literal reading).
Residuals are relative (each row divided by its published J), so the large starts do not
outweigh the small finals.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

import csid_jax as cj

from ..engine.tasks import evaluate, mapping
from ..paper import MASS_WEIGHT, PAPER
from ._common import StudySettings, compute, save_figure, write_outputs

READINGS = ("feedback", "total")


@dataclasses.dataclass(frozen=True)
class Plan:
    """What the study flies: its `name`, the first `points` of the published points (None:
    all) and `overrides`, Scenario fields set on the paper's spacecraft."""

    name: str
    points: int | None = None
    overrides: dict = dataclasses.field(default_factory=dict)


PLANS = {"full": Plan("full"), "quick": Plan("quick")}  # every published point: it is quick


def published_points() -> list[dict]:
    """The paper's (design, mass weight, published J) points, each with a label and
    whether its integral terms are on (case 9's index is the mass alone)."""
    table2, results, cases = PAPER["table2_initial"], PAPER["results"], PAPER["table3_cases"]
    points = []
    for start, which in (("uniform", ("1", "10")), ("tailored", ("2",))):
        design = table2[start]["xi"] + table2[start]["G"]
        for cid in which:
            index = cases[cid]["index"]
            points.append(
                {
                    "label": f"Table 2 {start} (case {cid} J0)",
                    "gamma": design,
                    "a": MASS_WEIGHT[index],
                    "J": results[cid]["J0"],
                    "integrals": True,
                }
            )
    case5_start = results["5"]["xi"] + table2["uniform"]["G"]
    points.append(
        {
            "label": "case 11 start (case 5 areas, Table 2 gains)",
            "gamma": case5_start,
            "a": MASS_WEIGHT["full"],
            "J": results["11"]["J0"],
            "integrals": True,
        }
    )
    for cid in [str(c) for c in range(1, 12)]:
        index = cases[cid]["index"]
        points.append(
            {
                "label": f"case {cid} final",
                "gamma": results[cid]["xi"] + results[cid]["G"],
                "a": MASS_WEIGHT[index],
                "J": results[cid]["Jf"],
                "integrals": index != "mass_only",
                "unconverged": cid in ("3", "4", "5", "6"),
            }
        )
    return points


def _model_J(point: dict, value: dict, weights) -> float:
    """a M_B + 1/2 w.(Q, R, S); the mass alone for the mass-only index (case 9)."""
    integral = (
        0.5 * float(np.dot(weights, [value["Q"], value["R"], value["S"]]))
        if point["integrals"]
        else 0.0
    )
    return point["a"] * value["beam_mass"] + integral


def fit_weights(points: list[dict], values: list[dict]) -> dict:
    """Non-negative least squares for (w_Q, w_R, w_S) on the relative residuals
    (model J - published J) / published J over the points with integral terms."""
    from scipy.optimize import nnls

    rows, rhs, used = [], [], []
    for i, (p, v) in enumerate(zip(points, values)):
        if not p["integrals"] or not v["succeeded"]:
            continue
        rows.append(np.array([v["Q"], v["R"], v["S"]]) / 2 / p["J"])
        rhs.append((p["J"] - p["a"] * v["beam_mass"]) / p["J"])
        used.append(i)
    weights, _ = nnls(np.array(rows), np.array(rhs))
    model = [_model_J(p, v, weights) for p, v in zip(points, values)]
    residuals = [(m - p["J"]) / p["J"] for m, p in zip(model, points)]
    return {
        "w_q": float(weights[0]),
        "w_r": float(weights[1]),
        "w_s": float(weights[2]),
        "fitted_points": used,
        "model_J": model,
        "relative_residuals": residuals,
        "rms_relative_residual": float(np.sqrt(np.mean([residuals[i] ** 2 for i in used]))),
    }


def ordering_conflicts(
    points: list[dict], values: dict[str, list[dict]], margin: float = 0.05
) -> list[tuple[int, int]]:
    """Pairs (i, j) that no non-negative weights can order as published, in either
    reading: the published J_i exceeds J_j by more than `margin`, yet every term of i
    (a M_B, Q, R, S) is at most j's, so J_i <= J_j for every choice of weights."""
    conflicts = []
    for i, pi in enumerate(points):
        for j, pj in enumerate(points):
            if (
                i == j
                or not (pi["integrals"] and pj["integrals"])
                or pi["J"] <= (1 + margin) * pj["J"]
            ):
                continue
            if all(
                pi["a"] * values[r][i]["beam_mass"] <= pj["a"] * values[r][j]["beam_mass"]
                and all(values[r][i][k] <= values[r][j][k] for k in ("Q", "R", "S"))
                for r in READINGS
            ):
                conflicts.append((i, j))
    return conflicts


def run(client, settings: StudySettings, plan: Plan) -> list[Path]:
    points = published_points()[: plan.points]
    base = cj.scenario_from_mapping(mapping(None, **plan.overrides), "paper-check plan")
    # Every point in both readings as one batch of tasks; J's integrals Q, R, S per point.
    specs = [
        {"kind": "published", "scenario": mapping(base, control_cost=reading), "gamma": p["gamma"]}
        for reading in READINGS
        for p in points
    ]
    flown = compute(client, settings, evaluate, specs)
    values = {
        reading: flown[i * len(points) : (i + 1) * len(points)]
        for i, reading in enumerate(READINGS)
    }
    for reading in READINGS:
        for p, v in zip(points, values[reading]):
            if not v["succeeded"]:
                settings.failures.append(
                    f"paper-check: {p['label']} ({reading} reading): the simulation failed"
                )
    nominal = np.array([float(base.w_q), float(base.w_r), float(base.w_s)])
    for reading in READINGS:
        for p, v in zip(points, values[reading]):
            v["J_nominal_weights"] = _model_J(p, v, nominal)
    fits = {reading: fit_weights(points, values[reading]) for reading in READINGS}
    conflicts = ordering_conflicts(points, values)
    data = {
        "ordering_conflicts": conflicts,
        "points": [{k: v for k, v in p.items()} for p in points],
        "values": values,
        "fits": fits,
        "nominal_weights": {"w_q": float(base.w_q), "w_r": float(base.w_r), "w_s": float(base.w_s)},
        "mode": plan.name,
        "overrides": dict(plan.overrides),
    }
    figure = _figure(points, values, fits, settings)
    return [
        *write_outputs(
            settings, "paper_check", data, _markdown(points, values, fits, base, conflicts)
        ),
        figure,
    ]


def _figure(points, values, fits, settings):
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5), sharey=True)
    published = np.array([p["J"] for p in points])
    for ax, reading in zip(axes, READINGS):
        nominal = np.array([v["J_nominal_weights"] for v in values[reading]])
        fitted = np.array(fits[reading]["model_J"])
        ax.loglog(
            published,
            nominal,
            "o",
            mfc="none",
            label="nominal weights (calibrated at case 1's start)",
        )
        ax.loglog(published, fitted, "x", label="weights fitted to the table (NNLS)")
        low, high = (
            min(published.min(), nominal.min(), fitted.min()) * 0.7,
            max(published.max(), nominal.max()) * 1.4,
        )
        ax.plot([low, high], [low, high], "k-", lw=0.8)
        ax.set_title(
            f"R term on {'T - T_rb (default)' if reading == 'feedback' else 'T (paper-literal)'}"
        )
        ax.set_xlabel("published J")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("J of the published design in this model")
    axes[0].legend(fontsize=8)
    return save_figure(fig, settings, "paper_check_fit.png")


def _markdown(points, values, fits, base, conflicts) -> str:
    lines = [
        "### paper-check: the published table in this model",
        "",
        "Every design the paper publishes with a J, flown in this model: J with the nominal weights "
        f"(w_Q = {float(base.w_q):.4g}, w_R = {float(base.w_r):.4g}, w_S = {float(base.w_s):.4g}, calibrated at "
        "case 1's start in the default reading) and each case's own mass weight a, and with the weights fitted to all published J values by non-negative least squares on "
        "relative residuals, for both readings of the control term. Cases 3-6 were unconverged in the paper.",
        "",
        "| point | a | published J | model J, nominal weights (feedback / total) | fitted (feedback) | residual | fitted (total) | residual |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for i, p in enumerate(points):
        vf, vt = values["feedback"][i], values["total"][i]
        ff, ft = fits["feedback"], fits["total"]
        lines.append(
            f"| {p['label']}{' (unconverged)' if p.get('unconverged') else ''} | {p['a']:g} | {p['J']:g} | "
            f"{vf['J_nominal_weights']:.4g} / {vt['J_nominal_weights']:.4g} | {ff['model_J'][i]:.4g} | "
            f"{ff['relative_residuals'][i]:+.1%} | {ft['model_J'][i]:.4g} | {ft['relative_residuals'][i]:+.1%} |"
        )
    lines.append("")
    for reading in READINGS:
        f = fits[reading]
        lines.append(
            f"- **{reading} reading**: fitted w_Q = {f['w_q']:.4g}, w_R = {f['w_r']:.4g}, w_S = {f['w_s']:.4g}; "
            f"RMS relative residual {f['rms_relative_residual']:.1%} over {len(f['fitted_points'])} points; "
            f"worst {_worst(points, f)}."
        )
    if conflicts:
        lines += [
            "",
            f"**Orderings no weights can reach** ({len(conflicts)} pairs): the published J of the first design exceeds "
            "the second's, yet each of its terms (a M_B and the integrals Q, R, S, in both readings) is at most the "
            "second's in this model, so for every choice of non-negative weights its J is the lower:",
            "",
        ]
        lines += [
            f"- {points[i]['label']} (published {points[i]['J']:g}) above {points[j]['label']} (published {points[j]['J']:g})"
            for i, j in conflicts
        ]
    lines += ["", _verdict(points, fits), ""]
    return "\n".join(lines)


def _worst(points, fit) -> str:
    order = sorted(fit["fitted_points"], key=lambda i: -abs(fit["relative_residuals"][i]))[:3]
    return ", ".join(f"{points[i]['label']} {fit['relative_residuals'][i]:+.0%}" for i in order)


def _verdict(points, fits) -> str:
    tolerance = 0.05  # a published J "reproduced" within 5 %
    best = min(READINGS, key=lambda r: (fits[r]["rms_relative_residual"], r != "feedback"))
    same = all(
        abs(fits["feedback"][w] - fits["total"][w]) <= 1e-9 * (1 + abs(fits["feedback"][w]))
        for w in ("w_q", "w_r", "w_s")
    )
    note = (
        " Both readings give the same fit: it sets w_R = 0, dropping the control term."
        if same and fits[best]["w_r"] == 0
        else ""
    )
    unreachable = [
        points[i]["label"]
        for i in fits[best]["fitted_points"]
        if all(abs(fits[r]["relative_residuals"][i]) > tolerance for r in READINGS)
    ]
    reproduced = all(
        abs(fits[best]["relative_residuals"][i]) <= tolerance for i in fits[best]["fitted_points"]
    )
    if reproduced:
        return f"**Verdict:** the {best} reading with the fitted weights reproduces every published J within 5 %.{note}"
    return (
        f"**Verdict:** no reading of the index reproduces the published table: with the best weights "
        f"(the {best} reading, RMS {fits[best]['rms_relative_residual']:.0%}), {len(unreachable)} of "
        f"{len(fits[best]['fitted_points'])} published points stay more than 5 % off in both readings: "
        + "; ".join(unreachable)
        + "."
        + note
    )
