"""The sweep's Markdown report: the paper's Tables 4-6 side by side, convergence, where
each case's rigid reference ends against the commanded slew, the findings and the
figures. On a spacecraft other than the paper's (a `--scenario` file) the paper's values
are left out and its findings are labelled as the paper's. Rendering only: it reads
results, findings and figure files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import csid_jax as cj

from .engine.results import write_text_atomic
from .engine.tasks import RunResult
from .findings import Finding, own_reference, paper_spacecraft
from .paper import LAYOUT, PAPER, WELL_POSED_UU_IDS, gains_text

AREAS = [f"xi{i + 1}" for i in range(LAYOUT.n_sections)]


def _fmt(v, digits=3):
    if v is None:
        return "-"
    if abs(v) < 0.1:
        return f"{v:.{digits}g}"
    return f"{v:.{digits}f}" if abs(v) < 1e4 else f"{v:.3g}"


def _side_by_side(results: dict, cases: list[str], title: str, paper: bool = True) -> list[str]:
    """Model against paper; a variant case ("7-mass") is set beside its paper case ("7").
    Without `paper` (another spacecraft), the model's columns alone."""
    present = [c for c in cases if c in results]
    if not present:
        return []
    lines = [f"### {title}", ""]
    if not paper:
        return lines + _model_table(results, present) + [""]
    header = "| |" + "|".join(f" case {c} paper | case {c} model " for c in present) + "|"
    lines += [header, "|---|" + "---|---|" * len(present)]
    rows = [
        (name, lambda p, r, i=i: (p["xi"][i], r.final["xi"][i])) for i, name in enumerate(AREAS)
    ]
    rows += [
        ("M_B (kg)", lambda p, r: (p["M_B"], r.final["beam_mass"])),
        ("J0", lambda p, r: (p["J0"], r.final["J0"])),
        ("Jf", lambda p, r: (p["Jf"], r.final["Jf"])),
    ]
    rows += [
        (name, lambda p, r, i=i: (p["G"][i], r.final["gains"][i]))
        for i, name in enumerate(LAYOUT.gain_names)
    ]
    for name, get in rows:
        cells = []
        for c in present:
            paper_v, model_v = get(PAPER["results"][c.split("-")[0]], results[c])
            cells.append(f" {_fmt(paper_v)} | {_fmt(model_v, 4)} ")
        lines.append(f"| {name} |" + "|".join(cells) + "|")
    return lines + [""]


def _model_table(results: dict, present: list[str]) -> list[str]:
    """The final designs of `present`, one column per case (no paper values)."""
    lines = [
        "| |" + "|".join(f" case {c} " for c in present) + "|",
        "|---|" + "---|" * len(present),
    ]
    rows = [(name, lambda f, i=i: f["xi"][i]) for i, name in enumerate(AREAS)]
    rows += [
        ("M_B (kg)", lambda f: f["beam_mass"]),
        ("J0", lambda f: f["J0"]),
        ("Jf", lambda f: f["Jf"]),
    ]
    rows += [(name, lambda f, i=i: f["gains"][i]) for i, name in enumerate(LAYOUT.gain_names)]
    # A --scenario that designs the actuator's or sensor's position (s = x / L).
    placed = dict.fromkeys(n for c in present for n in results[c].final.get("positions", {}))
    rows += [(f"{n} (x/L)", lambda f, n=n: f.get("positions", {}).get(n)) for n in placed]
    for name, get in rows:
        lines.append(
            f"| {name} |" + "|".join(f" {_fmt(get(results[c].final), 4)} " for c in present) + "|"
        )
    return lines


