"""Reproduce the paper's Section V: all eleven cases, tables side by side, figures.

    python -m experiments.sweep [--cases 1,2,...] [--optimizer NAME] [--max-iter N]
        [--gtol TOL] [--out DIR] [--resume | --force] [--jobs N | --scheduler ADDRESS]
        [--scenario FILE] [--reference {nominal,design}]

Each case is a task on Dask: by default an embedded local cluster of --jobs worker
processes (one per core); --scheduler ADDRESS runs the same sweep on an existing cluster
(`dask scheduler` / `dask worker`, or dask-jobqueue on SLURM or PBS), which must answer
within 10 s. Writes into --out: case_<id>.json per case (settings, history of J and z,
final design in physical units, stop reason, evaluation counts, where the rigid reference
ends against the commanded attitude; each written atomically after every iteration),
evaluations.json (the simulations the findings and figures need), report.md (built from
every case file in --out) and fig*.png.

Cases: 1..11 (the paper's Table 3), and four reruns of their own: 1-no-orbit and
10-no-orbit (orbital dynamics unmodeled, mu = 0: the headline comparison) and 7-mass,
8-mass (UU with the mass weight a = 0.1 per kg, well posed). The default runs all
fifteen (--no-headline, --no-uu-mass drop the reruns from it); --cases runs exactly the
cases named, plus case 5 for cases 9 and 11, which start from its final areas (said
when it is added).

After a crash or Ctrl-C, --resume continues each case from its last completed iteration
(and a case stopped on the iteration limit when --max-iter is now larger); it refuses a
case saved with other settings. Without --resume or --force the sweep does not write
over existing results. Before computing, the sweep checks --out: a real 1 MiB write and
at least 100 MiB free, no stray case_*.json (every one must be a case file of the sweep),
and no other sweep at work there (the lock file .sweep.lock, with its pid and host; one
left by a process that is gone is taken over). A case file that cannot be written
mid-run (a full disk) ends the run with one line, keeping what was written.

--scenario FILE runs every case on your own spacecraft: a TOML file of csid_jax.Scenario
fields (SI units, radians; plus `altitude` in m and `calibrate_weights = true`; see
examples/scenarios/heavy_long.toml). It follows the API recipe, csid_jax.starting_point:
every case starts from its own areas (uniform, tailored, or case 5's final ones) with
csid_jax.starting_gains(scenario), and `calibrate_weights = true` calibrates w_q, w_r,
w_s once at the uniform areas with those gains, after the flags below are applied. The
sweep prints the starting gains and the weights. Each case still sets its own mass
weight (and zero integral weights for case 9, mu = 0 for the -no-orbit reruns). Without
--scenario: the paper's spacecraft, its Table 2 gains and weights.

--t-final, --slew-time, --rtol, --max-steps and --reference change the scenario (the
paper's, or the file's) only when given; --t-final must be at least the slew time. The
scenario's fields and the flags go into every case file, so --resume refuses a change.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import csid_jax as cj

from .cases import RunOptions, case_run, read_folder, run_order, store
from .engine.arguments import number
from .engine.results import ResultsError, check_writable, lock_folder
from .engine.tasks import RunResult, mapping
from .paper import (
    ALL_IDS,
    HEADLINE_IDS,
    LAYOUT,
    PAPER_MAX_STEPS,
    WELL_POSED_UU_IDS,
    gains_text,
    get_case,
)

REFERENCES = {
    "nominal": "the paper's reference torque, the same for every design",
    "design": "from each design's own rigid inertia, so the reference performs the commanded slew",
}


def make_parser() -> argparse.ArgumentParser:
    """The command line's parser (`parse_args` checks the values it cannot)."""
    p = argparse.ArgumentParser(
        prog="python -m experiments.sweep",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--cases",
        default=None,
        help="comma-separated case ids, run exactly (plus case 5 for 9 and 11): 1..11, 1-no-orbit, 10-no-orbit, "
        f"7-mass, 8-mass (default: all fifteen, {','.join(ALL_IDS)})",
    )
    p.add_argument(
        "--optimizer",
        default=None,
        choices=sorted(cj.OPTIMIZERS),
        help="for every case (default: gauss-newton on CU, CC, UC; bfgs on UU)",
    )
    p.add_argument(
        "--max-iter",
        type=number(int, 0),
        default=500,
        help="iteration limit per case (default: %(default)s)",
    )
    p.add_argument(
        "--gtol",
        type=number(float, 0),
        default=1e-3,
        help="projected-gradient norm tolerance (default: %(default)s)",
    )
    p.add_argument("--out", default="results", help="output folder (default: %(default)s)")
    p.add_argument(
        "--scenario",
        default=None,
        metavar="FILE",
        help="TOML file of csid_jax.Scenario fields: your own spacecraft, started as csid_jax.starting_point does "
        "(default: the paper's spacecraft, Table 2 gains)",
    )
    p.add_argument(
        "--reference",
        default=None,
        choices=("nominal", "design"),
        help="Scenario.reference of every case: 'nominal', the paper's reference torque, the same for every design; "
        "'design', the design's own rigid inertia, so the reference performs the commanded slew "
        "(default: the scenario's own: nominal for the paper's spacecraft, a --scenario file's `reference`, "
        "design if it has none)",
    )
    p.add_argument(
        "--no-orbit", action="store_true", help="orbital dynamics unmodeled (mu = 0) for every case"
    )
    p.add_argument(
        "--no-headline",
        action="store_true",
        help="leave the mu = 0 reruns 1-no-orbit, 10-no-orbit out of the default cases",
    )
    p.add_argument(
        "--no-uu-mass",
        action="store_true",
        help="leave the well-posed UU reruns 7-mass, 8-mass out of the default cases",
    )
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    again = p.add_mutually_exclusive_group()
    again.add_argument(
        "--resume", action="store_true", help="continue from the case files in --out"
    )
    again.add_argument(
        "--force",
        action="store_true",
        help="rerun cases whose files exist in --out, replacing them",
    )
    p.add_argument(
        "--jobs",
        type=number(int, 1),
        default=os.cpu_count() or 1,
        help="worker processes of the embedded cluster, ~1 GB memory each (default: CPU count, %(default)s)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on this existing Dask scheduler (tcp://host:8786) instead of an embedded cluster; one that does "
        "not answer within 10 s is refused (default: an embedded cluster of --jobs workers)",
    )
    p.add_argument(
        "--t-final",
        type=number(float, 0, above=True),
        default=None,
        help="t_f, s: the end of J's integral, at least the slew time (default: the scenario's, 180 on the paper's "
        "spacecraft)",
    )
    p.add_argument(
        "--slew-time",
        type=number(float, 0, above=True),
        default=None,
        help="t_m, s: the reference slew's duration, at most t_f (default: the scenario's, 60 on the paper's spacecraft)",
    )
    p.add_argument(
        "--rtol",
        type=number(float, 0, above=True),
        default=None,
        help="the solver's rtol and atol (default: the scenario's, 1e-8 on the paper's spacecraft)",
    )
    p.add_argument(
        "--max-steps",
        type=number(int, 1),
        default=None,
        help="solver step limit; a trial design that needs more is rejected as failed (default: a --scenario "
        f"file's max_steps; {PAPER_MAX_STEPS} on the paper's spacecraft)",
    )
    p.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress bar nor status lines, only a line per finished case (when stdout is not a terminal "
        "there is no bar anyway: a status line every minute instead)",
    )
    return p


