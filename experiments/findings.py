"""The paper's findings, checked on the sweep's results: one function per finding.

Each returns a [`Finding`][] (the claim, whether it holds, its numbers and a sentence
that gives them) or None when the cases it needs are not in the results. They read the
case results and the saved evaluations ([`Values`][experiments.engine.results.Values]); none
of them simulates.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np

from .engine.results import Values
from .engine.tasks import RunResult, mapping
from .evaluations import MASS_RAY_FACTORS, design
from .paper import LAYOUT, WELL_POSED_UU_IDS


def paper_spacecraft(results: dict[str, RunResult]) -> bool:
    """Whether every case in `results` ran on the paper's spacecraft: no `--scenario`
    (the label `base_scenario` None) or one whose fields are all the nominal ones."""
    own = [r.run.labels.get("base_scenario") for r in results.values()]
    own = [s for s in own if s is not None]
    nominal = json.loads(json.dumps(mapping(), sort_keys=True))
    return all(json.loads(json.dumps(s, sort_keys=True)) == nominal for s in own)


@dataclasses.dataclass
class Finding:
    """A claim, whether it `holds` on these results (None: a description, no verdict),
    the numbers it rests on, and `detail`, the sentence that gives them."""

    claim: str
    holds: bool | None
    numbers: dict
    detail: str


def _jf_list(final, cases):
    return ", ".join(f"{final[c]['Jf']:.3f}" for c in cases)


def _variation(xi):
    return float(np.sum(np.abs(np.diff(xi))))


def same_design_from_two_starts(
    results,
    evaluations,
    a="1",
    b="2",
    what="Cases 1 and 2 (CU) converge to the same design from different starts",
):
    if a not in results or b not in results:
        return None
    fa, fb = results[a].final, results[b].final
    dxi = float(np.max(np.abs(np.subtract(fa["xi"], fb["xi"]))))
    dg = float(np.max(np.abs(np.log(np.divide(fa["gains"], fb["gains"])))))
    dj = abs(fa["Jf"] - fb["Jf"]) / abs(fa["Jf"])
    return Finding(
        what,
        dxi < 0.02 and dj < 1e-3,
        {"max_area_difference": dxi, "max_log_gain_ratio": dg, "relative_Jf_difference": dj},
        f"max |xi({a}) - xi({b})| = {dxi:.2e}, max |log G({a})/G({b})| = {dg:.2e}, relative Jf difference {dj:.2e}.",
    )


def cases_10_11_same_design(results, evaluations):
    return same_design_from_two_starts(
        results,
        evaluations,
        "10",
        "11",
        "Cases 10 and 11 reach the same design (independent of the start)",
    )


def _mass_constrained(results):
    mc = [c for c in ("3", "4", "5", "6") if c in results]
    free = [c for c in ("1", "2", "7", "8") if c in results]
    return mc, free


def mass_constrained_end_worse(results, evaluations):
    mc, free = _mass_constrained(results)
    if not mc or not free:
        return None
    final = {c: r.final for c, r in results.items()}
    worst_free, best_mc = max(final[c]["Jf"] for c in free), min(final[c]["Jf"] for c in mc)
    return Finding(
        "Mass-constrained cases 3-6 end worse than the mass-free cases 1, 2, 7, 8",
        best_mc > worst_free,
        {"best_mass_constrained_Jf": best_mc, "worst_mass_free_Jf": worst_free},
        f"Jf of 3-6: {_jf_list(final, mc)}; of 1, 2, 7, 8: {_jf_list(final, free)}.",
    )


def mass_constrained_slower(results, evaluations):
    mc, free = _mass_constrained(results)
    if not mc or not free:
        return None
    it_mc = float(np.mean([results[c].record["iteration"] for c in mc]))
    it_free = float(np.mean([results[c].record["iteration"] for c in free]))
    reasons = ", ".join(results[c].record["reason"] for c in mc)
    return Finding(
        "... and are slower",
        it_mc > it_free,
        {"mean_iterations_mass_constrained": it_mc, "mean_iterations_mass_free": it_free},
        f"with this optimizer: mean iterations {it_mc:.1f} (3-6) against {it_free:.1f} (1, 2, 7, 8). With an exact "
        f"projection they do converge (stop reasons: {reasons}).",
    )


def uu_gains_mass(results, evaluations):
    uu = [c for c in ("7", "8") if c in results]
    if not uu:
        return None
    final = {c: r.final for c, r in results.items()}
    grew = all(final[c]["beam_mass"] > final[c]["beam_mass_initial"] for c in uu)
    others = [final[c]["Jf"] for c in ("1", "2", "3", "4", "5", "6") if c in final]
    detail = (
        "M_B: "
        + ", ".join(
            f"case {c} {final[c]['beam_mass_initial']:.3f} -> {final[c]['beam_mass']:.3f} kg"
            for c in uu
        )
        + "."
    )
    numbers = {c: final[c]["beam_mass"] for c in uu}
    if others:
        lowest = all(final[c]["Jf"] <= min(others) for c in uu)
        detail += (
            f" *... and reach the lowest J of cases 1-8*: {'**holds**' if lowest else '**does not hold**'}"
            f" (UU: {_jf_list(final, uu)}; lowest of 1-6: {min(others):.3f})."
        )
    return Finding("UU cases gain mass", grew, numbers, detail)


def own_reference(result: RunResult) -> bool:
    """Whether the case's reference torque is the design's own (Scenario reference
    "design", from its scenario or the sweep's `--reference`), not the paper's fixed one
    ("nominal")."""
    return result.run.scenario.get("reference") == "design"


def uu_rewards_mass(results, evaluations: Values):
    """Cases 7-8 as specified: does J keep falling as the root sections grow?"""
    out = []
    for c in ("7", "8"):
        if c not in results:
            continue
        rows = []
        for k in MASS_RAY_FACTORS:
            hits = evaluations.find(kind="mass_ray", case=c, k=k)
            if not hits:
                return None  # not evaluated: the sweep ran without its evaluation tasks
            value = hits[0][1]
            rows.append(
                (k, value["beam_mass"], value["J"], float(np.degrees(value["theta_ref"][-1])))
            )
        finite = [r for r in rows[1:] if r[2] is not None]
        best = min(finite, key=lambda r: r[2]) if finite else None
        rewards_mass = best is not None and best[2] < 0.5 * rows[0][2]
        record = results[c].record
        detail = (
            f"(case {c}, stopped after {record['iteration']} iterations: '{record['reason']}'). Its final design with the "
            "three root areas scaled by k (same gains): "
            + "; ".join(
                f"k = {k:g}: M_B = {m:.4g} kg, "
                + (f"J = {j:.4g}" if j is not None else "solve failed (step limit)")
                + f", Theta_ref(t_f) = {th:.1f} deg"
                for k, m, j, th in rows
            )
            + "."
        )
        if rewards_mass:
            detail += (
                f" The lowest J on this ray is {best[2]:.4g} at k = {best[0]:g} (M_B = {best[1]:.4g} kg), "
                f"{100 * (1 - best[2] / rows[0][2]):.0f} % below the optimizer's final design. "
                + (
                    "The reference torque is fixed, so a heavier spacecraft is turned through a smaller angle (the "
                    "target is 0 deg), less structure is excited, and J, which measures tracking of the design's own "
                    "rigid reference, does not charge the missed slew: the index rewards mass far past any sensible "
                    "spacecraft"
                    if not own_reference(results[c])
                    else "The reference torque is the design's own (reference = 'design'), so each design's rigid "
                    "reference performs the commanded slew; J still falls along the ray, so the index rewards mass "
                    "far past any sensible spacecraft"
                )
                + (
                    ", and in this model the paper's UU designs (7.2 and 6.9 kg) cannot be minima. "
                    if paper_spacecraft(results)
                    else ". "
                )
                + "Whether a finite minimizer exists out there this probe does not settle (with the gains fixed, "
                "J is not monotone in k). The reruns 7-mass and 8-mass add the paper's own mass weight, which "
                "makes UU well posed."
            )
        out.append(
            Finding(
                "Cases 7-8 as specified (a = 0) end far from any minimum: J keeps falling as mass is added",
                rewards_mass,
                {
                    "case": c,
                    "ray": [
                        {"k": k, "beam_mass": m, "J": j, "theta_ref_end_deg": th}
                        for k, m, j, th in rows
                    ],
                },
                detail,
            )
        )
    return out or None


def uu_depends_on_start(results, evaluations):
    if "7" not in results or "8" not in results:
        return None
    dxi = float(np.max(np.abs(np.subtract(results["7"].final["xi"], results["8"].final["xi"]))))
    return Finding(
        "UU designs depend on the start",
        dxi > 0.02,
        {"max_area_difference": dxi},
        f"max |xi(7) - xi(8)| = {dxi:.3f}.",
    )


def well_posed_uu(results, evaluations):
    wp = [c for c in WELL_POSED_UU_IDS if c in results]
    if not wp:
        return None
    out = [
        Finding(
            "Well-posed UU (J with a = 0.1 per kg, the paper's full-index weight)",
            None,
            {c: results[c].final["Jf"] for c in wp},
            "; ".join(
                f"case {c}: stop '{results[c].record['reason']}' after {results[c].record['iteration']} "
                f"iterations, M_B {results[c].final['beam_mass_initial']:.3f} -> {results[c].final['beam_mass']:.3f} kg, "
                f"Jf = {results[c].final['Jf']:.4f} (of which a M_B = "
                f"{results[c].run.scenario['mass_weight'] * results[c].final['beam_mass']:.4f})"
                for c in wp
            )
            + ".",
        )
    ]
    if len(wp) == 2:
        a, b = wp
        fa, fb = results[a].final, results[b].final
        dxi = float(np.max(np.abs(np.subtract(fa["xi"], fb["xi"]))))
        dj = abs(fa["Jf"] - fb["Jf"]) / abs(fa["Jf"])
        out.append(
            Finding(
                "... and depend on the start",
                dxi > 0.02 or dj > 1e-3,
                {"max_area_difference": dxi, "relative_Jf_difference": dj},
                f"max |xi({a}) - xi({b})| = {dxi:.3f}, relative Jf difference {dj:.2e}.",
            )
        )
    return out


def mass_only_to_lower_bound(results, evaluations):
    if "9" not in results:
        return None
    f = results["9"].final
    at_low = float(np.max(np.abs(np.subtract(f["xi"], 0.5))))
    return Finding(
        "Case 9 (mass only) drives every xi to the lower bound",
        at_low < 1e-9,
        {"max_distance_to_bound": at_low, "beam_mass": f["beam_mass"], "Jf": f["Jf"]},
        f"max |xi - 0.5| = {at_low:.1e}, M_B = {f['beam_mass']:.3f} kg, Jf = {f['Jf']:.3f}"
        + (" (paper 80.00)." if paper_spacecraft(results) else "."),
    )


def mass_term_sharpens_areas(results, evaluations):
    out = []
    for full, base in (("10", "1"), ("11", "5")):
        if full in results and base in results:
            ff, fb = results[full].final, results[base].final
            tv_full, tv_base = _variation(ff["xi"]), _variation(fb["xi"])
            out.append(
                Finding(
                    f"Case {full} (mass in J) has sharper area changes than case {base}",
                    tv_full > tv_base,
                    {"total_variation": tv_full, "total_variation_base": tv_base},
                    f"Total variation sum|xi_(i+1) - xi_i|: {tv_full:.3f} against {tv_base:.3f}; "
                    f"M_B {ff['beam_mass']:.3f} against {fb['beam_mass']:.3f} kg.",
                )
            )
    return out or None


def orbit_changes_design(results, evaluations: Values):
    """The headline: designs optimised with and without orbital dynamics, each flown in
    both worlds. Its numbers hold the two designs and the 2 x 2 table of J."""
    out = []
    for cid in ("1", "10"):
        free = f"{cid}-no-orbit"
        if cid not in results or free not in results:
            continue
        cross = {}
        for source in (cid, free):
            for world in (cid, free):
                hits = evaluations.find(kind="cross", case=world, design_of=source)
                if not hits:
                    return None
                cross[(source, world)] = hits[0][1]["J"]
        g_orbit, g_free = design(results[cid]), design(results[free])
        diff = np.asarray(g_free) - np.asarray(g_orbit)
        penalty = cross[(free, cid)] - cross[(cid, cid)]
        moved = float(np.max(np.abs(LAYOUT.areas(diff))))
        out.append(
            Finding(
                f"Designs optimised with orbital dynamics differ from those without (case {cid})",
                moved > 0.01,
                {
                    "case": cid,
                    "orbit_design": g_orbit,
                    "no_orbit_design": g_free,
                    "J": {
                        "orbit design, orbit world": cross[(cid, cid)],
                        "orbit design, no-orbit world": cross[(cid, free)],
                        "no-orbit design, orbit world": cross[(free, cid)],
                        "no-orbit design, no-orbit world": cross[(free, free)],
                    },
                    "largest_area_difference": moved,
                    "cost_of_ignoring_orbit": penalty,
                },
                f"Largest area difference {moved:.3f}; flying the no-orbit design in orbit costs {penalty:+.4f} in J "
                f"({100 * penalty / cross[(cid, cid)]:+.2f} %).",
            )
        )
    return out or None


FINDINGS = (
    same_design_from_two_starts,
    cases_10_11_same_design,
    mass_constrained_end_worse,
    mass_constrained_slower,
    uu_gains_mass,
    uu_rewards_mass,
    uu_depends_on_start,
    well_posed_uu,
    mass_only_to_lower_bound,
    mass_term_sharpens_areas,
    orbit_changes_design,
)


def all_findings(results: dict[str, RunResult], evaluations: Values) -> list[Finding]:
    """Every finding that the results (and evaluations) allow, in the report's order."""
    out = []
    for finding in FINDINGS:
        value = finding(results, evaluations)
        if value is None:
            continue
        out.extend(value if isinstance(value, list) else [value])
    return out