def _tables(results: dict, paper: bool) -> list[str]:
    """The final designs by the paper's tables: beside the paper's values on its
    spacecraft, alone on another."""
    groups = [
        (["1", "2"], "Table 4: cases 1-2", "Cases 1-2 (CU; the setup of the paper's Table 4)"),
        (
            ["3", "4", "5", "6", "7", "8"],
            "Table 5: cases 3-8",
            "Cases 3-8 (the setup of the paper's Table 5)",
        ),
        (["9", "10", "11"], "Table 6: cases 9-11", "Cases 9-11 (the setup of the paper's Table 6)"),
        (
            WELL_POSED_UU_IDS,
            "Well-posed UU: cases 7 and 8 with the mass weight a = 0.1 per kg (paper: its cases 7 and 8, a = 0)",
            "Well-posed UU: cases 7 and 8 with the mass weight a = 0.1 per kg",
        ),
    ]
    heading = (
        "## Tables side by side"
        if paper
        else "## Final designs (this spacecraft; the paper's values are for its own)"
    )
    lines = [heading, ""]
    for cases, paper_title, own_title in groups:
        lines += _side_by_side(results, cases, paper_title if paper else own_title, paper)
    return lines


def _slew_text(slew) -> tuple[str, bool]:
    """One case's slew check (`final["slew"]`, a `csid_jax.SlewCheck.to_dict()`) as
    table cells, and whether it warns; "not recorded" for older case files."""
    if not isinstance(slew, dict) or not all(
        isinstance(slew.get(k), int | float) for k in ("commanded", "reference_end", "miss")
    ):
        return "not recorded | - | - | - | case file written before the check existed", False
    fraction = slew.get("fraction")  # None: no slew commanded
    ok = bool(slew.get("ok", fraction is None or fraction <= cj.SLEW_MISS_TOLERANCE))
    verdict = (
        "ok"
        if ok
        else f"**WARNING**: misses by more than {100 * cj.SLEW_MISS_TOLERANCE:g} % of the slew"
    )
    cells = (
        f"{np.degrees(slew['commanded']):.2f} | {np.degrees(slew['reference_end']):.2f} | "
        f"{np.degrees(slew['miss']):+.2f} | "
        + ("no slew" if fraction is None else f"{100 * fraction:.1f} %")
    )
    return f"{cells} | {verdict}", not ok


def _slew_lines(results: dict) -> tuple[list[str], list[str]]:
    """The table of where each case's rigid reference ends against the commanded
    attitude, and the cases it warns about."""
    lines = [
        "## Where the rigid reference ends",
        "",
        "J measures how well each design tracks its own rigid reference; it does not check that the reference "
        "performs the commanded slew (with the paper's fixed reference torque, a design of other inertia is turned "
        "further or less far than commanded). Per case, the rigid reference's attitude at t = t_m against the "
        f"commanded one; a WARNING where the miss exceeds {100 * cj.SLEW_MISS_TOLERANCE:g} % of the slew.",
        "",
        "| case | commanded (deg) | rigid reference at t_m (deg) | miss (deg) | miss / slew | |",
        "|---|---|---|---|---|---|",
    ]
    warned = []
    for cid, r in results.items():
        cells, warns = _slew_text((r.final or {}).get("slew"))
        lines.append(f"| {cid} | {cells} |")
        if warns:
            warned.append(cid)
    return lines + [""], warned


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
            f"| {cid} | {r.run.constraints} | {r.run.optimizer} | {rec['iteration']} | {rec['n_gradients']} | "
            f"{rec['n_values']} | {rec['n_failures']} | {rec['reason']} | {rec['history'][-1]['pg_norm']:.2e} | "
            f"{values[best]:.4f} ({best}) | {rec['elapsed']:.0f} |"
        )
    return lines + [""]


def _finding_lines(findings: list[Finding], paper: bool = True) -> list[str]:
    if paper:
        lines = ["## Findings of the paper, checked with this model", ""]
    else:
        lines = [
            "## The paper's findings, checked on this spacecraft",
            "",
            "These are the paper's claims about the paper's spacecraft, tested here on another one: a claim that does "
            "not hold here says nothing about the paper, and one that holds was not made for this spacecraft.",
            "",
        ]
    for f in findings:
        verdict = "" if f.holds is None else (" **holds**." if f.holds else " **does not hold**.")
        lines.append(f"- *{f.claim}*:{verdict} {f.detail}")
        if "orbit_design" in f.numbers:
            lines += _headline_tables(f)
    return lines + [""]