def parse_args(argv=None):
    p = make_parser()
    args = p.parse_args(argv)
    args.order, args.added = _case_ids(p, args)
    return args


def _case_ids(p, args) -> tuple[list[str], list[tuple[str, str]]]:
    """The cases to run, in run order, and the (case, dependency) pairs added to them."""
    dropped = {}
    if args.no_orbit:
        dropped.update(
            dict.fromkeys(HEADLINE_IDS, "--no-orbit (they would be cases 1 and 10 again)")
        )
    elif args.no_headline:
        dropped.update(dict.fromkeys(HEADLINE_IDS, "--no-headline"))
    if args.no_uu_mass:
        dropped.update(dict.fromkeys(WELL_POSED_UU_IDS, "--no-uu-mass"))
    if args.cases is None:
        named = [c for c in ALL_IDS if c not in dropped]
    else:
        named = list(dict.fromkeys(c.strip() for c in args.cases.split(",") if c.strip()))
        if not named:
            p.error("--cases is empty; give case ids such as 1,3,5 (default: all fifteen)")
    for cid in named:
        try:
            get_case(cid)
        except ValueError as error:
            p.error(f"--cases: {error}")
        if cid in dropped:
            p.error(f"--cases names {cid}, which {dropped[cid]} leaves out; drop one of the two")
    order = run_order(named)
    added = [
        (cid, get_case(cid).depends_on)
        for cid in named
        if get_case(cid).depends_on not in (None, *named)
    ]
    return order, list(dict.fromkeys(added))


