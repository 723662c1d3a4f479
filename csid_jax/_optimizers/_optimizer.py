"""The optimizer protocol (as in optimistix): [`csid_jax.AbstractOptimizer`][] and the
[`csid_jax.StopReason`][] a run ends with.

An optimizer's state is a dict of JSON-serialisable values holding at least the iterate
`z`, its J `f` and gradient `g`, so a run can be checkpointed and resumed to the bit.
"""

from __future__ import annotations

import abc
import enum

import numpy as np

from .._problem._problem import Problem


class StopReason(enum.StrEnum):
    """Why [`csid_jax.minimize`][] ended a run. A `str`: it equals, prints and saves as
    its value (case files hold the plain string)."""

    GRADIENT_TOLERANCE = "gradient tolerance"
    ITERATION_LIMIT = "iteration limit"
    LINE_SEARCH_FAILED = "line search failed"
    ACCEPTED_POINT_FAILED = "simulation failed at the accepted point"
    SIMULATION_FAILED = "simulation failed"
    NO_FINITE_MINIMIZER = "no finite minimizer: J falls along the mass ray"


class AbstractOptimizer(abc.ABC):
    """The shape every optimizer has: `evaluate`, `init` and `step` (abstract), and
    `terminate`, over a state that is a JSON-serialisable dict holding at least the
    iterate `z`, its J `f` and gradient `g`. J, its derivatives and the projection come
    from the [`csid_jax.Problem`][] passed in; nothing here knows the scaling or the
    simulation.
    """

    name: str  # saved in the run's record; a resumed record must name the same optimizer

    @abc.abstractmethod
    def evaluate(self, problem: Problem, z) -> tuple:
        """What the optimizer needs at an iterate, `(J, gradient, ...)`: for instance
        `problem.value_and_grad(z)`. [`csid_jax.minimize`][] passes it on to `init`."""

    @abc.abstractmethod
    def init(self, problem: Problem, z, *evaluated) -> dict:
        """The state at the start, from the projected start `z` and `evaluate(z)`."""

    @abc.abstractmethod
    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        """One iteration: `(new state, None)`, or `(state, reason)` if no step was made."""

    def terminate(self, problem: Problem, state: dict, gtol: float) -> StopReason | None:
        """Converged when the projected-gradient norm |P(z - g) - z|_inf <= `gtol`."""
        z, g = np.asarray(state["z"]), np.asarray(state["g"])
        return (
            StopReason.GRADIENT_TOLERANCE if problem.projected_gradient_norm(z, g) <= gtol else None
        )


def floats(x) -> list[float]:
    """`x` as a flat list of floats (a state's JSON form of an array)."""
    return [float(v) for v in np.asarray(x).ravel()]