def _headline_tables(f: Finding) -> list[str]:
    n = f.numbers
    names = [*AREAS, *LAYOUT.gain_names]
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
            lines += [
                "  ```",
                *("  " + t for t in r.failure["traceback"].rstrip().splitlines()),
                "  ```",
                "",
            ]
    return lines


# Every field's unit, both models ("" for a dimensionless or static one); the angles
# (rad) are also given in degrees.
_UNITS = {**cj.FIELD_UNITS, "slew_axis": "hub axes (a1, a2, a3), normalised"}
_ANGLES = ("theta0", "slew_angle", "roll0", "pitch0")
_MODELS = {
    "planar": "csid_jax.Scenario, the planar model",
    "spatial": "csid_jax.SpatialScenario, the 3-D model",
}


def _model_defaults(fields: dict) -> dict:
    """The defaults of the model class of `fields` (a `csid_jax.scenario_to_mapping`)."""
    return cj.scenario_to_mapping(
        cj.SpatialScenario() if fields.get("model") == "spatial" else cj.Scenario()
    )


def _base_scenario(results: dict, source: str | None) -> str:
    """The base scenario of the case files in words ("" when every one is nominal): the
    fields in which it differs from the defaults of its model."""
    scenarios = {
        json.dumps(r.run.labels.get("base_scenario"), sort_keys=True) for r in results.values()
    }
    if scenarios <= {"null"}:
        return ""
    if len(scenarios) > 1:
        return (
            "The case files were run on different base scenarios: see each case file's `scenario`."
        )
    fields = json.loads(scenarios.pop())
    defaults = _model_defaults(fields)
    changed = [
        f"{k} = {_value(fields[k])}"
        for k in defaults
        if k != "model" and k in fields and fields[k] != defaults[k]
    ]
    where = f" (`{source}`)" if source else ""
    model = (
        "the nominal one"
        if "model" not in fields
        else f'model = "{fields["model"]}" ({_MODELS[fields["model"]]}), its defaults'
    )
    return (
        f"Base scenario{where}: {model} with "
        + (", ".join(changed) if changed else "no field changed")
        + "."
    )


def _scenario_lines(results: dict) -> list[str]:
    """Every field of the scenario the cases ran, with its unit, its model's default and,
    where the cases differ (their own mass weight, say), each case's value."""
    if not results:
        return []
    runs = {cid: r.run.scenario for cid, r in results.items()}
    first = next(iter(runs.values()))
    model = first.get("model", "planar")
    defaults = _model_defaults(first)
    lines = [
        "## Scenario",
        "",
        f'The model: `model = "{model}"` ({_MODELS.get(model, model)}). Every field the cases ran with, SI units; '
        "**bold** where it differs from the model's default; a field that differs between cases (each case's mass "
        "weight, mu = 0 of the no-orbit reruns, zero weights of the mass-only index) is given per case.",
        "",
        "| field | value | unit | default |",
        "|---|---|---|---|",
    ]
    for name in (k for k in first if k != "model"):
        by_value: dict[str, list[str]] = {}
        for cid, fields in runs.items():
            by_value.setdefault(_field_value(name, fields.get(name)), []).append(cid)
        default = _field_value(name, defaults.get(name))
        if len(by_value) == 1:
            value = next(iter(by_value))
            shown = value if value == default else f"**{value}**"
        else:
            shown = "; ".join(
                f"{v} (case{'s' if len(c) > 1 else ''} {', '.join(c)})" for v, c in by_value.items()
            )
        lines.append(f"| `{name}` | {shown} | {_UNITS.get(name, '')} | {default} |")
    return lines + [""]


def _field_value(name: str, v) -> str:
    """One field's value for the scenario table: an angle also in degrees."""
    if name in _ANGLES and isinstance(v, int | float):
        return f"{v:.10g} ({np.degrees(v):.6g} deg)"
    return "-" if v is None else _value(v)


def _value(v) -> str:
    if isinstance(v, list):
        return "[" + ", ".join(map(_value, v)) + "]"
    return f"{v:.10g}" if isinstance(v, float) else repr(v)


