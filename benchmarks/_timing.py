"""Timing helpers shared by the benchmark scripts: warm-up, block, minimum of repeats."""

from __future__ import annotations

import time

import jax


def compile_time(jitted, *args) -> float:
    """Seconds of the first call (trace + compile + one run) of a jitted function."""
    start = time.perf_counter()
    jax.block_until_ready(jitted(*args))
    return time.perf_counter() - start


def best_time(fn, *args, repeats: int = 5) -> float:
    """Minimum wall time over `repeats` calls, seconds (call `fn` once before): one
    function's `best_times`."""
    return best_times({"fn": (fn, args)}, repeats)["fn"]


def best_times(calls: dict, repeats: int = 5) -> dict:
    """Minimum wall time of each of `calls` (`name -> (fn, args)` or `(fn, args,
    repeats)`), seconds, over rounds that call each in turn (call each once before).

    The rounds interleave the calls, so a phase where the machine runs slower (another
    tenant on a virtual machine) slows every figure of a ratio alike, where timing one
    function's repeats after another's can put the whole phase into one of them. A call
    with its own `repeats` (fewer, for the slow ones) sits out the later rounds."""
    best = {name: float("inf") for name in calls}
    rounds = max(call[2] if len(call) > 2 else repeats for call in calls.values())
    for round_ in range(rounds):
        for name, (fn, args, *own) in calls.items():
            if round_ >= (own[0] if own else repeats):
                continue
            start = time.perf_counter()
            jax.block_until_ready(fn(*args))
            best[name] = min(best[name], time.perf_counter() - start)
    return best


def benchmark_parser(module: str, description: str):
    """The `argparse` parser of `python -m benchmarks.<module>`, its help the module's
    docstring `description` as written."""
    import argparse

    return argparse.ArgumentParser(
        prog=f"python -m benchmarks.{module}",
        description=description,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )


def comma_list(parser, option: str, value: str, known) -> list[str]:
    """The comma-separated `value` of `option` as a list, failing at once (naming the
    unknown entries and the choices) on any entry not in `known`."""
    entries = value.split(",")
    unknown = [entry for entry in entries if entry not in known]
    if unknown:
        parser.error(f"{option}: unknown {unknown}; choose from {', '.join(sorted(known))}")
    return entries


def add_output_arguments(parser, what: str = "every figure") -> None:
    """A benchmark's common options: `--json PATH` (write `what` there) and
    `--xla-defaults` (`add_runtime_argument`). Read them with `parse_arguments`."""
    parser.add_argument(
        "--json",
        default=None,
        help=f"write {what} to this file, checked before measuring (default: print only)",
    )
    add_runtime_argument(parser)


def parse_arguments(parser, argv):
    """`parser.parse_args(argv)`, failing at once if `--json PATH` could not be written."""
    args = parser.parse_args(argv)
    check_json_argument(parser, args.json)
    return args


def add_runtime_argument(parser) -> None:
    """`--xla-defaults`: measure with XLA's own CPU settings instead of `configure_cpu`."""
    parser.add_argument(
        "--xla-defaults",
        action="store_true",
        help="keep XLA's default CPU runtime settings (default: csid_jax.configure_cpu(core=0))",
    )


def apply_runtime(args) -> dict:
    """Apply the runtime choice of `add_runtime_argument`; call it before any JAX
    computation, as the benchmarks' `main` does. **Returns** what was applied, for the
    benchmark's JSON: `xla_flags_applied` is False where JAX had already started (then
    `csid_jax.configure_cpu` warns and the flags take no effect)."""
    import os

    import csid_jax as cj

    applied = False if args.xla_defaults else cj.configure_cpu(core=0)
    cores = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    return {
        "xla_defaults": bool(args.xla_defaults),
        "xla_flags_applied": applied,
        "XLA_FLAGS": os.environ.get("XLA_FLAGS", ""),
        "cores": cores,
    }


def count(low: int = 1):
    """An argparse type: an integer at least `low` (`--max-iter -1` is refused at once,
    not after a run)."""
    from experiments.engine.arguments import number

    return number(int, low)


def real(low: float = 0.0, above: bool = False):
    """An argparse type: a finite number at least `low` (above it, with `above`)."""
    from experiments.engine.arguments import number

    return number(float, low, above)


def write_json(path, data, indent: int = 1) -> None:
    """Write a benchmark's results to `path` atomically: the old file or the whole new
    one, never a truncated or empty one (a full disk, say)."""
    import json

    from experiments.engine.results import write_text_atomic

    write_text_atomic(path, json.dumps(data, indent=indent))


def check_json_argument(parser, path) -> None:
    """Fail at once, before any measuring, if `--json PATH` could not be written."""
    from experiments.engine.results import ResultsError, check_json_target

    try:
        check_json_target(path)
    except ResultsError as error:
        parser.error(str(error))


def check_cases_argument(parser, cases: str) -> None:
    """Fail at once on a `--cases` list with an unknown case id."""
    from experiments.paper import get_case

    for case_id in cases.split(","):
        try:
            get_case(case_id)
        except ValueError as error:
            parser.error(f"--cases: {error}")
