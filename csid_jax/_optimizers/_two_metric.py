"""Bertsekas' two-metric projected step, written once for any metric: the step of
[`csid_jax.ProjectedBFGS`][] (a BFGS metric) and of [`csid_jax.ProjectedGaussNewton`][]
(the Gauss-Newton matrix with a secant correction).

Areas (and design positions) within epsilon of a bound whose gradient pushes outward
take a diagonally scaled gradient step (the projection then puts them on the bound); on
the remaining free
subspace (intersected with the tangent space of the mass equality, when the set has
one) the step is d = -N (N^T H N)^-1 N^T g with H the metric, scaled down to change no
scaled variable by more than `max_step`, or with `step_limit="levenberg"`
d = -N (N^T H N + lam I)^-1 N^T g with the least such lam >= 0 (`limited_newton`). The
trial points z(t) = P(z + t d) are accepted by an Armijo test along the projection arc; if d is not a
descent direction or its line search fails, a projected-gradient step with a scaled
identity metric is tried instead.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .._arguments import check_armijo, check_count, check_positive
from .._problem._problem import Problem
from ._line_search import armijo_backtrack, bounded, limited_newton

STEP_LIMITS = ("scale", "levenberg")


@dataclasses.dataclass
class TwoMetricSettings:
    """The settings of the two-metric step (fields of both optimizers that take it)."""

    first_step: float = 0.05  # largest change of any scaled variable in a first (identity) step
    armijo: float = 1e-4
    max_backtracks: int = 30
    active_tol: float = 1e-2  # epsilon of the epsilon-active set
    max_step: float = 2.0  # largest change of any scaled variable in one trial
    # How a quasi-Newton step longer than max_step is shortened: "scale" scales it down
    # as a whole (the sweep's results), "levenberg" caps it with the least Levenberg
    # damping (`limited_newton`), so that one direction of vanishing curvature (a gain
    # that J no longer feels) does not shrink the step in all the others.
    step_limit: str = "scale"
    # Under the mass equality with `multiplier_active_set`, test the step for descent
    # with the gradient less its multiplier estimate on the areas, as the active set is
    # judged: an area pushed onto its bound by that gradient may have a raw gradient of
    # the other sign, and its (projected-away) step then failed the raw test g.d < 0,
    # which sent every step to the fallback.
    multiplier_descent: bool = False
    # Under the mass equality, judge "pushed towards a bound" by the gradient less its
    # multiplier estimate, not the raw gradient (each optimizer sets its own default).
    multiplier_active_set: bool = False


def check_settings(settings: TwoMetricSettings) -> None:
    """Refuse settings out of range, naming the optimizer's field."""
    check_positive(settings, "max_step", "first_step")
    check_positive(settings, "active_tol", zero=True)
    check_armijo(settings)
    check_count(settings, "max_backtracks")
    if not isinstance(settings.multiplier_descent, bool):
        raise ValueError(
            f"{type(settings).__name__}.multiplier_descent must be True or False, "
            f"got {settings.multiplier_descent!r}."
        )
    if settings.step_limit not in STEP_LIMITS:
        raise ValueError(
            f"{type(settings).__name__}.step_limit must be one of {STEP_LIMITS}, "
            f"got {settings.step_limit!r}."
        )


def identity_scale(g, first_step: float) -> float:
    """The scale of the identity metric: a step -g / scale changes no scaled variable by
    more than `first_step`."""
    return max(float(np.max(np.abs(g))), 1e-300) / first_step


def _mass_normals(problem: Problem, n: int) -> np.ndarray:
    """`(equalities, n)`: the mass equalities' normals on the areas (a constraint's own
    `normals()`, its weights, or all ones)."""
    constraint = problem.constraint
    if callable(getattr(constraint, "normals", None)):
        return np.asarray(constraint.normals(), dtype=np.float64)
    weights = getattr(constraint, "weights", None)
    return (np.ones(n) if weights is None else np.asarray(weights, dtype=np.float64))[None]


def _plain(problem: Problem) -> bool:
    """Whether the equality is sum(xi) = const (the paper's), taken the original way."""
    c = problem.constraint
    return getattr(c, "weights", None) is None and not callable(getattr(c, "normals", None))


def _pushed_out(x, g, lower, upper, eps):
    """Bertsekas' epsilon-active entries of `x` in [lower, upper]: within `eps` of a bound
    and pushed towards it by the gradient `g`."""
    return ((x <= lower + eps) & (g > 0)) | ((x >= upper - eps) & (g < 0))