def _paper_heading() -> list[str]:
    return ["# csid_jax: the paper's Section V redone", ""]


def _own_heading(results: dict, failed: dict, source: str | None) -> list[str]:
    """Title and first lines of a report on a spacecraft other than the paper's: the
    scenario file, and what is left out because it is the paper's."""
    where = (
        f"`{source}`"
        if source
        else "the case files' `scenario` (the file it came from is not recorded)"
    )
    every = [r.run.labels for r in {**results, **failed}.values()]
    fields = next((labels["base_scenario"] for labels in every if labels.get("base_scenario")), {})
    weights = ", ".join(f"{k} = {_value(fields[k])}" for k in ("w_q", "w_r", "w_s") if k in fields)
    gains = next((labels["start_gains"] for labels in every if labels.get("start_gains")), None)
    start = (
        ""
        if gains is None
        else f" Every case starts from the gains csid_jax.starting_gains gives this spacecraft: {gains_text(gains)}."
    )
    return [
        f"# csid_jax: the paper's eleven cases on another spacecraft ({source or 'own scenario'})",
        "",
        f"Spacecraft: {where}. This is **not the paper's spacecraft**: the paper's values (its Tables 4-6), its "
        "designs (Fig. 5) and its numbers are left out, and its findings below are claims about the paper's "
        "spacecraft, tested on this one. Every number here is this package's, on this spacecraft"
        + (f"; weights {weights}." if weights else ".")
        + start,
        "",
    ]


def write_report(
    results: dict[str, RunResult],
    out: Path,
    *,
    findings: list[Finding],
    figures: list[tuple[str, str]],
    overrides: dict | None = None,
    orbit: bool = True,
    scenario_source: str | None = None,
    wall: float | None = None,
    jobs: int = 1,
    failed: dict[str, RunResult] | None = None,
) -> Path:
    """Write `out/report.md` from every finished case in `results`, the `findings` and
    the drawn `figures` ((file, caption) pairs); `wall` (s) is this invocation's wall
    time with `jobs` cases at once; `failed` cases are named with their reason. The base
    scenario is read from the case files (`scenario_source`: the file it came from)."""
    overrides = overrides or {}
    failed = failed or {}
    base = _base_scenario(results, scenario_source)
    paper = paper_spacecraft({**results, **failed})
    own_torque = [c for c, r in {**results, **failed}.items() if own_reference(r)]
    slew, warned = _slew_lines(results)
    lines = [
        *(_paper_heading() if paper else _own_heading(results, failed, scenario_source)),
        f"Orbital dynamics {'modeled' if orbit else 'unmodeled (mu = 0) for every case'}."
        + (f" {base}" if base else "")
        + (
            f" Scenario overrides: {overrides}."
            if overrides
            else ""
            if base
            else " Nominal scenario (docs/model.md)."
        ),
        *(
            [
                "Paper values are from `experiments/paper_tables.json`; 'model' is this package. "
                "The weights are calibrated only so that J0(case 1) = 111.73; every other number is a prediction."
            ]
            if paper
            else []
        ),
        *(
            [
                f"Reference torque of case(s) {', '.join(own_torque)}: each design's own (reference = 'design'), so "
                "its rigid reference performs the commanded slew; the paper's values are for its fixed torque "
                "(reference = 'nominal'), a different problem."
            ]
            if own_torque
            else []
        ),
        "",
        *(
            [
                f"**WARNING**: in case(s) {', '.join(warned)} the rigid reference misses the commanded attitude by "
                f"more than {100 * cj.SLEW_MISS_TOLERANCE:g} % of the slew: those designs do not perform the "
                "commanded slew, and J does not charge it (see 'Where the rigid reference ends').",
                "",
            ]
            if warned
            else []
        ),
        *_failures(failed),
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
        *slew,
        *_tables(results, paper),
        *_finding_lines(findings, paper),
        *_scenario_lines({**results, **failed}),
    ]
    if figures:
        lines += ["## Figures", "", *(f"![{cap}]({name})\n\n*{cap}*\n" for name, cap in figures)]
    path = Path(out) / "report.md"
    write_text_atomic(path, "\n".join(lines) + "\n")
    return path


