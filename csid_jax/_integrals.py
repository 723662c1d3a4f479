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

    The vector field contracts them in two matrix products: `linear` stacks the rows
    contracted with a vector of the modes (psi, a_psi, g, a_g, psi_psi), `quadratic` those
    contracted with vec(a b^T) (vec g, vec a_g, vec psi_psi, psi_g[j, (k, l)],
    psi_g[k, (j, l)], g_g[(i, j), (k, l)], g_g[(i, k), (j, l)]); see
    `FlexibleSpacecraft.mass_matrix_and_forces`.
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
    linear: Float[Array, "rows modes"]
    quadratic: Float[Array, "rows modes2"]


def modal_integrals(beam: BeamModel, hub_radius: Float[Array, ""]) -> ModalIntegrals:
    """The [`csid_jax.ModalIntegrals`][] of `beam` with its root `hub_radius` (m) from A*."""
    m, psi, g = beam.point_mass, beam.point_shape, beam.point_stiffening
    a = hub_radius + beam.point_x
    psi_m = (m @ psi)[None]
    a_psi = ((m * a) @ psi)[None]
    g_sum = jnp.einsum("p,pij->ij", m, g)
    a_g = jnp.einsum("p,pij->ij", m * a, g)
    psi_psi = jnp.einsum("p,pi,pj->ij", m, psi, psi)
    psi_g = jnp.einsum("p,pj,pkl->jkl", m, psi, g)
    g_g = jnp.einsum("p,pij,pkl->ijkl", m, g, g)
    nu = psi.shape[1]
    linear = jnp.concatenate([psi_m, a_psi, g_sum, a_g, psi_psi])
    quadratic = jnp.concatenate(
        [
            g_sum.reshape(1, -1),
            a_g.reshape(1, -1),
            psi_psi.reshape(1, -1),
            psi_g.reshape(nu, nu * nu),
            psi_g.transpose(1, 0, 2).reshape(nu, nu * nu),
            g_g.reshape(nu * nu, nu * nu),
            g_g.transpose(0, 2, 1, 3).reshape(nu * nu, nu * nu),
        ]
    )
    return ModalIntegrals(
        mass=jnp.sum(m),
        first=m @ a,
        second=m @ a**2,
        third=m @ a**3,
        psi=psi_m[0],
        a_psi=a_psi[0],
        a2_psi=(m * a**2) @ psi,
        psi_psi=psi_psi,
        g=g_sum,
        a_g=a_g,
        psi_g=psi_g,
        g_g=g_g,
        linear=linear,
        quadratic=quadratic,
    )
