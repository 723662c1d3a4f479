"""Each appendage as a one-beam 3-D scenario (what builds its modes and integrals), and
the nominal rigid inertia of a hub with appendages: what the scenario and the closed
loop both need."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._spatial._scenario import SpatialScenario


def one_beam_scenario(appendage, scenario) -> SpatialScenario:
    """The one-beam 3-D scenario of `appendage`'s beam, its root at d = mount . axis along
    its own axis: what builds its modes and modal integrals."""
    a = appendage
    return SpatialScenario(
        hub_radius=a.mount @ a.frame()[:, 0],
        beam_length=a.beam_length,
        area_ref=a.area_ref,
        density=a.density,
        youngs_modulus=a.youngs_modulus,
        inertia_ref=a.inertia_ref,
        bending_inertia_ratio=a.bending_inertia_ratio,
        n_sections=a.n_sections,
        elements_per_section=a.elements_per_section,
        n_modes=a.n_modes,
        n_modes_out=a.n_modes_out,
        quadrature_points=scenario.quadrature_points,
        geometric_stiffening=scenario.geometric_stiffening,
    )


def nominal_inertia(scenario) -> Float[Array, "3 3"]:
    """I* `(3, 3)`, kg m^2: the rigid spacecraft with uniform beams (xi = 1) about its
    mass centre. A uniform beam of mass m = rho A0 L from root r along unit a has the
    moments m (r + a L/2) and m (r r^T + (r a^T + a r^T) L/2 + a a^T L^2/3) about A*."""
    hub = scenario.hub_inertias
    first, second, beams = jnp.zeros(3), jnp.zeros((3, 3)), 0.0
    for a in scenario.beams:
        m = a.density * a.area_ref * a.beam_length
        unit = a.frame()[:, 0]
        r, length = a.mount, a.beam_length
        first = first + m * (r + 0.5 * length * unit)
        second = second + m * (
            jnp.outer(r, r)
            + 0.5 * length * (jnp.outer(r, unit) + jnp.outer(unit, r))
            + length**2 / 3 * jnp.outer(unit, unit)
        )
        beams = beams + m
    return inertia_about_centre(hub, scenario.hub_mass + beams, first, second)


def inertia_about_centre(hub_inertia, total_mass, first, second) -> Float[Array, "3 3"]:
    """The inertia tensor about the mass centre, kg m^2, of a hub (principal inertias
    `hub_inertia` `(3,)` about A*) carrying mass of first and second moments `first` `(3,)`
    and `second` `(3, 3)` about A*; `total_mass` is the whole spacecraft's, kg."""
    centre = first / total_mass
    about_a = jnp.diag(hub_inertia) + jnp.trace(second) * jnp.eye(3) - second
    return about_a - total_mass * ((centre @ centre) * jnp.eye(3) - jnp.outer(centre, centre))
