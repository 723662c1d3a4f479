"""Modal integrals of the 3-D beam: its mass-weighted moments, computed once per design.

A beam point p sits at rho_p = (a_p - s_p) a1 + Phi_p eta from A* (`_dynamics.py`), with
a_p = r_h + x_p, Phi_p `(3, modes)` the rows (Psi_u, Psi_v, Psi_w) of its axial and two
bending shapes, and s_p = 1/2 eta^T G_p eta its foreshortening; its partial velocity in
the modes is J_p = Phi_p - a1 (G_p eta)^T. Every point sum of Kane's mass matrix and
velocity-dependent forces is then a polynomial in eta (quartic through the
foreshortening) whose coefficients are the moments below, so the vector field contracts
eta with them instead of summing over the points at every evaluation. The sections'
polar inertia, whose partial angular velocities do not depend on the state, enters as a
constant block and two sums.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


class SpatialIntegrals(eqx.Module):
    """Moments sum_p m_p (...) of the 3-D beam's mass points (m_p kg, a_p m, Phi_p
    kg^(-1/2), G_p 1/(m kg)); `modes` is the beam's modal vector (all families).

    - `mass`, `first`, `second` = sum m a^k, k = 0, 1, 2 (kg, kg m, kg m^2).
    - `phi`, `a_phi` = sum m Phi, sum m a Phi, `(3, modes)`.
    - `phi_phi[a, k, c, l]` = sum m Phi_ak Phi_cl, `(3, modes, 3, modes)`.
    - `g`, `a_g` = sum m G, sum m a G, `(modes, modes)`.
    - `g_phi[i, j, c, k]` = sum m G_ij Phi_ck, `(modes, modes, 3, modes)`.
    - `g_g[i, j, k, l]` = sum m G_ij G_kl, `(modes,) * 4`.
    - `phi_phi_trace` = sum m Phi^T Phi, `(modes, modes)` (the identity for the
      mass-normalised bending and axial modes).
    - `polar_matrix` `(6 + modes, 6 + modes)`: the sections' polar inertia in Kane's mass
      matrix, sum J_p c c^T with c = (0 0 0, 1 0 0, Psi_theta); `polar_twist` = sum J_p
      Psi_theta `(modes,)`, kg^(1/2) (zero-size data without torsion).
    - `stacked`: `g_g`, `g_phi`, `phi_phi`, `g`, `a_g`, `phi`, `a_phi` as one matrix, each
      with the index that meets eta first last (`_stacked`), for the vector field.
    """

    mass: Float[Array, ""]
    first: Float[Array, ""]
    second: Float[Array, ""]
    phi: Float[Array, "3 modes"]
    a_phi: Float[Array, "3 modes"]
    phi_phi: Float[Array, "3 modes 3 modes"]
    g: Float[Array, "modes modes"]
    a_g: Float[Array, "modes modes"]
    g_phi: Float[Array, "modes modes 3 modes"]
    g_g: Float[Array, "modes modes modes modes"]
    phi_phi_trace: Float[Array, "modes modes"]
    polar_matrix: Float[Array, "dof dof"]
    polar_twist: Float[Array, " modes"]
    stacked: Float[Array, "rows modes"]


def point_shapes(beam) -> Float[Array, "points 3 modes"]:
    """Phi_p: the rows (Psi_u, Psi_v, Psi_w) of each mass point's mode shapes, kg^(-1/2)."""
    axial = beam.point_axial if beam.n_axial else jnp.zeros_like(beam.point_axial)
    return jnp.concatenate([axial[:, None, :], beam.point_shape], 1)


