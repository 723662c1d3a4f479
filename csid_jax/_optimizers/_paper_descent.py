"""[`csid_jax.PaperDescent`][]: the paper's normalised gradient descent, Eq. 11."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._arguments import check_positive
from .._problem._problem import Problem
from ._line_search import retry_halving
from ._optimizer import AbstractOptimizer, StopReason, floats


@dataclasses.dataclass
class PaperDescent(AbstractOptimizer):
    """The paper's update, Eq. 11: gamma_i <- gamma_i - step * (dJ/dgamma_i / sum_j
    |dJ/dgamma_j|) * sigma_i, in the scaled variables, then the projection.

    `step` is the paper's Delta gamma (here one value for all scaled variables); the
    paper's sigma_i ("scaling so the constraints hold") is realised exactly by the
    projection, so sigma_i = 1. Every step is accepted, as in the paper, unless the
    simulation fails, which halves the step.
    """

    step_size: float = 0.05
    name: str = "paper"

    def __post_init__(self):
        check_positive(self, "step_size")

    def evaluate(self, problem: Problem, z) -> tuple:
        """`problem.value_and_grad(z)`."""
        return problem.value_and_grad(z)

    def init(self, problem: Problem, z, f, g) -> dict:
        return {"z": floats(z), "f": f, "g": floats(g), "scale": 1.0}

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        z, g = np.array(state["z"]), np.array(state["g"])
        retried = retry_halving(
            problem,
            lambda scale: z - self.step_size * scale * g / np.sum(np.abs(g)),
            state["scale"],
        )
        if not isinstance(retried, tuple):
            return state, retried
        trial, f_new, g_new, scale = retried
        return {"z": floats(trial), "f": f_new, "g": floats(g_new), "scale": scale}, None
