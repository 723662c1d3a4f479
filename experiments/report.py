"""The sweep's Markdown report (paper's Tables 4-6 side by side, findings) and figures."""

from __future__ import annotations

from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import csid_jax as cj

from .cases import PAPER, WELL_POSED_UU_IDS, get_case

_simulate = eqx.filter_jit(cj.simulate)
_J = eqx.filter_jit(cj.performance_index)


def _gamma(result, which="final"):
    if which == "initial":
        return cj.from_scaled(np.array(result["record"]["history"][0]["z"]), 10)
    return cj.from_scaled(np.array(result["record"]["state"]["z"]), 10)


def _fmt(v, digits=3):
    if v is None:
        return "-"
    if abs(v) < 0.1:
        return f"{v:.{digits}g}"
    return f"{v:.{digits}f}" if abs(v) < 1e4 else f"{v:.3g}"


def _side_by_side(results: dict, cases: list[str], title: str) -> list[str]:
    """Model against paper; a variant case ("7-mass") is set beside its paper case ("7")."""
    present = [c for c in cases if c in results]
    if not present:
        return []
    lines = [f"### {title}", ""]
    header = "| |" + "|".join(f" case {c} paper | case {c} model " for c in present) + "|"
    lines += [header, "|---|" + "---|---|" * len(present)]
    rows = [(f"xi{i + 1}", lambda p, r, i=i: (p["xi"][i], r["final"]["xi"][i])) for i in range(10)]
    rows += [
        ("M_B (kg)", lambda p, r: (p["M_B"], r["final"]["beam_mass"])),
        ("J0", lambda p, r: (p["J0"], r["final"]["J0"])),
        ("Jf", lambda p, r: (p["Jf"], r["final"]["Jf"])),
    ]
    rows += [(f"G{i + 1}", lambda p, r, i=i: (p["G"][i], r["final"]["gains"][i])) for i in range(4)]
    for name, get in rows:
        cells = []
        for c in present:
            paper_v, model_v = get(PAPER["results"][c.split("-")[0]], results[c])
            cells.append(f" {_fmt(paper_v)} | {_fmt(model_v, 4)} ")
        lines.append(f"| {name} |" + "|".join(cells) + "|")
    return lines + [""]