def polar_mass_matrix(beam) -> Float[Array, "dof dof"]:
    """sum J_p c c^T `(6 + modes, 6 + modes)`, kg m^2: the sections' polar inertia in
    Kane's mass matrix, c = (0 0 0, 1 0 0, Psi_theta) their partial angular velocity
    about a1 in the speeds (u_A, omega, deta)."""
    points = beam.point_polar.shape[0]
    c = jnp.concatenate(
        [jnp.zeros((points, 3)), jnp.ones((points, 1)), jnp.zeros((points, 2)), beam.point_twist],
        -1,
    )
    return jnp.einsum("p,pi,pj->ij", beam.point_polar, c, c)


def spatial_integrals(beam, hub_radius: Float[Array, ""]) -> SpatialIntegrals:
    """The [`csid_jax.SpatialIntegrals`][] of a [`csid_jax.SpatialBeam`][] whose root is
    `hub_radius` (m) from A*."""
    m, g = beam.point_mass, beam.point_stiffening
    a = hub_radius + beam.point_x
    phi = point_shapes(beam)
    nu = beam.n_modes
    if beam.polar:
        polar_matrix = polar_mass_matrix(beam)
        polar_twist = beam.point_polar @ beam.point_twist
    else:
        polar_matrix = jnp.zeros((6 + nu, 6 + nu))
        polar_twist = jnp.zeros(nu)
    moments = dict(
        mass=jnp.sum(m),
        first=m @ a,
        second=m @ a**2,
        phi=jnp.einsum("p,pak->ak", m, phi),
        a_phi=jnp.einsum("p,pak->ak", m * a, phi),
        phi_phi=jnp.einsum("p,pak,pcl->akcl", m, phi, phi),
        g=jnp.einsum("p,pij->ij", m, g),
        a_g=jnp.einsum("p,pij->ij", m * a, g),
        g_phi=jnp.einsum("p,pij,pck->ijck", m, g, phi),
        g_g=jnp.einsum("p,pij,pkl->ijkl", m, g, g),
        phi_phi_trace=jnp.einsum("p,pak,pal->kl", m, phi, phi),
        polar_matrix=polar_matrix,
        polar_twist=polar_twist,
    )
    return SpatialIntegrals(**moments, stacked=_stacked(moments, nu))


def skew_rows(v: Float[Array, " 3"]) -> Float[Array, "3 3"]:
    """[v]x, the matrix of v x (.)."""
    zero = jnp.zeros(())
    return jnp.stack(
        [
            jnp.stack([zero, -v[2], v[1]]),
            jnp.stack([v[2], zero, -v[0]]),
            jnp.stack([-v[1], v[0], zero]),
        ]
    )


# epsilon_iab; numpy, so that importing csid_jax starts no JAX backend (configure_cpu).
_LEVI_CIVITA = np.zeros((3, 3, 3))
_LEVI_CIVITA[0, 1, 2] = _LEVI_CIVITA[1, 2, 0] = _LEVI_CIVITA[2, 0, 1] = 1.0
_LEVI_CIVITA = _LEVI_CIVITA - _LEVI_CIVITA.transpose(0, 2, 1)


def _stacked(moments: dict, nu: int) -> Float[Array, "rows modes"]:
    """The moments that meet eta first, each with the index that does last, stacked into
    one matrix: one product with [eta, deta] makes every first contraction (each small
    product compiled alone would cost a kernel launch of its own)."""
    return jnp.concatenate(
        [
            moments["g_g"].reshape(nu**3, nu),  # [i, j, k | l]
            moments["g_phi"].transpose(0, 2, 3, 1).reshape(3 * nu * nu, nu),  # [i, c, k | j]
            moments["phi_phi"].reshape(9 * nu, nu),  # [a, k, c | l]
            moments["g"],
            moments["a_g"],
            moments["phi"],
            moments["a_phi"],
        ]
    )


