"""The closed loop of a hub with several appendages: the 3-D model's vector field
([`csid_jax.SpatialClosedLoop`][]) over an [`csid_jax.AppendageSpacecraft`][], its
initial state and state scales."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._saturation import ActuatorLimits
from .._spatial._closed_loop import (
    SpatialClosedLoop,
    SpatialStateLayout,
    initial_attitude,
    spatial_spacecraft,
    state_scales_for,
)
from ._beams import inertia_about_centre, nominal_inertia, one_beam_scenario
from ._dynamics import AppendageSpacecraft
from ._scenario import AppendageScenario


def appendage_spacecraft(xi, scenario: AppendageScenario) -> AppendageSpacecraft:
    """The [`csid_jax.AppendageSpacecraft`][] of the design's areas `xi` `(n_sections,)`
    (every area set's, `scenario.design`) in an [`csid_jax.AppendageScenario`][]."""
    beams, integrals = [], []
    for a, areas in zip(scenario.beams, scenario.appendage_areas(xi), strict=True):
        one = spatial_spacecraft(areas, one_beam_scenario(a, scenario))
        beams.append(one.beam)
        integrals.append(one.integrals)
    return AppendageSpacecraft(
        beams=tuple(beams),
        integrals=tuple(integrals),
        mounts=jnp.stack([a.mount for a in scenario.appendages]),
        frames=jnp.stack([a.frame() for a in scenario.appendages]),
        lengths=jnp.stack([a.beam_length for a in scenario.beams]),
        radii=jnp.stack([a.mount @ a.frame()[:, 0] for a in scenario.appendages]),
        mu=scenario.mu,
        hub_mass=scenario.hub_mass,
        hub_inertia=scenario.hub_inertias,
        actuated=tuple(a.tip_actuator for a in scenario.appendages),
        names=tuple(a.name for a in scenario.appendages),
    )


def rigid_inertia_about_centre(sc: AppendageSpacecraft) -> Float[Array, "3 3"]:
    """The undeformed spacecraft's inertia tensor about its mass centre, kg m^2, hub axes."""
    masses, rho = sc._rigid_points()
    first = masses @ rho
    second = jnp.einsum("p,pa,pb->ab", masses, rho, rho)
    return inertia_about_centre(sc.hub_inertia, sc.hub_mass + jnp.sum(masses), first, second)


def appendage_closed_loop(gamma, scenario: AppendageScenario) -> SpatialClosedLoop:
    """The 3-D closed loop ([`csid_jax.SpatialClosedLoop`][]) of design `gamma`
    `(n_design,)` over the scenario's hub and appendages: the same reference slew, the
    attitude feedback on the hub and the tip feedback on each actuated appendage."""
    gamma = jnp.asarray(gamma)
    if not jnp.issubdtype(gamma.dtype, jnp.floating):
        gamma = gamma.astype(jnp.float64)
    xi, gains = scenario.design.split(gamma)
    gains = eqx.error_if(gains, ~jnp.all(jnp.isfinite(gains)), "gamma: gains must be finite.")
    sc = appendage_spacecraft(xi, scenario)
    if scenario.reference == "design":
        reference_inertia = rigid_inertia_about_centre(sc)
    else:
        reference_inertia = nominal_inertia(scenario)
    return SpatialClosedLoop(
        flexible=sc,
        rigid=sc.rigid(),
        gains=gains,
        slew_axis=scenario.slew_unit_axis,
        slew_acceleration=4 * scenario.slew_angle / scenario.slew_time**2,
        reference_inertia=reference_inertia,
        slew_time=scenario.slew_time,
        lever_arm=scenario.lever_arm,
        orbit_radius=scenario.orbit_radius,
        layout=SpatialStateLayout(sum(a.n_all_modes for a in scenario.appendages)),
        control_cost=scenario.control_cost,
        limits=ActuatorLimits.of(scenario),
    )


def appendage_initial_state(scenario: AppendageScenario) -> Float[Array, " state"]:
    """The state at t = 0: the 3-D model's orbit, attitude and rates
    (`csid_jax.initial_state`), then each appendage's `eta0`, `eta_rate0` in turn."""
    q, omega = initial_attitude(scenario)
    zero = jnp.zeros(3)
    eta = jnp.concatenate([a.eta0 for a in scenario.appendages])
    eta_dot = jnp.concatenate([a.eta_rate0 for a in scenario.appendages])
    layout = SpatialStateLayout(eta.shape[0])
    return layout.join((zero, q, eta, zero, omega, eta_dot), (zero, q, zero, omega), jnp.zeros(3))


def appendage_state_scales(scenario: AppendageScenario) -> Float[Array, " state"]:
    """The 3-D model's state scales (`csid_jax.state_scales`) over every appendage's modes."""
    return state_scales_for(scenario, sum(a.n_all_modes for a in scenario.appendages))
