"""Reproduce the paper's Section V: all eleven cases, tables side by side, figures.

    python -m experiments.sweep [--cases 1,2,...] [--optimizer NAME] [--max-iter N]
        [--gtol TOL] [--out DIR] [--resume | --force] [--jobs N | --scheduler ADDRESS]
        [--scenario FILE]

Each case is a task on Dask: by default an embedded local cluster of --jobs worker
processes (one per core); --scheduler ADDRESS runs the same sweep on an existing cluster
(`dask scheduler` / `dask worker`, or dask-jobqueue on SLURM or PBS). Writes into --out:
case_<id>.json per case (settings, history of J and z, final design in physical units,
stop reason, evaluation counts; each written atomically after every iteration),
evaluations.json (the simulations the findings and figures need), report.md (built from
every case file in --out) and fig*.png. The headline comparison reruns cases 1 and 10
with orbital dynamics unmodeled (mu = 0) unless --no-headline; the well-posed UU reruns
7-mass and 8-mass run with cases 7 and 8 unless --no-uu-mass. After a crash or Ctrl-C,
--resume continues each case from its last completed iteration (and a case stopped on
the iteration limit when --max-iter is now larger); it refuses a case saved with other
settings. Without --resume or --force the sweep does not write over existing results.

--scenario FILE runs every case on your own spacecraft: a TOML file of csid_jax.Scenario
fields (SI units, radians; plus `altitude` in m and `calibrate_weights = true`; see
examples/scenarios/heavy_long.toml). Each case still sets its own mass weight (and zero
integral weights for case 9, mu = 0 for the -no-orbit reruns), and --t-final, --rtol and
--max-steps apply on top. The scenario's fields go into every case file.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import csid_jax as cj

from .cases import CASE_IDS, HEADLINE_IDS, WELL_POSED_UU_IDS, get_case, run_order
from .results import ResultsError, case_path, check_writable, existing_cases, read_case, read_folder


def make_parser() -> argparse.ArgumentParser:
    """The command line's parser (`parse_args` checks the values it cannot)."""
    p = argparse.ArgumentParser(
        prog="python -m experiments.sweep",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--cases", default=",".join(CASE_IDS), help="comma-separated case ids (default: %(default)s)")
    p.add_argument(
        "--optimizer",
        default=None,
        choices=sorted(cj.OPTIMIZERS),
        help="for every case (default: gauss-newton on CU, CC, UC; bfgs on UU)",
    )
    p.add_argument("--max-iter", type=int, default=500, help="iteration limit per case (default: %(default)s)")
    p.add_argument("--gtol", type=float, default=1e-3, help="projected-gradient norm tolerance (default: %(default)s)")
    p.add_argument("--out", default="results", help="output folder (default: %(default)s)")
    p.add_argument(
        "--scenario",
        default=None,
        metavar="FILE",
        help="TOML file of csid_jax.Scenario fields every case starts from (default: the nominal scenario)",
    )
    p.add_argument("--no-orbit", action="store_true", help="orbital dynamics unmodeled (mu = 0) for every case")
    p.add_argument("--no-headline", action="store_true", help="skip the mu = 0 reruns of cases 1, 10")
    p.add_argument("--no-uu-mass", action="store_true", help="skip the well-posed UU reruns 7-mass, 8-mass")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    again = p.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="continue from the case files in --out")
    again.add_argument("--force", action="store_true", help="rerun cases whose files exist in --out, replacing them")
    p.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes of the embedded cluster, ~1 GB memory each (default: CPU count, %(default)s)",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on this existing Dask scheduler (tcp://host:8786) instead of an embedded cluster "
        "(default: an embedded cluster of --jobs workers)",
    )
    p.add_argument(
        "--t-final",
        type=float,
        default=None,
        help="override t_f, s, and set slew_time to min(60, t_f/3) (smoke runs; default: the scenario's, 180 nominal)",
    )
    p.add_argument(
        "--rtol", type=float, default=None, help="override the solver rtol and atol (default: the scenario's, 1e-8 nominal)"
    )
    p.add_argument(
        "--max-steps",
        type=int,
        default=20_000,
        help="solver step limit; a trial design that needs more is rejected as failed (default: %(default)s, "
        "13x the nominal 1570)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def parse_args(argv=None):
    p = make_parser()
    args = p.parse_args(argv)
    args.case_ids = [c.strip() for c in args.cases.split(",") if c.strip()]
    if not args.case_ids:
        p.error("--cases is empty; give case ids such as 1,3,5 (default: all eleven)")
    for cid in args.case_ids:
        try:
            get_case(cid)
        except ValueError as error:
            p.error(f"--cases: {error}")
    if args.jobs < 1:
        p.error("--jobs must be at least 1")
    if args.max_iter < 0 or args.gtol < 0:
        p.error("--max-iter and --gtol must be non-negative")
    if args.max_steps < 1:
        p.error("--max-steps must be at least 1")
    if args.t_final is not None and not args.t_final > 0:
        p.error("--t-final must be positive")
    if args.rtol is not None and not args.rtol > 0:
        p.error("--rtol must be positive")
    return args


def _case_ids(args) -> list[str]:
    case_ids = list(args.case_ids)
    extras = []
    if not args.no_headline and not args.no_orbit:
        extras += HEADLINE_IDS
    if not args.no_uu_mass:
        extras += WELL_POSED_UU_IDS
    case_ids += [e for e in extras if e.split("-")[0] in case_ids and e not in case_ids]
    return run_order(case_ids)


def _base_scenario(path: str | None) -> dict | None:
    """The fields of the `--scenario` file's scenario (None without one); **raises**
    `ValueError` (or `FileNotFoundError`) naming the file and what is wrong."""
    if path is None:
        return None
    from csid_jax._scenario_file import scenario_to_mapping

    scenario = cj.load_scenario(path)
    if scenario.n_sections != 10:
        raise ValueError(
            f"Scenario file {path}: the sweep's cases design 10 sections (the paper's Table 2); "
            f"n_sections is {scenario.n_sections}."
        )
    return scenario_to_mapping(scenario)


def _options(args, scenario: dict | None = None):
    from .runner import RunOptions

    # A failing line-search trial (absurd gains, say) runs to the step limit: keep it cheap.
    overrides = {"max_steps": args.max_steps}
    if args.t_final is not None:
        overrides["t_final"] = args.t_final
        overrides["slew_time"] = min(60.0, args.t_final / 3)
    if args.rtol is not None:
        overrides["rtol"] = overrides["atol"] = args.rtol
    return RunOptions(
        max_iter=args.max_iter,
        gtol=args.gtol,
        optimizer=args.optimizer,
        orbit=not args.no_orbit,
        overrides=overrides,
        scenario=scenario,
    )


def _saved_cases(out: Path, order: list[str], options, args) -> dict:
    """The case files `--resume` continues, checked against this command's settings."""
    from .runner import case_settings, resumable

    existing = existing_cases(out, order)
    if not args.resume:
        if existing and not args.force:
            raise ResultsError(
                f"{out} already holds results for case(s) {', '.join(existing)}: use --resume to continue them, "
                "or --force to run them again and replace their files."
            )
        return {}
    saved = {cid: read_case(case_path(out, cid)) for cid in existing}
    for cid, result in saved.items():
        dep = get_case(cid).depends_on
        start = saved.get(dep) if dep else None
        if dep is not None and (start is None or start.final is None):
            continue  # its mass target depends on a case not finished yet: checked on the worker
        resumable(result, case_settings(cid, options, start.final["xi"] if start else None))
    return saved


def main(argv=None) -> int:
    """The command line; **returns** the exit status (0: every case finished)."""
    args = parse_args(argv)
    out = Path(args.out)
    try:
        # Loaded here, on the client: the workers get its fields, not the file.
        options = _options(args, _base_scenario(args.scenario))
    except (ValueError, FileNotFoundError) as error:
        print(f"error: --scenario: {error}")
        return 2
    order = _case_ids(args)
    try:
        check_writable(out)
        saved = _saved_cases(out, order, options, args)
    except ResultsError as error:
        print(f"error: {error}")
        return 2
    from .cluster import connect, evaluate_all, run_cases
    from .evaluations import Evaluations, needed, spec_key
    from .figures import draw
    from .findings import all_findings
    from .report import write_report

    start = time.perf_counter()
    try:
        with connect(args.scheduler, min(args.jobs, len(order)), out) as client:
            _, failed = run_cases(client, order, options, out, saved=saved, progress=not args.no_progress)
            every = read_folder(out)
            finished = {c: r for c, r in every.items() if r.finished}
            specs = needed(finished, options.overrides, options.orbit, options.scenario)
            evaluations = Evaluations.load(out)
            missing = [s for s in specs if evaluations.get(s) is None]
            values = evaluate_all(client, missing) if missing else []
    except KeyboardInterrupt:
        print(f"interrupted: every task cancelled; `--resume --out {out}` continues from the last saved iterations")
        return 130
    except ResultsError as error:
        print(f"error: {error}")
        return 2
    wall = time.perf_counter() - start
    known = {spec_key(s): evaluations.get(s) for s in specs if evaluations.get(s) is not None}
    known.update({spec_key(s): v for s, v in zip(missing, values)})
    evaluations = Evaluations(known)
    evaluations.save(out)
    failed = {**{c: r for c, r in every.items() if r.failure is not None}, **failed}
    figures = [] if args.no_figures else draw(finished, evaluations, out)
    write_report(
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
    )
    print(f"sweep done in {wall:.0f} s; report: {out / 'report.md'}")
    if failed:
        print(f"{len(failed)} case(s) failed: " + "; ".join(f"case {c}: {r.failure['error']}" for c, r in failed.items()))
        return 1
    return 0
