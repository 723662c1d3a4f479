"""Run one study beyond the paper.

    python -m experiments.studies NAME [--quick] [--out DIR] [--scheduler ADDRESS | --jobs N]
        [--scenario FILE] [--no-progress]

NAME is orbit, pareto, sensitivity, paper-check, slew3d, robust, appendages or actuators (see experiments/studies/__init__.py or
the README's "Beyond the paper"). Writes DIR/NAME/: NAME.json, figures NAME_*.png and
NAME.md (a markdown section with the findings in numbers). Optimizations run as Dask tasks,
on an embedded cluster of --jobs worker processes or on an existing --scheduler; results of
optimizations are kept in DIR/NAME/runs/ (checkpointed after every iteration), simulations
in DIR/NAME/values.json, and reused by a rerun with the same settings, so an interrupted
study continues: after Ctrl-C (exit 130) the same command again (there is no --resume).
--quick runs a reduced version (each study's PLANS["quick"]).

Refused in one line, exit 2, before computing, as the sweep refuses them: a --scenario
file that cannot be read (or, for robust, whose samples include an invalid spacecraft),
a DIR/NAME that another study or sweep holds (its lock file .sweep.lock), an --out that
cannot be written, a --scheduler that is not a Dask scheduler.
"""

from __future__ import annotations

import argparse
import importlib
import os
import shlex
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # figures to files; no display needed

from . import STUDIES
from ._common import StudySettings, kept


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    pass


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.studies", description=__doc__, formatter_class=_Formatter
    )
    p.add_argument("name", choices=STUDIES, metavar="NAME", help="the study: " + ", ".join(STUDIES))
    p.add_argument("--quick", action="store_true", help="the reduced version of the study")
    p.add_argument(
        "--out", default="results/studies", help="output folder; the study writes into OUT/NAME/"
    )
    p.add_argument(
        "--scenario",
        default=None,
        metavar="FILE",
        help="TOML file of Scenario fields: the base spacecraft (not for paper-check)",
    )
    p.add_argument(
        "--jobs",
        type=int,
        default=os.cpu_count() or 1,
        help="worker processes of the embedded Dask cluster",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="run on this existing Dask scheduler instead",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def main(argv=None) -> int:
    """The command line; **returns** the exit status (0: done; 1: some run failed; 2:
    refused before computing, or a file could not be written; 130: Ctrl-C)."""
    parser = make_parser()
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    if args.scenario is not None and args.name == "paper-check":
        parser.error("--scenario: paper-check evaluates the paper's own spacecraft and tables")
    folder = Path(args.out) / args.name
    try:
        return _run(args, folder)
    except KeyboardInterrupt:  # said in two lines, not Dask's traceback
        command = shlex.join(
            ["python", "-m", "experiments.studies", *(sys.argv[1:] if argv is None else argv)]
        )
        print(
            f"experiments.studies: interrupted: every task cancelled; {kept(folder)}.\n"
            f"experiments.studies: `{command}` continues: it reuses them and computes the rest.",
            file=sys.stderr,
        )
        return 130


def _run(args, folder: Path) -> int:
    from ..engine.cluster import connect
    from ..engine.results import ResultsError, check_writable, lock_folder

    study = importlib.import_module(f".{args.name.replace('-', '_')}", __package__)
    plan = study.PLANS["quick" if args.quick else "full"]
    try:
        settings = _settings(args, folder)
        # A study's own check of its inputs (robust: every sample it will fly), before any
        # cluster starts or folder is made: in the tasks it would fail minutes later.
        if hasattr(study, "check"):
            study.check(settings, plan)
    except (OSError, ValueError) as error:
        return _refuse(error)
    import csid_jax as cj

    spatial = isinstance(settings.scenario, cj.SpatialScenario) or getattr(study, "THREE_D", False)
    print(
        f"experiments.studies: {args.name} ({'quick' if args.quick else 'full'} plan, "
        f"{'3-D' if spatial else 'planar'} spacecraft) into {folder}. The first tasks compile J and its "
        f"derivatives in each worker ({'minutes: a 3-D program is large' if spatial else 'a minute or so'}) "
        "before the progress bars move.",
        flush=True,
    )
    try:
        check_writable(folder)
        with (
            lock_folder(folder, what="study"),
            connect(args.scheduler, args.jobs, folder) as client,
        ):
            written = study.run(client, settings, plan)
    except ResultsError as error:  # a folder in use, a --scheduler that is none, a full disk
        return _refuse(error)
    for path in written:
        print(f"wrote {path}")
    for failure in settings.failures:
        print(f"experiments.studies: FAILED: {failure}", file=sys.stderr)
    return 1 if settings.failures else 0


def _refuse(error: Exception) -> int:
    print(f"experiments.studies: {error}", file=sys.stderr)
    return 2


def _settings(args, folder: Path) -> StudySettings:
    """The study's settings: the `--scenario` file's spacecraft (or the paper's);
    **raises** `ValueError` (or `OSError`) naming the file and the field at fault."""
    import csid_jax as cj

    from ..paper import LAYOUT

    progress = not args.no_progress
    if args.scenario is None:
        return StudySettings(folder=folder, scenario=cj.Scenario(), progress=progress)
    scenario = cj.load_scenario(args.scenario)
    uncertainty = cj.load_uncertainty(args.scenario, default=cj.paper_uncertainty())
    try:  # a bad [uncertain] table is a bad file
        uncertainty.resolve(scenario)
    except ValueError as error:
        raise ValueError(f"Scenario file {args.scenario}: [uncertain]: {error}") from None
    if scenario.n_sections != LAYOUT.n_sections:
        raise ValueError(
            f"{args.scenario}: the studies start from the paper's designs, n_sections = {LAYOUT.n_sections}."
        )
    if getattr(scenario, "design_positions", "none") != "none":
        raise ValueError(
            f"{args.scenario}: design_positions = {scenario.design_positions!r}: the studies design the "
            "paper's areas and gains (the actuators study places the actuator and sensor itself; "
            "python -m experiments.sweep --scenario takes the positions)."
        )
    return StudySettings(
        folder=folder,
        scenario=scenario,
        scenario_source=f"`{args.scenario}`",
        scenario_path=Path(args.scenario),
        progress=progress,
    )
