"""Modal integrals: the beam's mass-weighted moments, computed once per design.

Kane's mass matrix, the velocity-dependent forces and the tidal forces of the beam are
sums over its mass points p of polynomials in the modal coordinates eta (geometric
stiffening makes them quartic). With a_p = r_h + x_p the point's undeformed distance from
the hub centre, psi_p = Psi(x_p) its mode shapes and G_p = G(x_p) its stiffening matrix,
every such sum is a contraction of eta with one of the moments below, so the vector field
never loops over points.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._fea import BeamModel


class ModalIntegrals(eqx.Module):
    """Moments sum_p m_p (...) of the beam's mass points (m_p in kg, a_p in m, psi_p in
    kg^(-1/2), G_p in 1/(m kg)).

    - `mass` = sum m; `first`, `second`, `third` = sum m a^k, k = 1, 2, 3.
    - `psi`, `a_psi`, `a2_psi` = sum m a^k psi, `(modes,)`.
    - `psi_psi` = sum m psi psi^T (the identity for mass-normalised modes), `(modes, modes)`.
    - `g`, `a_g` = sum m G, sum m a G, `(modes, modes)`.
    - `psi_g[j, k, l]` = sum m psi_j G_kl, `(modes, modes, modes)`.
    - `g_g[i, j, k, l]` = sum m G_ij G_kl, `(modes,) * 4`.
    """

    mass: Float[Array, ""]
    first: Float[Array, ""]
    second: Float[Array, ""]
    third: Float[Array, ""]
    psi: Float[Array, " modes"]
    a_psi: Float[Array, " modes"]
    a2_psi: Float[Array, " modes"]
    psi_psi: Float[Array, "modes modes"]
    g: Float[Array, "modes modes"]
    a_g: Float[Array, "modes modes"]
    psi_g: Float[Array, "modes modes modes"]
    g_g: Float[Array, "modes modes modes modes"]


def modal_integrals(beam: BeamModel, hub_radius: Float[Array, ""]) -> ModalIntegrals:
    """The [`csid_jax.ModalIntegrals`][] of `beam` with its root `hub_radius` (m) from A*."""
    m, psi, g = beam.point_mass, beam.point_shape, beam.point_stiffening
    a = hub_radius + beam.point_x
    return ModalIntegrals(
        mass=jnp.sum(m),
        first=m @ a,
        second=m @ a**2,
        third=m @ a**3,
        psi=m @ psi,
        a_psi=(m * a) @ psi,
        a2_psi=(m * a**2) @ psi,
        psi_psi=jnp.einsum("p,pi,pj->ij", m, psi, psi),
        g=jnp.einsum("p,pij->ij", m, g),
        a_g=jnp.einsum("p,pij->ij", m * a, g),
        psi_g=jnp.einsum("p,pj,pkl->jkl", m, psi, g),
        g_g=jnp.einsum("p,pij,pkl->ijkl", m, g, g),
    )
