"""[`csid_jax.ProjectedGaussNewton`][]: the two-metric projected step with the
Gauss-Newton matrix of J plus a secant correction."""

from __future__ import annotations

import dataclasses
import math
from typing import ClassVar

import numpy as np

from .._arguments import check_positive
from .._problem._problem import Problem
from ._optimizer import AbstractOptimizer, StopReason, floats
from ._two_metric import TwoMetricSettings, check_settings, identity_scale, two_metric_search


def _secant_correction(gauss_newton, correction, s, y):
    # Size A first (Dennis, Gay and Welsch's NL2SOL): shrink it to what this step saw
    # of the missing curvature, s.(y - G s), so it fades where the residuals vanish.
    sas = float(s @ correction @ s)
    if sas > 0:
        correction = correction * min(1.0, abs(float(s @ (y - gauss_newton @ s))) / sas)
    model = gauss_newton + correction
    try:
        np.linalg.cholesky(model + 1e-12 * np.max(np.abs(np.diag(model))) * np.eye(len(s)))
    except np.linalg.LinAlgError:
        model, correction = gauss_newton, np.zeros_like(correction)
    sy, ms = float(s @ y), model @ s
    if sy <= 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)) or float(s @ ms) <= 0:
        return correction
    updated = model - np.outer(ms, ms) / float(s @ ms) + np.outer(y, y) / sy
    return updated - gauss_newton


@dataclasses.dataclass
class ProjectedGaussNewton(TwoMetricSettings, AbstractOptimizer):
    """Projected structured quasi-Newton: the two-metric projection (as in
    [`csid_jax.ProjectedBFGS`][]) with the metric G + A, G the Gauss-Newton matrix of J
    ([`csid_jax.sensitivities`][], one forward-sensitivity solve per accepted point,
    exact at every iterate) and A a secant correction for the curvature G leaves out (the
    residuals' second derivatives; J's residuals are not small where J is far above its
    minimum).

    After each step s with gradient change y, A is sized down to the curvature the step
    saw beyond G, min(1, |s.(y - G_new s)| / s.A s) (as NL2SOL does), then set so that
    G_new + A_new is the BFGS update of G_new + A_old through (s, y): the exact part is
    refreshed and only the remainder is learned. `secant=False` keeps A = 0 (plain
    Gauss-Newton). A resets to 0 if G_new + A_old is not positive definite. `damping` mu
    adds mu diag(G) (Levenberg-Marquardt): mu falls by 3 when the model predicted the
    decrease well (ratio > 0.75) and doubles when it did not (< 0.25).
    `multiplier_active_set` (default True here) judges the active set under the mass
    equality by the gradient less its multiplier estimate. `step_limit` and
    `multiplier_descent` as in [`csid_jax.ProjectedBFGS`][]: `"levenberg"` where a gain
    tends to 0, whose Gauss-Newton curvature falls as G^2 while its gradient falls as G,
    and `True` where many areas lie on their bounds under the mass equality (the
    appendages study takes both).

    The state holds G as `"gauss_newton"`, A as `"correction"` and mu as `"damping"`; a
    state saved when G was named `"hessian"` resumes as well.
    """

    matrix_key: ClassVar[str] = "gauss_newton"  # the state's name of the evaluated matrix
    multiplier_active_set: bool = True
    name: str = "gauss-newton"
    damping: float = 1e-3  # initial mu
    secant: bool = True

    def __post_init__(self):
        check_settings(self)
        check_positive(self, "damping", zero=True)

    def evaluate(self, problem: Problem, z) -> tuple:
        """`problem.value_grad_hessian(z)`: J, its gradient and the Gauss-Newton matrix."""
        return problem.value_grad_hessian(z)

    def _matrix(self, state: dict) -> np.ndarray:
        # States saved before the key was renamed hold the Gauss-Newton matrix as "hessian".
        return np.array(state[self.matrix_key] if self.matrix_key in state else state["hessian"])

    def init(self, problem: Problem, z, f, g, gauss_newton=None) -> dict:
        if gauss_newton is None:  # started from J and its gradient alone
            f, g, gauss_newton = self.evaluate(problem, z)
            if not math.isfinite(f):
                raise RuntimeError(
                    f"The Gauss-Newton evaluation of the initial design failed: {problem.last_failure}"
                )
        return {
            "z": floats(z),
            "f": f,
            "g": floats(g),
            self.matrix_key: gauss_newton.tolist(),
            "correction": np.zeros_like(gauss_newton).tolist(),
            "damping": self.damping,
        }

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        z, g, f = np.array(state["z"]), np.array(state["g"]), state["f"]
        gauss_newton, correction = self._matrix(state), np.array(state["correction"])
        mu = state["damping"]
        model = gauss_newton + correction
        diagonal = np.abs(np.diag(gauss_newton))
        # A floor for directions G knows nothing of (all of them when J has no integral
        # term, as in case 9): the identity metric's scale, 1e-8 times smaller.
        floor = max(1e-12 * float(np.max(diagonal)), 1e-8 * identity_scale(g, self.first_step))
        metric = model + np.diag(mu * diagonal + floor)
        accepted, restarted = two_metric_search(
            problem, z, g, f, metric, lambda trial: self.evaluate(problem, trial), self
        )
        if not isinstance(accepted, tuple):
            return state, accepted
        trial, f_new, g_new, gauss_newton_new = accepted
        s, y = trial - z, g_new - g
        predicted = -float(g @ s) - 0.5 * float(s @ model @ s)
        ratio = (f - f_new) / predicted if predicted > 0 else 0.0
        mu = mu / 3 if ratio > 0.75 else (max(2 * mu, 1e-6) if ratio < 0.25 else mu)
        correction = np.zeros_like(correction) if restarted else correction
        if self.secant:
            correction = _secant_correction(gauss_newton_new, correction, s, y)
        return {
            "z": floats(trial),
            "f": f_new,
            "g": floats(g_new),
            self.matrix_key: gauss_newton_new.tolist(),
            "correction": correction.tolist(),
            "damping": mu,
        }, None
