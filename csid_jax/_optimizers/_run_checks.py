"""The checks [`csid_jax.minimize`][] makes of its arguments before anything is computed:
the problem, the optimizer, the start, the iteration budget, and a record to resume (of
this optimizer, under this problem)."""

from __future__ import annotations

import math

import numpy as np

from .._arguments import count, kind, real
from .._problem._problem import Problem
from ._registry import OPTIMIZERS

_RECORD_KEYS = (
    "optimizer",
    "iteration",
    "state",
    "history",
    "n_values",
    "n_gradients",
    "n_failures",
    "reason",
)
_PROBLEM_KEYS = (
    "n_sections",
    "constraint",
)  # compared whole; the objective's entries field by field


def problem_differences(saved: dict, now: dict) -> list[str]:
    """`what: saved -> now` for each part of two problem identities that differs; a field
    of a mapping entry (a scenario field) recorded on one side only (a field added since)
    is not compared."""
    out = []
    for key in _PROBLEM_KEYS:
        if saved.get(key) != now[key]:
            out.append(f"{key}: {saved.get(key)} -> {now[key]}")
    keys = [k for k in now if k not in _PROBLEM_KEYS] + [
        k for k in saved if k not in now and k not in _PROBLEM_KEYS
    ]
    for key in keys:
        before, after = saved.get(key), now.get(key)
        if isinstance(before, dict) and isinstance(after, dict):
            out += [
                f"{key}.{k}: {before[k]!r} -> {after[k]!r}"
                for k in after
                if k in before and before[k] != after[k]
            ]
        elif before != after:
            out.append(f"{key}: {_brief(before)} -> {_brief(after)}")
    return out


def _brief(value) -> str:
    return "a mapping" if isinstance(value, dict) else repr(value)


def check_optimizer(optimizer) -> None:
    """Refuse an optimizer class or name (saying how to make one) or an object without the
    optimizer protocol."""
    if isinstance(optimizer, type | str):
        by_class = {cls: name for name, cls in OPTIMIZERS.items()}
        name = optimizer if isinstance(optimizer, str) else by_class.get(optimizer)
        what = (
            f"the name {optimizer!r}"
            if isinstance(optimizer, str)
            else f"the class {optimizer.__name__}"
        )
        make = (
            f"cj.OPTIMIZERS[{name!r}]()"
            if name in OPTIMIZERS
            else "an instance, e.g. cj.ProjectedGaussNewton()"
        )
        raise TypeError(
            f"minimize: optimizer must be an optimizer instance, got {what}; pass {make} (settings as its "
            f"arguments). cj.OPTIMIZERS maps the names {', '.join(map(repr, OPTIMIZERS))} to their classes."
        )
    missing = [
        m for m in ("name", "evaluate", "init", "step", "terminate") if not hasattr(optimizer, m)
    ]
    if missing:
        raise TypeError(
            f"minimize: optimizer must be a csid_jax optimizer (see cj.AbstractOptimizer and cj.OPTIMIZERS), "
            f"got {kind(optimizer)}, which has no {', '.join(missing)}."
        )


def check_run(problem, optimizer, z0, state, max_iter, gtol, callback, stop):
    """`(z0 as an array or None, max_iter as an int)`, or a clear error for what is wrong
    with `minimize`'s arguments, before anything is computed."""
    if not isinstance(problem, Problem):
        raise TypeError(
            f"minimize: problem must be a csid_jax.Problem, e.g. cj.Problem(scenario, cj.ConstraintSet('CU')); "
            f"got {kind(problem)}."
        )
    check_optimizer(optimizer)
    max_iter = count(max_iter, "minimize: max_iter", 0)
    tolerance = real(gtol)
    if tolerance is None or not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"minimize: gtol must be a finite number >= 0, got {gtol!r}.")
    for name, f in (("callback", callback), ("stop", stop)):
        if f is not None and not callable(f):
            raise TypeError(
                f"minimize: {name} must be a function of the record or None, got {kind(f)}."
            )
    if state is not None:
        check_resume(problem, optimizer, state)
        return None, max_iter
    layout = problem.design
    scaled = (
        "problem.design.to_scaled(gamma)"
        if layout.n_positions
        else f"cj.to_scaled(gamma, {layout.n_sections})"
    )
    if z0 is None:
        raise ValueError(
            f"minimize needs z0, the scaled start [xi, log G] ({scaled} of a design gamma), or state, a record to resume."
        )
    try:
        z = np.asarray(z0, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(
            f"minimize: z0 must be an array of {layout.size} numbers, got {kind(z0)}."
        ) from None
    if z.ndim != 1 or z.size != layout.size:
        raise ValueError(
            f"minimize: z0 must have shape ({layout.size},) = n_sections areas + {layout.n_gains} log-gains"
            f"{f' + {layout.n_positions} positions' if layout.n_positions else ''}, "
            f"got {z.shape}; {scaled} scales a design gamma."
        )
    if not np.all(np.isfinite(z)):
        raise ValueError(f"minimize: z0 must be finite, got {z}.")
    return z, max_iter


def check_start(problem: Problem, z) -> None:
    """Refuse a projected start that surely cannot be evaluated (the objective says why)."""
    why = problem.objective.start_failure(z)
    if why is not None:
        n = problem.n_sections
        raise ValueError(
            f"minimize: z0 is a design that cannot be solved: {why}. z0 is the scaled design [xi, log G], "
            f"gains exp(z0[{n}:]): for a design gamma in physical units pass cj.to_scaled(gamma, {n})."
        )


def check_resume(problem: Problem, optimizer, state) -> None:
    """Refuse a `state` that is not a record, is another optimizer's, or was saved under
    another problem (its `problem` entry; records without one resume as before)."""
    if not isinstance(state, dict):
        raise TypeError(
            f"minimize: state must be a record that minimize returned (or passed to its callback), got {kind(state)}."
        )
    missing = [k for k in _RECORD_KEYS if k not in state]
    if missing:
        raise ValueError(
            "minimize: state must be a record that minimize returned (or passed to its callback); it has no "
            f"{', '.join(missing)}."
        )
    if state["optimizer"] != optimizer.name:
        raise ValueError(
            f"minimize: state is a record of the {state['optimizer']!r} optimizer, not of {optimizer.name!r}; resume it "
            f"with the optimizer that made it (cj.OPTIMIZERS[{state['optimizer']!r}]() for a built-in one)."
        )
    saved = state.get("problem")
    if saved is not None:
        differences = problem_differences(saved, problem.identity())
        if differences:
            raise ValueError(
                "minimize: state was saved under another problem; resuming it here would mix two problems in one "
                "history. What differs (saved -> now): " + "; ".join(differences) + "."
            )