def _convergence_table(results: dict) -> list[str]:
    lines = [
        "| case | set | optimizer | iterations | J + gradient evaluations | J-only evaluations | failed sims | stop | pg norm | lowest J seen (iteration) | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cid, r in results.items():
        rec = r["record"]
        values = [h["f"] for h in rec["history"]]
        best = int(np.argmin(values))
        lines.append(
            f"| {cid} | {r['constraints']} | {r['optimizer']} | {rec['iteration']} | {rec['n_gradients']} | "
            f"{rec['n_values']} | {rec['n_failures']} | {rec['reason']} | {rec['history'][-1]['pg_norm']:.2e} | "
            f"{values[best]:.4f} ({best}) | {rec['elapsed']:.0f} |"
        )
    return lines + [""]


def _variation(xi):
    return float(np.sum(np.abs(np.diff(xi))))


def _jf_list(f, cases):
    return ", ".join("{:.3f}".format(f[c]["Jf"]) for c in cases)


def _findings(results: dict, scenarios: dict) -> list[str]:
    lines = ["## Findings of the paper, checked with this model", ""]
    f = {c: r["final"] for c, r in results.items()}

    def verdict(ok):
        return "**holds**" if ok else "**does not hold**"

    if "1" in f and "2" in f:
        dxi = np.max(np.abs(np.subtract(f["1"]["xi"], f["2"]["xi"])))
        dg = np.max(np.abs(np.log(np.divide(f["1"]["gains"], f["2"]["gains"]))))
        dj = abs(f["1"]["Jf"] - f["2"]["Jf"]) / abs(f["1"]["Jf"])
        lines.append(
            f"- *Cases 1 and 2 (CU) converge to the same design from different starts*: {verdict(dxi < 0.02 and dj < 1e-3)}. "
            f"max |xi(1) - xi(2)| = {dxi:.2e}, max |log G(1)/G(2)| = {dg:.2e}, relative Jf difference {dj:.2e}."
        )
    if "10" in f and "11" in f:
        dxi = np.max(np.abs(np.subtract(f["10"]["xi"], f["11"]["xi"])))
        dj = abs(f["10"]["Jf"] - f["11"]["Jf"]) / abs(f["10"]["Jf"])
        lines.append(
            f"- *Cases 10 and 11 reach the same design (independent of the start)*: {verdict(dxi < 0.02 and dj < 1e-3)}. "
            f"max |xi(10) - xi(11)| = {dxi:.2e}, relative Jf difference {dj:.2e}."
        )
    mc = [c for c in ("3", "4", "5", "6") if c in f]
    free = [c for c in ("1", "2", "7", "8") if c in f]
    if mc and free:
        worst_free = max(f[c]["Jf"] for c in free)
        best_mc = min(f[c]["Jf"] for c in mc)
        it_mc = np.mean([results[c]["record"]["iteration"] for c in mc])
        it_free = np.mean([results[c]["record"]["iteration"] for c in free])
        lines.append(
            f"- *Mass-constrained cases 3-6 end worse than the mass-free cases 1, 2, 7, 8*: {verdict(best_mc > worst_free)}. "
            f"Jf of 3-6: {_jf_list(f, mc)}; of 1, 2, 7, 8: {_jf_list(f, free)}."
        )
        lines.append(
            f"- *... and are slower*: {verdict(it_mc > it_free)} with this optimizer: mean iterations {it_mc:.1f} (3-6) "
            f"against {it_free:.1f} (1, 2, 7, 8). With an exact projection they do converge "
            f"(stop reasons: {', '.join(results[c]['record']['reason'] for c in mc)})."
        )
    uu = [c for c in ("7", "8") if c in f]
    if uu:
        grew = all(f[c]["beam_mass"] > f[c]["beam_mass_initial"] for c in uu)
        others = [v["Jf"] for k, v in f.items() if k in ("1", "2", "3", "4", "5", "6")]
        lines.append(
            f"- *UU cases gain mass*: {verdict(grew)}. M_B: "
            + ", ".join(f"case {c} {f[c]['beam_mass_initial']:.3f} -> {f[c]['beam_mass']:.3f} kg" for c in uu)
            + "."
            + (
                f" *... and reach the lowest J of cases 1-8*: {verdict(all(f[c]['Jf'] <= min(others) for c in uu))}"
                f" (UU: {_jf_list(f, uu)}; lowest of 1-6: {min(others):.3f})."
                if others
                else ""
            )
        )
        # Does J keep rewarding mass? Grow the root sections of the final design.
        for c in uu:
            g = np.asarray(_gamma(results[c]))
            rows = []
            for k in (1.0, 4.0, 16.0, 64.0, 256.0, 1024.0, 4096.0):
                gk = g.copy()
                gk[:3] *= k
                ends = jnp.stack([jnp.zeros(()), scenarios[c].t_final])
                tr = _simulate(jnp.asarray(gk), scenarios[c], ends, throw=False)
                mass = float(cj.beam_mass(jnp.asarray(gk[:10]), scenarios[c]))
                j = float(_J(jnp.asarray(gk), scenarios[c], throw=False))  # NaN: solve failed
                rows.append((k, mass, j, float(np.degrees(tr.theta_ref[-1]))))
            finite = [r for r in rows[1:] if np.isfinite(r[2])]
            best = min(finite, key=lambda r: r[2]) if finite else None
            rewards_mass = best is not None and best[2] < 0.5 * rows[0][2]
            lines.append(
                f"- *Cases 7-8 as specified (a = 0) end far from any minimum: J keeps falling as mass is added* "
                f"(case {c}, stopped after {results[c]['record']['iteration']} iterations: "
                f"'{results[c]['record']['reason']}'): {verdict(rewards_mass)}. Its final design with the three root areas scaled by k "
                "(same gains): "
                + "; ".join(
                    f"k = {k:g}: M_B = {m:.4g} kg, "
                    + (f"J = {j:.4g}" if np.isfinite(j) else "solve failed (step limit)")
                    + f", Theta_ref(t_f) = {th:.1f} deg"
                    for k, m, j, th in rows
                )
                + "."
                + (
                    f" The lowest J on this ray is {best[2]:.4g} at k = {best[0]:g} (M_B = {best[1]:.4g} kg), "
                    f"{100 * (1 - best[2] / rows[0][2]):.0f} % below the optimizer's final design. The reference "
                    "torque is fixed, so a heavier spacecraft is turned through a smaller angle (the target is "
                    "0 deg), less structure is excited, and J, which measures tracking of the design's own rigid "
                    "reference, does not charge the missed slew: the index rewards mass far past any sensible "
                    "spacecraft, and in this model the paper's UU designs (7.2 and 6.9 kg) cannot be minima. "
                    "Whether a finite minimizer exists out there this probe does not settle (with the gains fixed, "
                    "J is not monotone in k). The reruns 7-mass and 8-mass add the paper's own mass weight, which "
                    "makes UU well posed."
                    if rewards_mass
                    else ""
                )
            )
        if len(uu) == 2:
            dxi = np.max(np.abs(np.subtract(f["7"]["xi"], f["8"]["xi"])))
            lines.append(f"- *UU designs depend on the start*: {verdict(dxi > 0.02)}. max |xi(7) - xi(8)| = {dxi:.3f}.")
    wp = [c for c in WELL_POSED_UU_IDS if c in f]
    if wp:
        lines.append(
            "- *Well-posed UU (J with a = 0.1 per kg, the paper's full-index weight)*: "
            + "; ".join(
                f"case {c}: stop '{results[c]['record']['reason']}' after {results[c]['record']['iteration']} "
                f"iterations, M_B {f[c]['beam_mass_initial']:.3f} -> {f[c]['beam_mass']:.3f} kg, "
                f"Jf = {f[c]['Jf']:.4f} (of which a M_B = {float(scenarios[c].mass_weight) * f[c]['beam_mass']:.4f})"
                for c in wp
            )
            + "."
        )
        if len(wp) == 2:
            a, b = wp
            dxi = np.max(np.abs(np.subtract(f[a]["xi"], f[b]["xi"])))
            dj = abs(f[a]["Jf"] - f[b]["Jf"]) / abs(f[a]["Jf"])
            lines.append(
                f"- *... and depend on the start*: {verdict(dxi > 0.02 or dj > 1e-3)}. "
                f"max |xi({a}) - xi({b})| = {dxi:.3f}, relative Jf difference {dj:.2e}."
            )
    if "9" in f:
        at_low = np.max(np.abs(np.subtract(f["9"]["xi"], 0.5)))
        lines.append(
            f"- *Case 9 (mass only) drives every xi to the lower bound*: {verdict(at_low < 1e-9)}. "
            f"max |xi - 0.5| = {at_low:.1e}, M_B = {f['9']['beam_mass']:.3f} kg, Jf = {f['9']['Jf']:.3f} (paper 80.00)."
        )
    for full, base in (("10", "1"), ("11", "5")):
        if full in f and base in f:
            tv_full, tv_base = _variation(f[full]["xi"]), _variation(f[base]["xi"])
            lines.append(
                f"- *Case {full} (mass in J) has sharper area changes than case {base}*: {verdict(tv_full > tv_base)}. "
                f"Total variation sum|xi_(i+1) - xi_i|: {tv_full:.3f} against {tv_base:.3f}; "
                f"M_B {f[full]['beam_mass']:.3f} against {f[base]['beam_mass']:.3f} kg."
            )
    for cid in ("1", "10"):
        nid = f"{cid}-no-orbit"
        if cid in results and nid in results:
            g_orbit, g_free = _gamma(results[cid]), _gamma(results[nid])
            sc_orbit, sc_free = scenarios[cid], scenarios[nid]
            cross = {
                (a, b): float(_J(jnp.asarray(g), s))
                for a, g in (("orbit design", g_orbit), ("no-orbit design", g_free))
                for b, s in (("orbit world", sc_orbit), ("no-orbit world", sc_free))
            }
            diff = np.asarray(g_free) - np.asarray(g_orbit)
            lines += [
                "",
                f"**Headline, case {cid}: designs optimised with and without orbital dynamics.**",
                "",
                "| variable | orbit modeled | orbit unmodeled | difference |",
                "|---|---|---|---|",
            ]
            names = [f"xi{i + 1}" for i in range(10)] + ["G1", "G2", "G3", "G4"]
            for name, a, b, d in zip(names, g_orbit, g_free, diff):
                lines.append(f"| {name} | {a:.4f} | {b:.4f} | {d:+.4f} |")
            lines += [
                "",
                "| J of ... evaluated in ... | orbit world | no-orbit world |",
                "|---|---|---|",
                f"| design optimised with orbit | {cross[('orbit design', 'orbit world')]:.4f} | {cross[('orbit design', 'no-orbit world')]:.4f} |",
                f"| design optimised without orbit | {cross[('no-orbit design', 'orbit world')]:.4f} | {cross[('no-orbit design', 'no-orbit world')]:.4f} |",
                "",
            ]
            penalty = cross[("no-orbit design", "orbit world")] - cross[("orbit design", "orbit world")]
            moved = float(np.max(np.abs(diff[:10])))
            lines.append(
                f"- *Designs optimised with orbital dynamics differ from those without* (case {cid}): "
                f"{verdict(moved > 0.01)}. Largest area difference {moved:.3f}; flying the no-orbit design in orbit "
                f"costs {penalty:+.4f} in J ({100 * penalty / cross[('orbit design', 'orbit world')]:+.2f} %)."
            )
    return lines + [""]


def _figures(results: dict, scenarios: dict, out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []

    def save(fig, name, caption):
        fig.tight_layout()
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        made.append((name, caption))

    def history_plot(cases, name, caption):
        present = [c for c in cases if c in results]
        if not present:
            return
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for c in present:
            ax.plot([h["f"] for h in results[c]["record"]["history"]], label=f"case {c}")
        ax.set_xlabel("iteration")
        ax.set_ylabel("J")
        ax.set_yscale("log")
        ax.legend()
        ax.grid(alpha=0.3)
        save(fig, name, caption)

    def trajectories(cid):
        sc = scenarios[cid]
        ts = jnp.linspace(0.0, 1.0, 721) * sc.t_final
        return [(_simulate(jnp.asarray(_gamma(results[cid], w)), sc, ts), w) for w in ("initial", "final")]

    def time_plot(cid, name, caption, quantity, ylabel):
        if cid not in results:
            return
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for tr, which in trajectories(cid):
            ax.plot(tr.t, quantity(tr), label=f"{which} design")
            if quantity is _attitude:
                ax.plot(tr.t, np.degrees(np.asarray(tr.theta_ref)), "--", lw=0.8, label=f"{which} reference")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.legend()
        ax.grid(alpha=0.3)
        save(fig, name, caption)

    history_plot(["1", "2"], "fig04_J_cases_1_2.png", "Fig. 4: performance index, cases 1 and 2")
    if any(c in results for c in ("1", "2")):
        fig, ax = plt.subplots(figsize=(6, 3.6))
        x = np.arange(1, 11)
        for c in ("1", "2"):
            if c in results:
                ax.step(x, results[c]["final"]["xi"], where="mid", label=f"case {c} model")
                ax.step(x, PAPER["results"][c]["xi"], where="mid", ls=":", label=f"case {c} paper")
        ax.set_xlabel("section (root = 1)")
        ax.set_ylabel("xi = A/A0")
        ax.legend()
        ax.grid(alpha=0.3)
        save(fig, "fig05_areas_cases_1_2.png", "Fig. 5: beam area ratios, cases 1 and 2, model against paper")
    time_plot("1", "fig06_tip_case1.png", "Fig. 6: tip deflection, case 1", _tip, "tip deflection (m)")
    history_plot(
        ["3", "4", "5", "6", "7", "8", *WELL_POSED_UU_IDS],
        "fig07_J_cases_3_8.png",
        "Fig. 7: performance index, cases 3-8 (and the well-posed UU reruns)",
    )
    time_plot("1", "fig08_attitude_case1.png", "Fig. 8: attitude, case 1", _attitude, "Theta (deg)")
    time_plot("1", "fig09_tracking_case1.png", "Fig. 9: attitude tracking error, case 1", _tracking, "Theta - Theta_ref (deg)")
    time_plot("9", "fig10_tip_case9.png", "Fig. 10: tip deflection, case 9", _tip, "tip deflection (m)")
    time_plot("10", "fig11_tip_case10.png", "Fig. 11: tip deflection, case 10", _tip, "tip deflection (m)")
    time_plot("11", "fig12_attitude_case11.png", "Fig. 12: attitude, case 11", _attitude, "Theta (deg)")
    time_plot("11", "fig13_tracking_case11.png", "Fig. 13: attitude tracking error, case 11", _tracking, "Theta - Theta_ref (deg)")
    time_plot("11", "fig14_tip_case11.png", "Fig. 14: tip deflection, case 11", _tip, "tip deflection (m)")
    return [f"![{cap}]({name})\n\n*{cap}*\n" for name, cap in made]


def _tip(tr):
    return np.asarray(tr.tip_deflection)


def _attitude(tr):
    return np.degrees(np.asarray(tr.theta))


def _tracking(tr):
    return np.degrees(np.asarray(tr.theta - tr.theta_ref))


def _failures(failed: dict) -> list[str]:
    if not failed:
        return []
    lines = [
        "## Failed cases",
        "",
        f"{len(failed)} case(s) failed and are missing from every table below: "
        + ", ".join(failed)
        + ". Their case files keep the last completed iteration; `--resume` continues them.",
        "",
    ]
    for cid, r in failed.items():
        lines += [f"- **case {cid}**: {r['failure']['error']}", ""]
        if r["failure"]["traceback"]:
            lines += ["  ```", *("  " + t for t in r["failure"]["traceback"].rstrip().splitlines()), "  ```", ""]
    return lines


def write_report(
    results: dict,
    out: Path,
    *,
    overrides=None,
    figures=True,
    orbit=True,
    wall: float | None = None,
    jobs: int = 1,
    failed: dict | None = None,
) -> Path:
    """Write `out/report.md` (and figures) from the finished case results; `wall` (s) is
    the sweep's wall time with `jobs` cases at once; `failed` (case id -> `{"failure":
    {"error", "traceback"}}`) are named with their reason."""
    from .sweep import write_atomic

    overrides = overrides or {}
    scenarios = {cid: get_case(cid, orbit=orbit).scenario(**overrides) for cid in results}
    lines = [
        "# csid_jax: the paper's Section V redone",
        "",
        f"Orbital dynamics {'modeled' if orbit else 'unmodeled (mu = 0) for every case'}."
        + (f" Scenario overrides: {overrides}." if overrides else " Nominal scenario (docs/model.md)."),
        "Paper values are from `experiments/paper_tables.json`; 'model' is this package. "
        "The weights are calibrated only so that J0(case 1) = 111.73; every other number is a prediction.",
        "",
        *_failures(failed or {}),
        "## Convergence",
        "",
        *(
            [
                f"Sweep wall time of this invocation {wall:.0f} s with {jobs} case(s) at once (after --resume it "
                "counts only what this invocation ran); per case below, the optimizer's time summed over "
                "invocations (compile included).",
                "",
            ]
            if wall is not None
            else []
        ),
        *_convergence_table(results),
        "## Tables side by side",
        "",
        *_side_by_side(results, ["1", "2"], "Table 4: cases 1-2"),
        *_side_by_side(results, ["3", "4", "5", "6", "7", "8"], "Table 5: cases 3-8"),
        *_side_by_side(results, ["9", "10", "11"], "Table 6: cases 9-11"),
        *_side_by_side(
            results,
            WELL_POSED_UU_IDS,
            "Well-posed UU: cases 7 and 8 with the mass weight a = 0.1 per kg (paper: its cases 7 and 8, a = 0)",
        ),
        *_findings(results, scenarios),
    ]
    if figures:
        lines += ["## Figures", "", *_figures(results, scenarios, out)]
    path = out / "report.md"
    write_atomic(path, "\n".join(lines) + "\n")
    return path
