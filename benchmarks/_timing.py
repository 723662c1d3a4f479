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
    """Minimum wall time over `repeats` calls, seconds (call `fn` once before)."""
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - start)
    return best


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
    from experiments.cli import number

    return number(int, low)


def real(low: float = 0.0, above: bool = False):
    """An argparse type: a finite number at least `low` (above it, with `above`)."""
    from experiments.cli import number

    return number(float, low, above)


def write_json(path, data, indent: int = 1) -> None:
    """Write a benchmark's results to `path` atomically: the old file or the whole new
    one, never a truncated or empty one (a full disk, say)."""
    import json

    from experiments.results import write_text_atomic

    write_text_atomic(path, json.dumps(data, indent=indent))


def check_json_argument(parser, path) -> None:
    """Fail at once, before any measuring, if `--json PATH` could not be written."""
    from experiments.results import ResultsError, check_json_target

    try:
        check_json_target(path)
    except ResultsError as error:
        parser.error(str(error))


def check_cases_argument(parser, cases: str) -> None:
    """Fail at once on a `--cases` list with an unknown case id."""
    from experiments.cases import get_case

    for case_id in cases.split(","):
        try:
            get_case(case_id)
        except ValueError as error:
            parser.error(f"--cases: {error}")