def _options(args):
    """The run's settings and its base scenario: the `--scenario` file's (or the paper's)
    with the flags given; **raises** `ValueError` (or `FileNotFoundError`) naming the
    file or the flag at fault."""
    if args.scenario is None:
        base = cj.Scenario()
    else:
        try:
            base = cj.load_scenario(args.scenario)
        except (ValueError, FileNotFoundError) as error:
            raise type(error)(f"--scenario: {error}") from None
        if base.n_sections != LAYOUT.n_sections:
            raise ValueError(
                f"--scenario: Scenario file {args.scenario}: the sweep's cases design {LAYOUT.n_sections} sections "
                f"(the paper's Table 2); n_sections is {base.n_sections}."
            )
    overrides = _overrides(args, base)
    scenario = (
        cj.Scenario(**overrides)
        if args.scenario is None
        else _with_flags(args.scenario, base, overrides)
    )
    return RunOptions(
        max_iter=args.max_iter,
        gtol=args.gtol,
        optimizer=args.optimizer,
        orbit=not args.no_orbit,
        overrides=overrides,
        scenario=None if args.scenario is None else mapping(scenario),
        start_gains=None
        if args.scenario is None
        else tuple(float(g) for g in cj.starting_gains(scenario)),
    ), scenario


def _overrides(args, base: cj.Scenario) -> dict:
    """The Scenario fields the flags set, only those given (and on the paper's spacecraft
    its step limit, as its J values were computed); **raises** `ValueError` when t_final
    would be shorter than the slew time."""
    overrides = {}
    if args.max_steps is not None:
        overrides["max_steps"] = args.max_steps
    elif args.scenario is None:
        overrides["max_steps"] = PAPER_MAX_STEPS
    if args.t_final is not None:
        overrides["t_final"] = args.t_final
    if args.slew_time is not None:
        overrides["slew_time"] = args.slew_time
    if args.rtol is not None:
        overrides["rtol"] = overrides["atol"] = args.rtol
    if args.reference is not None and args.reference != base.reference:
        overrides["reference"] = args.reference
    t_final = overrides.get("t_final", float(base.t_final))
    slew_time = overrides.get("slew_time", float(base.slew_time))
    if t_final < slew_time:
        whose = f"{args.scenario}'s" if args.scenario else "the paper's"
        if args.slew_time is not None:
            raise ValueError(
                f"--slew-time {slew_time:g} s is longer than t_final, {t_final:g} s: J's integral must cover the slew."
            )
        raise ValueError(
            f"--t-final {t_final:g} s is shorter than the slew time, {slew_time:g} s ({whose} slew_time): "
            f"give --slew-time at most {t_final:g}, or a --scenario file with a shorter slew_time."
        )
    return overrides


