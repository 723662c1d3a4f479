"""Run one study beyond the paper.

    python -m experiments.studies NAME [--quick] [--out DIR] [--scheduler ADDRESS | --jobs N]
        [--scenario FILE] [--no-progress]

NAME is orbit, pareto, sensitivity, paper-check, slew3d or robust (see experiments/studies/__init__.py or
the README's "Beyond the paper"). Writes DIR/NAME/: NAME.json, figures NAME_*.png and
NAME.md (a markdown section with the findings in numbers). Optimizations run as Dask tasks,
on an embedded cluster of --jobs worker processes or on an existing --scheduler; results of
optimizations are kept in DIR/NAME/runs/ (checkpointed after every iteration), simulations
in DIR/NAME/values.json, and reused by a rerun with the same settings, so an interrupted
study continues. --quick runs a reduced version (each study's PLANS["quick"]).
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # figures to files; no display needed

from . import STUDIES
from ._common import StudySettings


class _Formatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    pass


def make_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m experiments.studies", description=__doc__, formatter_class=_Formatter)
    p.add_argument("name", choices=STUDIES, metavar="NAME", help="the study: " + ", ".join(STUDIES))
    p.add_argument("--quick", action="store_true", help="the reduced version of the study")
    p.add_argument("--out", default="results/studies", help="output folder; the study writes into OUT/NAME/")
    p.add_argument("--scenario", default=None, metavar="FILE", help="TOML file of Scenario fields: the base spacecraft (not for paper-check)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes of the embedded Dask cluster")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on this existing Dask scheduler instead")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    return p


def main(argv=None) -> int:
    parser = make_parser()
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    import csid_jax as cj

    from ..cases import LAYOUT
    from ..cluster import connect
    from ..results import ResultsError, check_writable

    if args.scenario is not None:
        if args.name == "paper-check":
            parser.error("--scenario: paper-check evaluates the paper's own spacecraft and tables")
        try:
            scenario = cj.load_scenario(args.scenario)
            uncertainty = cj.load_uncertainty(args.scenario, default=cj.paper_uncertainty())
        except (OSError, ValueError) as error:
            print(f"experiments.studies: {error}", file=sys.stderr)
            return 2
        try:  # a bad [uncertain] table is a bad file: said now, in one line, before any cluster starts
            uncertainty.resolve(scenario)
        except ValueError as error:
            print(f"experiments.studies: Scenario file {args.scenario}: [uncertain]: {error}", file=sys.stderr)
            return 2
        if scenario.n_sections != LAYOUT.n_sections:
            print(
                f"experiments.studies: {args.scenario}: the studies start from the paper's designs, "
                f"n_sections = {LAYOUT.n_sections}.",
                file=sys.stderr,
            )
            return 2
        source = f"`{args.scenario}`"
    else:
        scenario, source = cj.Scenario(), "the paper's spacecraft (nominal Scenario)"
    folder = Path(args.out) / args.name
    try:
        check_writable(folder)
    except ResultsError as error:
        print(f"experiments.studies: {error}", file=sys.stderr)
        return 2
    settings = StudySettings(
        folder=folder,
        scenario=scenario,
        scenario_source=source,
        scenario_path=None if args.scenario is None else Path(args.scenario),
        progress=not args.no_progress,
    )
    study = importlib.import_module(f".{args.name.replace('-', '_')}", __package__)
    with connect(args.scheduler, args.jobs, folder) as client:
        written = study.run(client, settings, study.PLANS["quick" if args.quick else "full"])
    for path in written:
        print(f"wrote {path}")
    for failure in settings.failures:
        print(f"experiments.studies: FAILED: {failure}", file=sys.stderr)
    return 1 if settings.failures else 0