def beam_sums(ig: SpatialIntegrals, eta, eta_dot, omega):
    """Kane's point sums of the beam from its moments: `(mass matrix (6 + modes,) * 2,
    inertial forces (6 + modes,))` in the speeds (u_A, omega, deta), the forces being
    -sum m P^T (omega x (omega x rho) + 2 omega x rho_dot + rho_ddot at deta-dot fixed)
    (no tidal force), which `SpatialSpacecraft.point_terms` sums over the points.

    The polynomial is evaluated in three stacked products with [eta, deta] (`stacked`);
    s = 1/2 eta^T G eta and q = deta^T G deta are the foreshortening and its second rate,
    h = G eta."""
    nu = eta.shape[0]
    e1 = jnp.array([1.0, 0.0, 0.0])
    x = jnp.stack([eta, eta_dot], 1)  # (modes, 2)

    def split(rows, sizes):
        return jnp.split(rows, np.cumsum(sizes)[:-1])

    # First contractions: sum m (...) with one eta (column 0) or deta (column 1).
    gg1, gp1, pp1, g1, ag1, ph1, aph1 = split(
        ig.stacked @ x, (nu**3, 3 * nu * nu, 9 * nu, nu, nu, 3, 3)
    )
    gg_e = gg1[:, 0].reshape(nu, nu, nu)  # [i, j, k]: sum m G_ij h_k
    gg_d = gg1[:, 1].reshape(nu, nu, nu)  # [i, j, k]: sum m G_ij (G deta)_k
    gp_e = gp1[:, 0].reshape(nu, 3, nu)  # [i, c, k]: sum m h_i Phi_ck
    gp_d = gp1[:, 1].reshape(nu, 3, nu)  # [i, c, k]: sum m (G deta)_i Phi_ck
    pp_e = pp1[:, 0].reshape(3, nu, 3)  # [a, k, c]: sum m Phi_ak (Phi eta)_c
    pp_d = pp1[:, 1].reshape(3, nu, 3)  # [a, k, c]: sum m Phi_ak (Phi deta)_c
    h, a_h = g1[:, 0], ag1[:, 0]  # sum m h, sum m a h
    phi_eta, a_phi_eta = ph1[:, 0], aph1[:, 0]
    q_sum, a_q = eta_dot @ g1[:, 1], eta_dot @ ag1[:, 1]  # sum m q, sum m a q

    # Second contractions, each block [rows | the index that meets eta or deta].
    gg2, qg2, gp2, gp2t, gpd2, pp2 = split(
        jnp.concatenate(
            [
                gg_e.transpose(0, 2, 1).reshape(nu * nu, nu),  # [i, k | j]
                gg_d.reshape(nu * nu, nu),  # [i, j | k]
                gp_e.reshape(3 * nu, nu),  # [i, c | k]
                gp_e.transpose(1, 2, 0).reshape(3 * nu, nu),  # [c, k | i]
                gp_d.transpose(1, 2, 0).reshape(3 * nu, nu),  # [c, k | i]
                pp_e.transpose(0, 2, 1).reshape(9, nu),  # [a, c | k]
            ]
        )
        @ x,
        (nu * nu, nu * nu, 3 * nu, 3 * nu, 3 * nu, 9),
    )
    h_h = gg2[:, 0].reshape(nu, nu)  # sum m h_i h_k
    q_g = qg2[:, 1].reshape(nu, nu)  # sum m q G
    pe_h = gp2[:, 0].reshape(nu, 3).T  # [c, i]: sum m (Phi eta)_c h_i
    h_phi_d = gp2[:, 1].reshape(nu, 3)  # [k, c]: sum m h_k (Phi deta)_c
    s_phi = 0.5 * gp2t[:, 0].reshape(3, nu)  # sum m s Phi
    phi_hd = gp2t[:, 1].reshape(3, nu)  # [a, k]: sum m Phi_ak (h . deta)
    q_phi = gpd2[:, 1].reshape(3, nu)  # sum m q Phi
    pe_pe = pp2[:, 0].reshape(3, 3)  # sum m (Phi eta)_a (Phi eta)_c

    # Third contractions.
    third = jnp.concatenate([h_h, q_g, s_phi, q_phi]) @ x
    hh_e, hh_d = third[:nu, 0], third[:nu, 1]  # sum m h (h . eta), sum m h (h . deta)
    q_h = third[nu : 2 * nu, 0]  # sum m q h
    s_pe, q_pe = third[2 * nu : 2 * nu + 3, 0], third[2 * nu + 3 :, 0]
    s_h = 0.5 * hh_e  # sum m s h
    s_s = 0.25 * (hh_e @ eta)  # sum m s^2
    s_q = 0.5 * (q_h @ eta)  # sum m q s
    s_sum, a_s = 0.5 * (eta @ h), 0.5 * (eta @ a_h)

    # The first and second moments of rho, S and Q.
    first = (ig.first - s_sum) * e1 + phi_eta
    a_minus_s_pe = a_phi_eta - s_pe  # sum m (a - s)(Phi eta)
    q = pe_pe + jnp.outer(e1, a_minus_s_pe) + jnp.outer(a_minus_s_pe, e1)
    q = q + (ig.second - 2 * a_s + s_s) * jnp.outer(e1, e1)
    # T[a, b, k] = sum m rho_a J_bk, with J = Phi - a1 h^T.
    a_minus_s_j = ig.a_phi - s_phi - jnp.outer(e1, a_h - s_h)  # sum m (a - s) J
    pe_j = pp_e.transpose(2, 0, 1) - pe_h[:, None, :] * e1[None, :, None]
    t = pe_j + e1[:, None, None] * a_minus_s_j[None]
    # N = sum m J^T J, and V[a, k, c] = sum m J_ak (J deta)_c.
    n = ig.phi_phi_trace - gp_e[:, 0, :] - gp_e[:, 0, :].T + h_h
    v = (
        pp_d
        - e1[:, None, None] * h_phi_d[None]
        - phi_hd[:, :, None] * e1[None, None, :]
        + (e1[:, None] * e1[None, :])[:, None, :] * hh_d[None, :, None]
    )
    j_sum = ig.phi - jnp.outer(e1, h)

    inertia = jnp.trace(q) * jnp.eye(3) - q  # the beam's about A*
    # (rho x J_k)_i = eps_iab T[a, b, k]
    coupling = jnp.stack([t[1, 2] - t[2, 1], t[2, 0] - t[0, 2], t[0, 1] - t[1, 0]])
    mass_matrix = jnp.block(
        [
            [ig.mass * jnp.eye(3), -skew_rows(first), j_sum],
            [skew_rows(first), inertia, coupling],
            [j_sum.T, coupling.T, n],
        ]
    )

    # -sum m P^T (omega x (omega x rho) + 2 omega x rho_dot - q a1).
    first_dot = j_sum @ eta_dot
    p = t @ eta_dot  # [a, c]: sum m rho_a rho_dot_c
    q_rho = (a_q - s_q) * e1 + q_pe  # sum m q rho
    q_j0 = q_phi[0] - q_h  # sum m q J_0k
    force_a = (
        jnp.cross(omega, jnp.cross(omega, first)) + 2 * jnp.cross(omega, first_dot) - q_sum * e1
    )
    force_w = (
        jnp.cross(omega, inertia @ omega)
        + 2 * (omega * jnp.trace(p) - p.T @ omega)
        - jnp.cross(q_rho, e1)
    )
    w = jnp.outer(omega, omega) - (omega @ omega) * jnp.eye(3)
    # sum m J_ak (W rho)_a + 2 sum m J_ak ([omega]x rho_dot)_a, as one product.
    force_e = (
        jnp.concatenate(
            [t.transpose(2, 1, 0).reshape(nu, 9), v.transpose(1, 0, 2).reshape(nu, 9)], 1
        )
        @ jnp.concatenate([w.ravel(), 2 * skew_rows(omega).ravel()])
        - q_j0
    )
    return mass_matrix, -jnp.concatenate([force_a, force_w, force_e])
