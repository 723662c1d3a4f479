"""The sweep's figures (the paper's Figs. 4-14, redrawn), from the case results and the
saved trajectories (`evaluations.json`); nothing is simulated here."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .cases import LAYOUT, PAPER, WELL_POSED_UU_IDS
from .findings import paper_spacecraft
from .results import Values, write_bytes_atomic
from .tasks import RunResult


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

    def time_plot(cid, name, caption, quantity, ylabel, reference=False):
        curves = [(spec["which"], value) for spec, value in evaluations.find(kind="trajectory", case=cid)]
        if cid not in results or not curves:
            return
        fig, ax = plt.subplots(figsize=(6, 3.6))
        for which, tr in sorted(curves, key=lambda c: c[0] != "initial"):
            ax.plot(tr["t"], quantity(tr), label=f"{which} design")
            if reference:
                ax.plot(tr["t"], np.degrees(tr["theta_ref"]), "--", lw=0.8, label=f"{which} reference")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(ylabel)
        ax.legend()
        ax.grid(alpha=0.3)
        save(fig, name, caption)

    def tip(tr):
        return np.asarray(tr["tip_deflection"])

    def attitude(tr):
        return np.degrees(tr["theta"])

    def tracking(tr):
        return np.degrees(np.subtract(tr["theta"], tr["theta_ref"]))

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
                    ax.step(x, PAPER["results"][c]["xi"], where="mid", ls=":", label=f"case {c} paper")
        ax.set_xlabel("section (root = 1)")
        ax.set_ylabel("xi = A/A0")
        ax.legend()
        ax.grid(alpha=0.3)
        caption = "model against paper" if paper else "this spacecraft (the paper's designs are for its own spacecraft: not shown)"
        save(fig, "fig05_areas_cases_1_2.png", f"Fig. 5: beam area ratios, cases 1 and 2, {caption}")
    time_plot("1", "fig06_tip_case1.png", "Fig. 6: tip deflection, case 1", tip, "tip deflection (m)")
    history_plot(
        ["3", "4", "5", "6", "7", "8", *WELL_POSED_UU_IDS],
        "fig07_J_cases_3_8.png",
        "Fig. 7: performance index, cases 3-8 (and the well-posed UU reruns)",
    )
    time_plot("1", "fig08_attitude_case1.png", "Fig. 8: attitude, case 1", attitude, "Theta (deg)", reference=True)
    time_plot("1", "fig09_tracking_case1.png", "Fig. 9: attitude tracking error, case 1", tracking, "Theta - Theta_ref (deg)")
    time_plot("9", "fig10_tip_case9.png", "Fig. 10: tip deflection, case 9", tip, "tip deflection (m)")
    time_plot("10", "fig11_tip_case10.png", "Fig. 11: tip deflection, case 10", tip, "tip deflection (m)")
    time_plot("11", "fig12_attitude_case11.png", "Fig. 12: attitude, case 11", attitude, "Theta (deg)", reference=True)
    time_plot("11", "fig13_tracking_case11.png", "Fig. 13: attitude tracking error, case 11", tracking, "Theta - Theta_ref (deg)")
    time_plot("11", "fig14_tip_case11.png", "Fig. 14: tip deflection, case 11", tip, "tip deflection (m)")
    return made
