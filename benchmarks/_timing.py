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
