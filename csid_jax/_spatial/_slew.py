"""The 3-D model's slew check: where its rigid reference ends against the commanded
rotation (registered for [`csid_jax.slew_check`][])."""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax.numpy as jnp

from .._model import closed_loop, initial_state
from .._solve._simulate import solve
from .._solve._slew import SlewCheck, torque_limit_check
from ._closed_loop import circular_orbit, orbital_frame
from ._rotation import quat_from_matrix, rotation_matrix, rotation_vector
from ._scenario import SpatialScenario


def spatial_slew_check(gamma, scenario: SpatialScenario) -> SlewCheck:
    """The turn of the design's rigid reference from t = 0 to t_m relative to its orbital
    frame, as a rotation vector phi in hub axes, against `slew_angle` about the slew axis
    k: `reference_end` = phi . k, `off_axis` = |phi - (phi . k) k| (rad). The reference
    is flown with the whole closed loop, to t_m, at the scenario's tolerances."""
    scenario = scenario.checked()
    at_slew_end = eqx.tree_at(lambda s: s.t_final, scenario, scenario.slew_time)
    field = closed_loop(gamma, at_slew_end)
    end = solve(field, at_slew_end, diffrax.SaveAt(t1=True)).ys[-1]
    _, (delta, q, _, _), _ = field.layout.split(end)
    _, (_, q0, _, _), _ = field.layout.split(initial_state(at_slew_end))
    r_c, _ = circular_orbit(scenario.mu, scenario.orbit_radius, scenario.slew_time)
    c_eb = orbital_frame(r_c + delta).T @ rotation_matrix(q)
    c_eb0 = rotation_matrix(q0)  # E(0) = N
    phi = rotation_vector(quat_from_matrix(c_eb0.T @ c_eb))
    k = scenario.slew_unit_axis
    about = phi @ k
    return SlewCheck(
        commanded=jnp.asarray(scenario.slew_angle),
        reference_end=about,
        slew_angle=jnp.asarray(scenario.slew_angle),
        off_axis=jnp.sqrt(jnp.sum((phi - about * k) ** 2)),
        **torque_limit_check(field, scenario),
    )
