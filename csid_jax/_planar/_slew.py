"""The planar model's slew check: its rigid reference flown alone through the slew."""

from __future__ import annotations

import diffrax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._model import closed_loop, initial_state, state_scales
from .._scenario._scenario import Scenario
from .._shared import reference_torque, torque_switch_times
from .._solve._slew import SlewCheck, torque_limit_check


def planar_slew_check(gamma: Float[Array, " n_design"], scenario: Scenario) -> SlewCheck:
    """Fly the rigid reference of design `gamma` `(n_design,)` through the slew.

    The rigid reference is the design's own spacecraft flown rigid under the reference
    torque (orbit and gravity included), the motion J's tracking term measures against;
    it is integrated alone from 0 to `slew_time` (Tsit5, rtol 1e-10). Differentiable and
    jit-able.

    **Returns:** a [`csid_jax.SlewCheck`][].
    """
    scenario = scenario.checked()
    field = closed_loop(gamma, scenario)
    y0 = initial_state(scenario)[field.layout.reference]

    def rigid(t, y, args):
        del args
        q, u = y[:3], y[3:]
        torque = reference_torque(t, field.torque_amplitude, field.slew_time)
        return jnp.concatenate([u, field.flexible.rigid_accelerations(q, u, torque)])

    # R ~ 7e6 m and the angles ~ 1 rad: the reference's own per-component sizes.
    scales = state_scales(scenario)[field.layout.reference]
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(rigid),
        diffrax.Tsit5(),
        t0=0.0,
        t1=scenario.slew_time,
        dt0=None,
        y0=y0,
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=diffrax.ClipStepSizeController(
            # The solve ends at t_m, so only the torque's first switch lies inside it.
            diffrax.PIDController(rtol=1e-10, atol=1e-12 * scales),
            jump_ts=torque_switch_times(scenario.slew_time)[:1],
        ),
        max_steps=100_000,
    )
    return SlewCheck(
        commanded=scenario.theta0 + scenario.slew_angle,
        reference_end=sol.ys[-1, 2],
        slew_angle=jnp.asarray(scenario.slew_angle),
        **torque_limit_check(field, scenario),
    )