def _with_flags(path: str, base: cj.Scenario, overrides: dict) -> cj.Scenario:
    """The file's scenario with the flags' fields set; a file with `calibrate_weights =
    true` is calibrated again with them, as csid_jax.starting_point does, so that the
    weights are those of the problem the sweep solves (a file that gives no weights is
    calibrated by default)."""
    if not overrides:
        return base
    fields = mapping(base, **overrides)
    if _calibrated_file(path):
        fields = {k: v for k, v in fields.items() if k not in ("w_q", "w_r", "w_s")} | {
            "calibrate_weights": True
        }
    flags = ", ".join(f"{k} = {v!r}" for k, v in overrides.items())
    return cj.scenario_from_mapping(fields, source=f"--scenario: Scenario file {path} with {flags}")


def _calibrated_file(path: str) -> bool:
    """Whether the scenario file's weights are calibrated (`calibrate_weights`, by default
    when it gives no weights, as `load_scenario` reads a file)."""
    import tomllib

    return bool(
        cj.scenario_file_defaults(tomllib.loads(Path(path).read_text())).get(
            "calibrate_weights", False
        )
    )


def _start_lines(args, options, scenario: cj.Scenario) -> list[str]:
    """What every case starts from: the gains (with units), the weights and the reference."""
    gains = options.start_gains or [float(g) for g in LAYOUT.gains(cj.initial_design("uniform"))]
    listed = gains_text(gains)
    weights = ", ".join(f"{w} = {float(getattr(scenario, w)):.6g}" for w in ("w_q", "w_r", "w_s"))
    reference = f"reference: {scenario.reference} ({REFERENCES[scenario.reference]})"
    if args.scenario is None:
        return [
            f"starting gains (the paper's Table 2): {listed}",
            f"weights (the paper's): {weights}",
            reference,
        ]
    calibrated = _calibrated_file(args.scenario)
    how = (
        "calibrated at the uniform areas with these gains"
        if calibrated
        else f"as {args.scenario} gives them, the paper's where it gives none: not calibrated for this spacecraft"
    )
    return [
        f"starting gains (csid_jax.starting_gains of {args.scenario}): {listed}",
        f"weights at the start ({how}): {weights}",
        reference,
    ]


def check_folder(out: Path, replacing=()) -> None:
    """Before any computing: every `case_*.json` in `out` must be a readable case file of
    a sweep case (the report reads them all), except those of `replacing` (the cases
    `--force` reruns); **raises** `ResultsError` naming the first that is not."""
    files = store(out)
    for key in files.keys():
        if key in replacing:
            continue
        try:
            get_case(key)
        except ValueError:
            raise ResultsError(
                f"{files.path(key)} is not a file of the sweep (there is no case {key!r}), and the report reads every "
                "case_*.json in --out: move it away or rename it."
            ) from None
        files.read(key)


def _saved_cases(out: Path, runs: list, args) -> dict[str, RunResult]:
    """The case files `--resume` continues, checked against this command's runs;
    **raises** `ResultsError` for existing results without `--resume` or `--force`, and for
    a case saved with other settings."""
    files = store(out)
    existing = [r.key for r in runs if files.path(r.key).exists()]
    if not args.resume:
        if existing and not args.force:
            raise ResultsError(
                f"{out} already holds results for case(s) {', '.join(existing)}: use --resume to continue them, "
                "or --force to run them again and replace their files."
            )
        return {}
    saved = {}
    for run in runs:
        result = files.read(run.key)
        if result is None or result.record is None:
            continue  # never saved, or failed before its first iteration: start again
        differences = result.run.differences(run)
        if differences:
            raise ResultsError(
                f"case {run.key}: the saved case was run with other settings, so --resume cannot continue it: "
                + "; ".join(differences)
                + ". Rerun it with --force, or use another --out."
            )
        saved[run.key] = result
    return saved


