"""[`csid_jax.minimize`][]: run an optimizer on a problem, from a start or a saved record."""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

from .._problem._problem import Problem
from ._optimizer import StopReason, floats
from ._record import OptimizationRecord, print_progress
from ._run_checks import check_run, check_start


def minimize(
    problem: Problem,
    optimizer,
    z0=None,
    *,
    max_iter: int = 200,
    gtol: float = 1e-3,
    state: dict | None = None,
    callback: Callable[[OptimizationRecord], None] | None = None,
    stop: Callable[[dict], str | None] | None = None,
    verbose: bool = False,
) -> OptimizationRecord:
    """Run `optimizer` on `problem` from scaled design `z0` (or from a saved `state`).

    Stops when the projected-gradient norm |P(z - g) - z|_inf <= `gtol` (reason
    "gradient tolerance"), after `max_iter` iterations ("iteration limit"), or when the
    optimizer cannot make progress. `callback(record)` runs once at the start and once
    after every iteration, with the full resumable [`csid_jax.OptimizationRecord`][]
    (`reason` is set in the last call). `stop(record)`, if given, runs after every
    iteration too; a string it returns ends the run with that reason (see
    [`csid_jax.MassRayStop`][]). `verbose` prints a line per iteration and one per failed
    trial, and a line before and after each first call that compiles (seconds for the
    planar model, minutes for the 3-D one; the objective's `progress`).

    **Returns:** the final [`csid_jax.OptimizationRecord`][]: `record.gamma` (physical
    units), `record.J`, `record.reason`, the counts; `print(record)` summarises it.

    **Raises:** `TypeError` or `ValueError` naming the argument, before anything is
    computed, for a `problem` that is not a Problem, an optimizer class or name instead of
    an instance, a `max_iter` that is not an int >= 0, a `gtol` that is not finite and
    >= 0, no `z0` without `state`, a `z0` of the wrong shape or not finite, or a start
    the objective refuses before its first evaluation (for the simulated J: log-gains
    beyond +-50, or a projected design surely too stiff to solve, as physical gains
    passed as log-gains are; use `to_scaled`); a `state` that is not a record, is another
    optimizer's, or was saved under another problem (`record["problem"]`).
    """
    z0, max_iter = check_run(problem, optimizer, z0, state, max_iter, gtol, callback, stop)
    objective = problem.objective
    quiet = getattr(objective, "progress", None)
    if verbose and quiet is None:
        objective.progress = print
    try:
        return _run(problem, optimizer, z0, max_iter, gtol, state, callback, stop, verbose)
    finally:
        if verbose and quiet is None:
            objective.progress = None


def _run(
    problem, optimizer, z0, max_iter, gtol, state, callback, stop, verbose
) -> OptimizationRecord:
    layout = problem.design
    seen = len(problem.failures)  # failures of earlier runs on this problem are not ours

    def finish_check(record):
        if record["reason"] is None:
            converged = optimizer.terminate(problem, record["state"], gtol)
            if converged is not None:
                record["reason"] = converged
            elif record["iteration"] >= max_iter:
                record["reason"] = StopReason.ITERATION_LIMIT

    def emit(record, during: int):
        nonlocal seen
        new = [{"iteration": during, "why": why} for why in problem.failures[seen:]]
        seen = len(problem.failures)
        record["failures"].extend(new)
        record["n_values"] = problem.n_values
        record["n_gradients"] = problem.n_gradients
        record["n_failures"] = problem.n_failures
        gamma = layout.from_scaled(np.asarray(record["state"]["z"]))
        record["gamma"] = floats(gamma)
        record["J"] = record["state"]["f"]
        record["beam_mass"] = problem.beam_mass(layout.areas(gamma))
        if record["reason"] is not None:
            record["slew"] = problem.objective.slew(gamma)
        if verbose:
            print_progress(record, new)
        if callback:
            callback(record)

    if state is None:
        start = time.perf_counter()
        z = problem.project(z0)
        check_start(problem, z)
        first = optimizer.evaluate(problem, z)
        f, g = first[0], first[1]
        if not math.isfinite(f):
            raise RuntimeError(
                f"The evaluation of the initial design failed: {problem.last_failure}"
            )
        opt_state = optimizer.init(problem, z, *first)
        record = OptimizationRecord(
            optimizer=optimizer.name,
            problem=problem.identity(),
            gains={"names": list(layout.gain_names), "units": list(layout.gain_units)},
            **({"positions": list(layout.position_names)} if layout.n_positions else {}),
            iteration=0,
            state=opt_state,
            history=[
                {
                    "f": f,
                    "pg_norm": problem.projected_gradient_norm(z, g),
                    "z": floats(z),
                    "time": 0.0,
                }
            ],
            elapsed=time.perf_counter() - start,
            failures=[],
            reason=None,
        )
        finish_check(record)
        emit(record, 0)
    else:
        record = OptimizationRecord(state)
        record.setdefault("failures", [])
        record.setdefault("problem", problem.identity())
        if record["reason"] == StopReason.ITERATION_LIMIT and record["iteration"] < max_iter:
            record["reason"] = None  # resumed with a larger iteration budget
        problem.n_values = record["n_values"]
        problem.n_gradients = record["n_gradients"]
        problem.n_failures = record["n_failures"]
        if record["reason"] is None:
            finish_check(record)
            if record["reason"] is not None:
                emit(record, record["iteration"])
    while record["reason"] is None:
        start = time.perf_counter()
        new_state, failure = optimizer.step(problem, record["state"])
        record["elapsed"] += time.perf_counter() - start
        during = record["iteration"] + 1
        if failure is not None:
            record["reason"] = failure
        else:
            record["iteration"] += 1
            record["state"] = new_state
            z, g = np.array(new_state["z"]), np.array(new_state["g"])
            record["history"].append(
                {
                    "f": new_state["f"],
                    "pg_norm": problem.projected_gradient_norm(z, g),
                    "z": new_state["z"],
                    "time": record["elapsed"],
                }
            )
            if stop is not None:
                record["reason"] = stop(record)
            finish_check(record)
        emit(record, during)
    if "slew" not in record:  # a finished record saved before the check existed
        record["slew"] = problem.objective.slew(
            layout.from_scaled(np.asarray(record["state"]["z"]))
        )
    return record
