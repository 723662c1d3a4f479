"""The benchmarks' interleaved timing (`benchmarks._timing.best_times`): each figure is the
minimum over rounds that call every function in turn, so a slow phase of the machine
falls on all of a ratio's figures, not on one."""

import jax.numpy as jnp
import pytest

from benchmarks import _timing
from benchmarks._timing import best_times

pytestmark = pytest.mark.loop  # the development loop (docs/tests.md)


def test_rounds_interleave_the_calls_and_keep_each_minimum(monkeypatch):
    order = []
    now = [0.0]  # a fake clock: each call advances it by its duration
    durations = {("a", 1): 5.0, ("b", 0): 7.0}  # a's second and b's first call are slow; others 1

    def timed(name):
        def fn(x):
            calls = order.count(name)
            order.append(name)
            now[0] += durations.get((name, calls), 1.0)
            return jnp.asarray(x)

        return fn

    monkeypatch.setattr(_timing.time, "perf_counter", lambda: now[0])
    best = best_times(
        {"a": (timed("a"), (1.0,)), "b": (timed("b"), (2.0,)), "c": (timed("c"), (3.0,), 1)},
        repeats=3,
    )
    # Round-robin: a, b, c in the first round, then c sits out (its own repeats = 1).
    assert order == ["a", "b", "c", "a", "b", "a", "b"]
    # The slow calls (a's second, b's first) are not the minimum.
    assert best == {"a": 1.0, "b": 1.0, "c": 1.0}


def test_a_call_timed_once_keeps_its_only_time(monkeypatch):
    now = [0.0]
    monkeypatch.setattr(_timing.time, "perf_counter", lambda: now[0])

    def slow(x):
        now[0] += 4.0
        return x

    assert best_times({"slow": (slow, (jnp.ones(2),), 1)}, repeats=5) == {"slow": 4.0}