def main(argv=None) -> int:
    """The command line; **returns** the exit status (0: every case finished; 1: some
    case failed; 2: refused before computing, or the results could not be written)."""
    args = parse_args(argv)
    out = Path(args.out)
    try:
        # Loaded here, on the client: the workers get its fields, not the file.
        options, scenario = _options(args)
    except (ValueError, FileNotFoundError) as error:
        print(f"error: {error}")
        return 2
    for cid, dep in args.added:
        print(f"case {cid} starts from case {dep}'s final areas: case {dep} runs too")
    for line in _start_lines(args, options, scenario):
        print(line)
    runs = [case_run(cid, options) for cid in args.order]
    try:
        check_writable(out)
        with lock_folder(out):
            check_folder(out, replacing=args.order if args.force else ())
            saved = _saved_cases(out, runs, args)
            return _sweep(args, out, options, runs, saved)
    except ResultsError as error:
        print(f"error: {error}")
        return 2


def _sweep(args, out: Path, options, runs: list, saved: dict) -> int:
    """The cases, the evaluations, the figures and the report, in the locked `out`."""
    from .engine.cluster import compute, connect, run_all
    from .engine.results import Values
    from .engine.tasks import evaluate
    from .evaluations import FILE, needed

    start = time.perf_counter()
    try:
        with connect(args.scheduler, min(args.jobs, len(runs)), out) as client:
            ran = run_all(client, runs, store(out), saved=saved, progress=not args.no_progress)
            every = read_folder(out)
            finished = {c: r for c, r in every.items() if r.finished}
            specs = needed(finished)
            evaluations = Values.load(out / FILE)
            for spec, value in zip(specs, compute(client, evaluate, specs, evaluations)):
                if isinstance(value, Exception):
                    print(
                        f"note: the {spec['kind']} evaluation of case {spec['case']} failed ({value}); left out"
                    )
    except KeyboardInterrupt:
        print(
            f"interrupted: every task cancelled; `--resume --out {out}` continues from the last saved iterations"
        )
        return 130
    wall = time.perf_counter() - start
    failed = {c: r for c, r in {**every, **ran}.items() if r.failure is not None}
    unwritten = _write_outputs(args, out, options, finished, evaluations.only(specs), failed, wall)
    if unwritten:
        print(
            f"error: {'; '.join(unwritten)}. The case files are written: free some space, then "
            f"`--resume --out {out}` writes the rest without optimizing again."
        )
        return 2
    print(f"sweep done in {wall:.0f} s; report: {out / 'report.md'}")
    if failed:
        print(
            f"{len(failed)} case(s) failed: "
            + "; ".join(f"case {c}: {r.failure['error']}" for c, r in failed.items())
        )
        return 1
    return 0


def _write_outputs(
    args, out: Path, options, finished: dict, evaluations, failed: dict, wall: float
) -> list[str]:
    """evaluations.json, the figures and report.md, each attempted even when another
    could not be written (a full disk); **returns** what could not be written."""
    from .figures import draw
    from .findings import all_findings
    from .report import write_report

    unwritten: list[str] = []

    def attempt(what: str, write, default=None):
        try:
            return write()
        except OSError as error:
            unwritten.append(f"cannot write {what} ({error.strerror or error})")
            return default

    # evaluations.json last: the largest, and --resume recomputes it without optimizing.
    figures = (
        []
        if args.no_figures
        else attempt(f"the figures in {out}", lambda: draw(finished, evaluations, out), [])
    )
    attempt(
        out / "report.md",
        lambda: write_report(
            finished,
            out,
            findings=all_findings(finished, evaluations),
            figures=figures,
            overrides=options.overrides,
            orbit=options.orbit,
            scenario_source=args.scenario,
            wall=wall,
            jobs=args.jobs if args.scheduler is None else "the cluster's",
            failed=failed,
        ),
    )
    attempt(evaluations.path, evaluations.save)
    return unwritten
