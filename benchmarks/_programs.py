"""What several benchmark scripts time: J's gradient by the discrete adjoint and by
diffrax's reverse mode, and a paper case's problem and start."""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import numpy as np

import csid_jax as cj
from experiments.paper import get_case


def _checkpoint_J(gamma, scenario):
    return cj.performance_index(
        gamma, scenario, adjoint=cj.checkpoint_adjoint(scenario, diffrax.SaveAt(t1=True))
    )


grad = eqx.filter_jit(jax.grad(cj.performance_index))
"""J's gradient by its default, the discrete adjoint."""
grad_checkpoint = eqx.filter_jit(jax.grad(_checkpoint_J))
"""J's gradient by diffrax's reverse mode (`csid_jax.checkpoint_adjoint`)."""


def case_problem(case_id: str, max_steps: int, scenario: dict | None = None):
    """`(problem, z0)`: the `csid_jax.Problem` of study case `case_id` (its scenario with
    the solver's step limit `max_steps` and the Scenario fields `scenario` on top, e.g. a
    shorter manoeuvre) and its scaled start z0 = [xi, log G]."""
    case = get_case(case_id)
    scenario = case.scenario(max_steps=max_steps, **(scenario or {}))
    gamma0 = np.asarray(case.initial_design({}))
    constraint = case.constraint(gamma0)
    return cj.Problem(scenario, constraint), scenario.design.to_scaled(gamma0)
