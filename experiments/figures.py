"""The sweep's figures (the paper's Figs. 4-14, redrawn), from the case results and the
saved trajectories (`evaluations.json`); nothing is simulated here."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .engine.results import Values, write_bytes_atomic
from .engine.tasks import RunResult
from .findings import paper_spacecraft
from .paper import LAYOUT, PAPER, WELL_POSED_UU_IDS


def draw(results: dict[str, RunResult], evaluations: Values, out: Path) -> list[tuple[str, str]]:
    """Draw every figure the results allow into `out`; **returns** (file, caption) pairs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    made = []

    def save(fig, name, caption):
        fig.tight_layout()
        png = io.BytesIO()  # rendered first, then written atomically: never a partial file
        fig.savefig(png, format="png", dpi=110)
        write_bytes_atomic(Path(out) / name, png.getvalue())
        plt.close(fig)
        made.append((name, caption))

    def history_plot(cases, name, caption):
        present = [c for c in cases if c in results]
        if not present:
            return
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for c in present:
            ax.plot([h["f"] for h in results[c].record["history"]], label=f"case {c}")
        ax.set_xlabel("iteration")
        ax.set_ylabel("J")
        ax.set_yscale("log")
        ax.legend()
        ax.grid(alpha=0.3)
        save(fig, name, caption)

    def time_plot(cid, name, caption, quantity, reference=None):
        """`quantity(tr)` and `reference(tr)`: (ylabel, [(part, values)]); a planar
        quantity has one unnamed part, a 3-D one a part per component, named in the legend."""
        curves = [
            (spec["which"], value) for spec, value in evaluations.find(kind="trajectory", case=cid)
        ]
        if cid not in results or not curves:
            return
        fig, ax = plt.subplots(figsize=(6, 3.6))
        named = False
        for d, (which, tr) in enumerate(sorted(curves, key=lambda c: c[0] != "initial")):
            ylabel, parts = quantity(tr)
            # (label, parts, 3-D style, planar style): a 3-D figure has a colour per
            # component and a line style per design; the planar ones are as they were.
            lines = [(f"{which} design", parts, {"ls": "-" if d == 0 else "--"}, {})]
            if reference is not None:
                thin = {"ls": ":" if d == 0 else "-.", "lw": 0.8}
                lines.append(
                    (f"{which} reference", reference(tr)[1], thin, {"ls": "--", "lw": 0.8})
                )
            for label, parts, style, planar_style in lines:
                for k, (part, values) in enumerate(parts):
                    if part:
                        named = True
                        ax.plot(tr["t"], values, color=f"C{k}", label=f"{label}, {part}", **style)
                    else:
                        ax.plot(tr["t"], values, label=label, **planar_style)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7 if named else None)
        ax.grid(alpha=0.3)
        save(fig, name, caption)

    # A 3-D trajectory has two tip deflections (in and out of the orbit plane) and, when
    # its evaluation saved them, roll, pitch, yaw and the rotation-vector error phi;
    # an older evaluation of one has the yaw alone.
    def spatial(tr):
        return np.ndim(tr["tip_deflection"]) == 2

    def tip(tr):
        v = np.asarray(tr["tip_deflection"])
        parts = (
            [("in orbit plane", v[:, 0]), ("out of plane", v[:, 1])] if spatial(tr) else [("", v)]
        )
        return "tip deflection (m)", parts

    def angles(tr, key, yaw):
        if key in tr:
            return "roll, pitch, yaw (deg)", list(
                zip(("roll", "pitch", "yaw"), np.degrees(tr[key]).T)
            )
        return (
            ("yaw (deg)", [("yaw", np.degrees(tr[yaw]))])
            if spatial(tr)
            else ("Theta (deg)", [("", np.degrees(tr[yaw]))])
        )

    def attitude(tr):
        return angles(tr, "attitude", "theta")

    def attitude_ref(tr):
        return angles(tr, "attitude_ref", "theta_ref")

    def tracking(tr):
        if "attitude_error" in tr:
            phi = np.degrees(tr["attitude_error"])
            parts = [(f"phi about a{i + 1}", phi[:, i]) for i in range(3)] + [
                ("|phi|", np.linalg.norm(phi, axis=1))
            ]
            return "attitude error phi (deg, rotation vector)", parts
        error = np.degrees(np.subtract(tr["theta"], tr["theta_ref"]))
        return (
            ("yaw - yaw_ref (deg)", [("yaw", error)])
            if spatial(tr)
            else ("Theta - Theta_ref (deg)", [("", error)])
        )

    history_plot(["1", "2"], "fig04_J_cases_1_2.png", "Fig. 4: performance index, cases 1 and 2")
    if any(c in results for c in ("1", "2")):
        # The paper's designs are for the paper's spacecraft: overlaid only on it.
        paper = paper_spacecraft(results)
        fig, ax = plt.subplots(figsize=(6, 3.6))
        x = np.arange(1, LAYOUT.n_sections + 1)
        for c in ("1", "2"):
            if c in results:
                ax.step(x, results[c].final["xi"], where="mid", label=f"case {c} model")
                if paper:
                    ax.step(
                        x, PAPER["results"][c]["xi"], where="mid", ls=":", label=f"case {c} paper"
                    )
        ax.set_xlabel("section (root = 1)")
        ax.set_ylabel("xi = A/A0")
        ax.legend()
        ax.grid(alpha=0.3)
        caption = (
            "model against paper"
            if paper
            else "this spacecraft (the paper's designs are for its own spacecraft: not shown)"
        )
        save(
            fig, "fig05_areas_cases_1_2.png", f"Fig. 5: beam area ratios, cases 1 and 2, {caption}"
        )
    time_plot("1", "fig06_tip_case1.png", "Fig. 6: tip deflection, case 1", tip)
    history_plot(
        ["3", "4", "5", "6", "7", "8", *WELL_POSED_UU_IDS],
        "fig07_J_cases_3_8.png",
        "Fig. 7: performance index, cases 3-8 (and the well-posed UU reruns)",
    )
    time_plot(
        "1",
        "fig08_attitude_case1.png",
        "Fig. 8: attitude, case 1",
        attitude,
        reference=attitude_ref,
    )
    time_plot("1", "fig09_tracking_case1.png", "Fig. 9: attitude tracking error, case 1", tracking)
    time_plot("9", "fig10_tip_case9.png", "Fig. 10: tip deflection, case 9", tip)
    time_plot("10", "fig11_tip_case10.png", "Fig. 11: tip deflection, case 10", tip)
    time_plot(
        "11",
        "fig12_attitude_case11.png",
        "Fig. 12: attitude, case 11",
        attitude,
        reference=attitude_ref,
    )
    time_plot(
        "11", "fig13_tracking_case11.png", "Fig. 13: attitude tracking error, case 11", tracking
    )
    time_plot("11", "fig14_tip_case11.png", "Fig. 14: tip deflection, case 11", tip)
    return made