def make_parser():
    """The parser of `python -m experiments.report`."""
    import argparse

    p = argparse.ArgumentParser(
        prog="python -m experiments.report",
        description="Rebuild report.md (and the figures) of a sweep's results folder from its case_<id>.json files "
        "and, if present, its evaluations.json; nothing is simulated. The findings and figures that need "
        "simulations (the mass ray of cases 7-8, the headline's cross evaluations, the trajectories) appear only "
        "when evaluations.json holds them for these very designs.",
    )
    p.add_argument(
        "folder", type=Path, help="the sweep's --out folder (default of the sweep: results)"
    )
    p.add_argument(
        "--no-figures", action="store_true", help="skip the figures (the report then shows none)"
    )
    p.add_argument(
        "--scenario-source",
        default=None,
        metavar="FILE",
        help="the --scenario file the sweep ran with, only named in the report (the case files hold its fields; "
        "default: none named)",
    )
    return p


def _sweep_settings(results: dict[str, RunResult]) -> tuple[dict, bool, bool]:
    """The sweep-wide settings the case files were run with: scenario overrides, orbit,
    and whether every case file agrees on the overrides and the base scenario."""
    labels = [r.run.labels for r in results.values()]
    keys = {
        json.dumps([x.get("scenario_overrides"), x.get("base_scenario")], sort_keys=True)
        for x in labels
    }
    # --no-orbit turns the orbit off in every case; otherwise only the -no-orbit reruns lack it.
    return (
        labels[0].get("scenario_overrides") or {},
        any(x.get("orbit", True) for x in labels),
        len(keys) == 1,
    )


def main(argv=None) -> int:
    """`python -m experiments.report DIR`; **returns** the exit status (0: report written,
    2: no usable case files in DIR, a sweep running there, or a write that failed)."""
    from .engine.results import ResultsError, lock_folder

    args = make_parser().parse_args(argv)
    out = args.folder
    try:
        if not out.is_dir():
            raise ResultsError(f"{out} is not a folder; give a sweep's --out folder.")
        with lock_folder(out):  # not while a sweep writes there
            return _rebuild(out, args)
    except ResultsError as error:
        print(f"error: {error}")
        return 2
    except OSError as error:
        print(f"error: cannot write the report in {out} ({error.strerror or error})")
        return 2


def _rebuild(out: Path, args) -> int:
    """The report (and figures) of the case files in `out`; **raises** `ResultsError`."""
    from .cases import read_folder
    from .engine.results import ResultsError, Values
    from .evaluations import FILE, needed
    from .figures import draw
    from .findings import all_findings

    every = read_folder(out)
    if not every:
        raise ResultsError(f"{out} holds no case_*.json files; give a sweep's --out folder.")
    finished = {c: r for c, r in every.items() if r.finished}
    failed = {c: r for c, r in every.items() if r.failure is not None}
    overrides, orbit, agree = _sweep_settings(every)
    # Only the evaluations of these very designs (specs hold each design's gamma).
    specs = needed(finished)
    evaluations = Values.load(out / FILE).only(specs)
    figures = [] if args.no_figures else draw(finished, evaluations, out)
    path = write_report(
        finished,
        out,
        findings=all_findings(finished, evaluations),
        figures=figures,
        overrides=overrides,
        orbit=orbit,
        scenario_source=args.scenario_source,
        failed=failed,
    )
    print(
        f"report: {path} ({len(finished)} finished case(s), {len(failed)} failed, {len(figures)} figure(s))"
    )
    missing = len(specs) - len(evaluations.values)
    if not agree:
        print(
            "note: the case files were run with different scenario settings; see each case file's settings"
        )
    if missing:
        print(
            f"note: {missing} of the {len(specs)} evaluations the findings and figures need are not in "
            f"{out / 'evaluations.json'} for these designs: what needs them is left out (the sweep computes them)"
        )
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
