"""The sweep's Markdown report: the paper's Tables 4-6 side by side, convergence, the
findings and the figures. Rendering only: it reads results, findings and figure files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .cases import PAPER, WELL_POSED_UU_IDS
from .findings import Finding
from .results import CaseResult, scenario_fields, write_text_atomic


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
    rows = [(f"xi{i + 1}", lambda p, r, i=i: (p["xi"][i], r.final["xi"][i])) for i in range(10)]
    rows += [
        ("M_B (kg)", lambda p, r: (p["M_B"], r.final["beam_mass"])),
        ("J0", lambda p, r: (p["J0"], r.final["J0"])),
        ("Jf", lambda p, r: (p["Jf"], r.final["Jf"])),
    ]
    rows += [(f"G{i + 1}", lambda p, r, i=i: (p["G"][i], r.final["gains"][i])) for i in range(4)]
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
        rec = r.record
        values = [h["f"] for h in rec["history"]]
        best = int(np.argmin(values))
        lines.append(
            f"| {cid} | {r.settings.constraints} | {r.settings.optimizer} | {rec['iteration']} | {rec['n_gradients']} | "
            f"{rec['n_values']} | {rec['n_failures']} | {rec['reason']} | {rec['history'][-1]['pg_norm']:.2e} | "
            f"{values[best]:.4f} ({best}) | {rec['elapsed']:.0f} |"
        )
    return lines + [""]


def _finding_lines(findings: list[Finding]) -> list[str]:
    lines = ["## Findings of the paper, checked with this model", ""]
    for f in findings:
        verdict = "" if f.holds is None else (" **holds**." if f.holds else " **does not hold**.")
        lines.append(f"- *{f.claim}*:{verdict} {f.detail}")
        if "orbit_design" in f.numbers:
            lines += _headline_tables(f)
    return lines + [""]


def _headline_tables(f: Finding) -> list[str]:
    n = f.numbers
    names = [f"xi{i + 1}" for i in range(10)] + ["G1", "G2", "G3", "G4"]
    lines = [
        "",
        f"**Headline, case {n['case']}: designs optimised with and without orbital dynamics.**",
        "",
        "| variable | orbit modeled | orbit unmodeled | difference |",
        "|---|---|---|---|",
    ]
    for name, a, b in zip(names, n["orbit_design"], n["no_orbit_design"]):
        lines.append(f"| {name} | {a:.4f} | {b:.4f} | {b - a:+.4f} |")
    j = n["J"]
    return lines + [
        "",
        "| J of ... evaluated in ... | orbit world | no-orbit world |",
        "|---|---|---|",
        f"| design optimised with orbit | {j['orbit design, orbit world']:.4f} | {j['orbit design, no-orbit world']:.4f} |",
        f"| design optimised without orbit | {j['no-orbit design, orbit world']:.4f} | {j['no-orbit design, no-orbit world']:.4f} |",
        "",
    ]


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
        lines += [f"- **case {cid}**: {r.failure['error']}", ""]
        if r.failure["traceback"]:
            lines += ["  ```", *("  " + t for t in r.failure["traceback"].rstrip().splitlines()), "  ```", ""]
    return lines


def _base_scenario(results: dict, source: str | None) -> str:
    """The base scenario of the case files in words ("" when every one is nominal): the
    fields in which it differs from the nominal scenario."""
    scenarios = {json.dumps(r.settings.scenario, sort_keys=True) for r in results.values() if r.settings is not None}
    if scenarios <= {"null"}:
        return ""
    if len(scenarios) > 1:
        return "The case files were run on different base scenarios: see each case file's `scenario`."
    fields = json.loads(scenarios.pop())
    nominal = scenario_fields(None)
    changed = [f"{k} = {_value(fields[k])}" for k in nominal if k in fields and fields[k] != nominal[k]]
    where = f" (`{source}`)" if source else ""
    return f"Base scenario{where}: the nominal one with " + (", ".join(changed) if changed else "no field changed") + "."


def _value(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(map(_value, v)) + "]"
    return f"{v:.10g}" if isinstance(v, float) else repr(v)


def write_report(
    results: dict[str, CaseResult],
    out: Path,
    *,
    findings: list[Finding],
    figures: list[tuple[str, str]],
    overrides: dict | None = None,
    orbit: bool = True,
    scenario_source: str | None = None,
    wall: float | None = None,
    jobs: int = 1,
    failed: dict[str, CaseResult] | None = None,
) -> Path:
    """Write `out/report.md` from every finished case in `results`, the `findings` and
    the drawn `figures` ((file, caption) pairs); `wall` (s) is this invocation's wall
    time with `jobs` cases at once; `failed` cases are named with their reason. The base
    scenario is read from the case files (`scenario_source`: the file it came from)."""
    overrides = overrides or {}
    base = _base_scenario(results, scenario_source)
    lines = [
        "# csid_jax: the paper's Section V redone",
        "",
        f"Orbital dynamics {'modeled' if orbit else 'unmodeled (mu = 0) for every case'}."
        + (f" {base}" if base else "")
        + (f" Scenario overrides: {overrides}." if overrides else "" if base else " Nominal scenario (docs/model.md)."),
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
        *_finding_lines(findings),
    ]
    if figures:
        lines += ["## Figures", "", *(f"![{cap}]({name})\n\n*{cap}*\n" for name, cap in figures)]
    path = Path(out) / "report.md"
    write_text_atomic(path, "\n".join(lines) + "\n")
    return path