def free_basis(problem: Problem, z, g, settings: TwoMetricSettings):
    """`(basis, active, pushed, placed)`: an orthonormal basis of the free subspace, the
    epsilon-active areas, the areas' gradient that judged them, and the epsilon-active
    positions (against their box [position_lower, 1])."""
    layout = problem.design
    lower, upper = (float(b) for b in problem.constraint.bounds())
    xi, gx = layout.areas(z), layout.areas(g)
    # Bertsekas' epsilon-active set: near a bound and pushed towards it.
    eps = min(settings.active_tol, problem.projected_gradient_norm(z, g))
    if problem.constraint.mass_fixed and settings.multiplier_active_set:
        # Pushed along the equality: the gradient less its multiplier estimate (the mean
        # over the areas away from the bounds); the raw gradient would mark areas
        # active that the equality holds off their bound, and the step would fail.
        interior = (xi > lower + eps) & (xi < upper - eps)
        if interior.any() and _plain(problem):
            gx = gx - gx[interior].mean()
        elif interior.any():  # along the normals: the least-squares multipliers
            normals = _mass_normals(problem, xi.shape[0])
            lam = np.linalg.lstsq(normals[:, interior].T, gx[interior], rcond=None)[0]
            gx = gx - normals.T @ lam
    active = _pushed_out(xi, gx, lower, upper, eps)
    placed = _pushed_out(layout.positions(z), layout.positions(g), layout.position_lower, 1.0, eps)
    n_rest = layout.size - layout.n_sections
    free = np.concatenate([~active, np.ones(layout.n_gains, dtype=bool), ~placed])
    basis = np.eye(len(z))[:, free]
    if problem.constraint.mass_fixed and _plain(problem):
        # Remove the direction that changes sum(xi) over the free areas.
        normal = np.concatenate([~active, np.zeros(n_rest, dtype=bool)]).astype(float)
        if normal.sum() > 0:
            normal /= np.linalg.norm(normal)
            basis = basis - np.outer(normal, normal @ basis)
            u, sv, _ = np.linalg.svd(basis, full_matrices=False)
            basis = u[:, sv > 1e-10]
    elif problem.constraint.mass_fixed:
        # Remove the directions that change each equality's sum(w xi) over the free areas.
        normals = np.where(active[None], 0.0, _mass_normals(problem, xi.shape[0]))
        normals = np.concatenate([normals, np.zeros((normals.shape[0], n_rest))], 1)
        normals = normals[np.linalg.norm(normals, axis=1) > 0]
        if normals.size:
            q, _ = np.linalg.qr(normals.T)
            basis = basis - q @ (q.T @ basis)
            u, sv, _ = np.linalg.svd(basis, full_matrices=False)
            basis = u[:, sv > 1e-10]
    return basis, active, gx, placed


def two_metric_search(problem: Problem, z, g, f, metric, evaluate, settings: TwoMetricSettings):
    """The two-metric step with `metric` and its line search, falling back to a
    projected-gradient step. `evaluate(z)` gives what the optimizer needs at the
    accepted point. **Returns:** `(accepted, restarted)`, `accepted` as from
    `armijo_backtrack`, `restarted` True if the fallback step was taken."""
    layout = problem.design
    basis, active, pushed, placed = free_basis(problem, z, g, settings)
    reduced = basis.T @ metric @ basis
    if not basis.size:
        d = np.zeros_like(z)
    elif settings.step_limit == "levenberg":
        d = limited_newton(reduced, basis.T @ g, basis, settings.max_step)
    else:
        d = bounded(-basis @ np.linalg.solve(reduced, basis.T @ g), settings.max_step)
    # Epsilon-active areas take a diagonally scaled gradient step, so the projection
    # puts them on their bound (Bertsekas' two-metric method); held still they stall.
    # (Unbounded: the projection stops them at the bound.)
    diagonal = np.maximum(np.diag(metric), 1e-12 * np.max(np.abs(np.diag(metric))))
    d = layout.with_areas(d, np.where(active, -pushed / layout.areas(diagonal), layout.areas(d)))
    if layout.n_positions:  # epsilon-active positions likewise, onto their box
        moved = np.where(
            placed, -layout.positions(g) / layout.positions(diagonal), layout.positions(d)
        )
        d = np.concatenate([d[: layout.n_sections + layout.n_gains], moved])
    accepted = None
    slope = g if not settings.multiplier_descent else layout.with_areas(g, pushed)
    if float(slope @ d) < 0:
        accepted = armijo_backtrack(
            problem,
            z,
            g,
            f,
            lambda t: problem.project(z + t * d),
            settings.armijo,
            settings.max_backtracks,
            evaluate,
        )
    if isinstance(accepted, tuple):
        return accepted, False
    # The metric has gone bad (or the active set changed under it): a projected-
    # gradient step with a scaled identity.
    d = bounded(
        problem.project(z - g / identity_scale(g, settings.first_step)) - z, settings.max_step
    )
    accepted = armijo_backtrack(
        problem, z, g, f, lambda t: z + t * d, settings.armijo, settings.max_backtracks, evaluate
    )
    return accepted, True
