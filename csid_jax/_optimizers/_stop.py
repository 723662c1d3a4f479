"""[`csid_jax.MassRayStop`][]: a stop rule for problems without a finite minimizer."""

from __future__ import annotations

import dataclasses

import numpy as np

from .._arguments import check_count
from .._problem._problem import Problem
from ._optimizer import StopReason


@dataclasses.dataclass
class MassRayStop:
    """Stop a run whose problem has no finite minimizer in the direction of more mass.

    Every `every` iterations, J is evaluated at the current design with all its areas
    scaled by `factor` (gains unchanged). If that design, `factor` times heavier, has a
    lower J than the current one, J is still falling along the mass ray: the optimizer
    would go on adding mass, so the run stops with the reason "no finite minimizer: J
    falls along the mass ray". Meant for unbounded area sets (UU) without a mass term,
    where J need not be bounded below by any increasing function of the mass.
    """

    problem: Problem
    every: int = 20
    factor: float = 4.0
    name = StopReason.NO_FINITE_MINIMIZER

    def __post_init__(self):
        check_count(self, "every")
        if not self.factor > 1:
            raise ValueError(
                f"MassRayStop.factor must be > 1 (a heavier design), got {self.factor!r}."
            )

    def __call__(self, record: dict) -> StopReason | None:
        if record["iteration"] % self.every:
            return None
        last = record["history"][-1]
        z = np.array(last["z"])
        layout = self.problem.design
        heavier = layout.with_areas(z, layout.areas(z) * self.factor)
        probe = self.problem.value(heavier)
        last["mass_ray"] = {"factor": self.factor, "f": probe}
        return self.name if probe < last["f"] else None
