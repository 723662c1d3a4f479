"""[`csid_jax.ProjectedNewton`][]: the two-metric projected step with J's exact Hessian."""

from __future__ import annotations

import dataclasses
from typing import ClassVar

import numpy as np

from .._problem._problem import Problem
from ._gauss_newton import ProjectedGaussNewton


def positive_definite(hessian: np.ndarray, relative_floor: float = 1e-8) -> np.ndarray:
    """The symmetric `hessian` with its eigenvalues replaced by their absolute values,
    floored at `relative_floor` times the largest: a metric that keeps the exact
    curvature where it is positive and turns a saddle's negative curvature into a
    descent direction (Greenstadt's modified Newton)."""
    symmetric = 0.5 * (hessian + hessian.T)
    values, vectors = np.linalg.eigh(symmetric)
    magnitude = np.abs(values)
    magnitude = np.maximum(magnitude, relative_floor * max(float(np.max(magnitude)), 1e-300))
    return (vectors * magnitude) @ vectors.T


@dataclasses.dataclass
class ProjectedNewton(ProjectedGaussNewton):
    """Projected Newton: the two-metric projected step, line search and Levenberg-Marquardt
    damping of [`csid_jax.ProjectedGaussNewton`][], with the metric J's exact Hessian
    (`Problem.value_grad_exact_hessian`: forward over the discrete adjoint's reverse pass
    for the simulated J) instead of the Gauss-Newton matrix, made positive definite by
    `positive_definite`. No secant correction: the Hessian is exact at every iterate.

    Each iteration costs one exact Hessian (several gradients; docs/performance.md gives
    the measured cost) where Gauss-Newton's costs one forward-sensitivity solve. The state
    holds the metric as `"newton_matrix"`.
    """

    matrix_key: ClassVar[str] = "newton_matrix"
    name: str = "newton"
    secant: bool = False

    def evaluate(self, problem: Problem, z) -> tuple:
        """`problem.value_grad_exact_hessian(z)`, the Hessian made positive definite."""
        f, g, hessian = problem.value_grad_exact_hessian(z)
        if not np.all(np.isfinite(hessian)):
            return f, g, hessian
        return f, g, positive_definite(hessian)
