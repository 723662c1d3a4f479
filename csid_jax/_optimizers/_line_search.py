"""The optimizers' step control: one Armijo backtracking (spectral projected gradient,
BFGS, Gauss-Newton), one retry rule for the methods without a line search (the paper's
descent, optax), and the bound on a step's length."""

from __future__ import annotations

import math

import numpy as np

from .._problem._problem import Problem
from ._optimizer import StopReason


def bounded(d, max_step: float):
    """`d` scaled down so no scaled variable changes by more than `max_step` (gains by more
    than a factor e^max_step): a long Barzilai-Borwein or quasi-Newton step cannot
    propose an overflowing design."""
    size = float(np.max(np.abs(d))) if np.size(d) else 0.0
    return d * (max_step / size) if size > max_step else d


def limited_newton(matrix, gradient, basis, max_step: float):
    """The step -basis (M + lam I)^-1 gradient, `matrix` M `(k, k)` positive definite
    (the metric on the free subspace), `basis` `(n, k)`: the Newton step (lam = 0) when
    no scaled variable changes by more than `max_step`, else the Levenberg step whose
    largest change is `max_step` (Moré 1983's trust-region step, in the max norm).

    Scaling the Newton step down as a whole ([`bounded`][]) lets one direction of
    vanishing curvature (a gain that J no longer feels, whose Gauss-Newton curvature
    falls as G^2 while its gradient falls as G) shrink the step in every other direction
    with it; lam > 0 caps that direction and keeps the Newton step where the curvature
    is real."""
    step = -basis @ np.linalg.solve(matrix, gradient)
    if float(np.max(np.abs(step), initial=0.0)) <= max_step:
        return step
    curvature, vectors = np.linalg.eigh(0.5 * (matrix + matrix.T))
    along = vectors.T @ gradient

    def largest(lam):
        return float(np.max(np.abs(basis @ (vectors @ (along / (curvature + lam))))))

    # Bisect log(lam) between a lam whose step is too long and one whose is short enough.
    low = max(0.0, -float(curvature.min())) + 1e-300
    high = max(float(np.linalg.norm(gradient)) / max_step, 1e-300) + low
    while largest(high) > max_step:
        high *= 4.0
    for _ in range(60):
        mid = math.sqrt(max(low, 1e-300) * high)
        if largest(mid) > max_step:
            low = mid
        else:
            high = mid
        if high <= low * (1.0 + 1e-12):
            break
    return bounded(-basis @ (vectors @ (along / (curvature + high))), max_step)


def armijo_backtrack(
    problem: Problem,
    z,
    g,
    reference: float,
    path,
    armijo: float,
    max_backtracks: int,
    evaluate=None,
):
    """Halve t from 1 until J(path(t)) <= reference + armijo g.(path(t) - z).

    A failed simulation (inf) counts as a rejected trial. **Returns:** `(z_new, J, grad,
    ...)` at the accepted point (`evaluate(z_new)`, default `problem.value_and_grad`), or
    the [`csid_jax.StopReason`][] why no point was accepted.
    """
    t = 1.0
    for _ in range(max_backtracks):
        trial = path(t)
        if problem.value(trial) <= reference + armijo * float(g @ (trial - z)):
            break
        t *= 0.5
    else:
        return StopReason.LINE_SEARCH_FAILED
    evaluated = (evaluate or problem.value_and_grad)(trial)
    if not math.isfinite(evaluated[0]):
        return StopReason.ACCEPTED_POINT_FAILED
    return (trial, *evaluated)


def retry_halving(problem: Problem, propose, scale: float, tries: int = 30):
    """Accept `P(propose(scale))` unconditionally unless its simulation fails, then halve
    `scale` and retry (the paper's and optax's convention: no line search).
    **Returns:** `(z_new, J, grad, scale)` or `StopReason.SIMULATION_FAILED`."""
    for _ in range(tries):
        trial = problem.project(propose(scale))
        f_new, g_new = problem.value_and_grad(trial)
        if math.isfinite(f_new):
            return trial, f_new, g_new, scale
        scale *= 0.5
    return StopReason.SIMULATION_FAILED
