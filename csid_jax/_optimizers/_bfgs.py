"""[`csid_jax.ProjectedBFGS`][]: the two-metric projected step with a BFGS metric."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._problem._problem import Problem
from ._optimizer import AbstractOptimizer, StopReason, floats
from ._two_metric import TwoMetricSettings, check_settings, identity_scale, two_metric_search


@dataclasses.dataclass
class ProjectedBFGS(TwoMetricSettings, AbstractOptimizer):
    """Projected quasi-Newton (Bertsekas' two-metric projection with a BFGS metric).

    Areas within `active_tol` of a bound whose gradient pushes outward take a diagonally
    scaled gradient step (the projection then puts them on the bound); on the remaining
    free subspace (intersected with the tangent space of the mass equality, when the set
    has one) the step is d = -N (N^T H N)^-1 N^T g with H a BFGS approximation of the
    Hessian. The trial points z(t) = P(z + t d) are accepted by an Armijo test along the
    projection arc; if d is not a descent direction or its line search fails, the metric
    restarts from a scaled identity with a projected-gradient step. d is shortened so
    that no scaled variable moves by more than `max_step`: scaled down as a whole
    (`step_limit="scale"`, the default) or by the least Levenberg damping lam in
    d = -N (N^T H N + lam I)^-1 N^T g (`"levenberg"`, for a variable of vanishing
    curvature, such as a gain that J no longer feels); a failed evaluation (inf) is
    a rejected trial. d is tested for descent with the gradient, or with
    `multiplier_descent` (under the mass equality, with `multiplier_active_set`) with
    the gradient less its multiplier estimate on the areas: an area that this gradient
    pushes onto its bound may have a raw gradient of the other sign, and the raw test
    then refuses a good step (the projection takes that area's part away). `multiplier_active_set` (default False here) judges the active set
    under the mass equality by the gradient less its multiplier estimate.

    The state's `"hessian"` is the BFGS matrix.
    """

    multiplier_active_set: bool = False
    name: str = "bfgs"

    def __post_init__(self):
        check_settings(self)

    def _identity_metric(self, g, n: int) -> np.ndarray:
        return identity_scale(g, self.first_step) * np.eye(n)

    def evaluate(self, problem: Problem, z) -> tuple:
        """`problem.value_and_grad(z)`."""
        return problem.value_and_grad(z)

    def init(self, problem: Problem, z, f, g) -> dict:
        return {
            "z": floats(z),
            "f": f,
            "g": floats(g),
            "hessian": self._identity_metric(g, len(z)).tolist(),
        }

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        z, g, f = np.array(state["z"]), np.array(state["g"]), state["f"]
        hessian = np.array(state["hessian"])
        accepted, restarted = two_metric_search(
            problem, z, g, f, hessian, lambda trial: self.evaluate(problem, trial), self
        )
        if not isinstance(accepted, tuple):
            return state, accepted
        if restarted:
            hessian = self._identity_metric(g, len(z))
        trial, f_new, g_new = accepted
        s, y = trial - z, g_new - g
        sy = float(s @ y)
        if sy > 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)):
            hs = hessian @ s
            hessian = hessian - np.outer(hs, hs) / float(s @ hs) + np.outer(y, y) / sy
        return {
            "z": floats(trial),
            "f": f_new,
            "g": floats(g_new),
            "hessian": hessian.tolist(),
        }, None
