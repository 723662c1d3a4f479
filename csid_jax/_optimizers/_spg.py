"""[`csid_jax.SpectralProjectedGradient`][]: projected gradient with Barzilai-Borwein
steps and a non-monotone Armijo line search."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._arguments import check_armijo, check_count, check_positive
from .._problem._problem import Problem
from ._line_search import armijo_backtrack, bounded
from ._optimizer import AbstractOptimizer, StopReason, floats


@dataclasses.dataclass
class SpectralProjectedGradient(AbstractOptimizer):
    """Spectral projected gradient (SPG2 of Birgin, Martinez and Raydan, 2000).

    Direction d = P(z - alpha g) - z with the Barzilai-Borwein step alpha; a
    non-monotone Armijo backtracking over the last `memory` values accepts
    J(z + t d) <= max(recent J) + `armijo` t g.d. d is shortened so that no scaled
    variable moves by more than `max_step`. A failed evaluation (inf) is a rejected
    trial: the step shrinks, the run goes on.
    """

    alpha_min: float = 1e-8
    alpha_max: float = 1e3
    first_step: float = 0.05  # largest change of any scaled variable in the first trial
    memory: int = 5
    armijo: float = 1e-4
    max_backtracks: int = 30
    max_step: float = 2.0  # largest change of any scaled variable in one trial
    name: str = "spg"

    def __post_init__(self):
        check_positive(self, "max_step", "alpha_min", "alpha_max", "first_step")
        if not self.alpha_min < self.alpha_max:
            raise ValueError(
                f"SpectralProjectedGradient needs alpha_min < alpha_max, got {self.alpha_min!r} and {self.alpha_max!r}."
            )
        check_armijo(self)
        check_count(self, "memory")
        check_count(self, "max_backtracks")

    def evaluate(self, problem: Problem, z) -> tuple:
        """`problem.value_and_grad(z)`."""
        return problem.value_and_grad(z)

    def init(self, problem: Problem, z, f, g) -> dict:
        alpha = self.first_step / max(float(np.max(np.abs(g))), 1e-300)
        return {"z": floats(z), "f": f, "g": floats(g), "alpha": alpha, "recent": [f]}

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        z, g = np.array(state["z"]), np.array(state["g"])
        alpha = min(max(state["alpha"], self.alpha_min), self.alpha_max)
        # Shrinking d keeps z + t d feasible: it stays on the segment to P(z - alpha g).
        d = bounded(problem.project(z - alpha * g) - z, self.max_step)
        accepted = armijo_backtrack(
            problem,
            z,
            g,
            max(state["recent"]),
            lambda t: z + t * d,
            self.armijo,
            self.max_backtracks,
        )
        if not isinstance(accepted, tuple):
            return state, accepted
        trial, f_new, g_new = accepted
        s, y = trial - z, g_new - g
        sy = float(s @ y)
        alpha = float(s @ s) / sy if sy > 0 else self.alpha_max
        recent = (state["recent"] + [f_new])[-self.memory :]
        return {
            "z": floats(trial),
            "f": f_new,
            "g": floats(g_new),
            "alpha": alpha,
            "recent": recent,
        }, None
