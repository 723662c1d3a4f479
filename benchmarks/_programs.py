"""What several benchmark scripts time: J's gradient by the discrete adjoint and by
diffrax's reverse mode, a paper case's problem and start, and the 3-D guide's spacecraft."""

from __future__ import annotations

import math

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


def guide_scenario(quick: bool = False, **changes) -> cj.SpatialScenario:
    """The 3-D guide's spacecraft (examples/spatial_spacecraft.py; `quick`: its --quick
    one), with the `SpatialScenario` fields `changes` on top."""
    size = dict(n_modes=1, n_modes_out=1, n_sections=3) if quick else {}
    slew_time, t_final = (10.0, 15.0) if quick else (60.0, 120.0)
    fields = dict(
        hub_mass=300.0,
        hub_inertia_1=150.0,
        hub_inertia_2=220.0,
        hub_inertia=260.0,
        beam_length=15.0,
        theta0=math.radians(40.0),
        pitch0=math.radians(-5.0),
        roll0=math.radians(10.0),
        slew_axis=(0.4, 0.4, 1.0),
        slew_angle=math.radians(-30.0),
        slew_time=slew_time,
        t_final=t_final,
        reference="design",
        **size,
    )
    return cj.SpatialScenario.at_altitude(500e3, **{**fields, **changes})
