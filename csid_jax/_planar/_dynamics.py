"""Equations of motion of the orbiting hub + flexible beam (Kane's method, planar).

Coordinates q = [R, Phi, Theta, eta_1..eta_nu] and speeds u = dq/dt ([the model][model-coordinates]).
A beam point at undeformed distance x from the root is at

    p(x) = R e_r + X(x) a1 + Y(x) a2,   X = r_h + x - s(x),   Y = w(x) = Psi(x) . eta,

with the foreshortening s(x) = 1/2 eta^T G(x) eta (geometric stiffening).

Kane's equations are formed with the auxiliary generalized speeds (v_A, dpsi, deta), where
v_A is the inertial velocity of the hub centre A* and psi = Phi + Theta is the inertial
attitude; their mass matrix is O(1) to O(10^3) instead of O(R^2) = O(10^13) for
(dR, dPhi, dTheta). The translational unknown is the hub's acceleration *relative to its
own free fall*, a_A - g(A*), so the uniform part of gravity, ~8.7 m/s^2, never enters a
linear solve; only the tidal difference g(p) - g(A*), ~1e-5 m/s^2, does, computed without
cancellation. The result is mapped back exactly to d^2(R, Phi, Theta)/dt^2.
"""

from __future__ import annotations

from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._shared import PointKinematics, relative_gravity
from .._structure._fea import BeamModel, BeamPoint
from ._integrals import ModalIntegrals


def _inverse3(a: Float[Array, "3 3"]) -> Float[Array, "3 3"]:
    """Inverse of a 3x3 matrix by its adjugate: one division and no chain of pivots."""
    cof = [
        [
            a[(i + 1) % 3, (j + 1) % 3] * a[(i + 2) % 3, (j + 2) % 3]
            - a[(i + 1) % 3, (j + 2) % 3] * a[(i + 2) % 3, (j + 1) % 3]
            for j in range(3)
        ]
        for i in range(3)
    ]
    inv_det = 1.0 / (a[0, 0] * cof[0][0] + a[0, 1] * cof[0][1] + a[0, 2] * cof[0][2])
    return jnp.stack([jnp.stack([cof[j][i] for j in range(3)]) for i in range(3)]) * inv_det


def _block_factor(matrix):
    """What the Schur-complement solve needs of `matrix`: A^-1, A^-1 B, B, S^-1."""
    a, b, c = matrix[:3, :3], matrix[:3, 3:], matrix[3:, 3:]
    a_inv = _inverse3(a)
    a_inv_b = a_inv @ b
    schur = c - b.T @ a_inv_b
    if schur.shape[0] == 3:
        schur_inv = _inverse3(schur)
    else:
        schur_inv = jnp.linalg.inv(schur)
    return a_inv, a_inv_b, b, schur_inv


def _block_apply(factor, rhs):
    """M^-1 rhs from `_block_factor(M)`: plain products, linear in `rhs`."""
    a_inv, a_inv_b, b, schur_inv = factor
    a_inv_f = a_inv @ rhs[:3]
    z2 = schur_inv @ (rhs[3:] - b.T @ a_inv_f)
    return jnp.concatenate([a_inv_f - a_inv_b @ z2, z2])


@jax.custom_jvp
def block_spd_solve(matrix: Float[Array, "n n"], rhs: Float[Array, " n"]) -> Float[Array, " n"]:
    """Solve Kane's SPD system (hub speeds first, then the modal speeds) by the Schur
    complement on the 3x3 hub block, each 3x3 block inverted by its adjugate.

    XLA compiles each sequential pivot of a factorisation into a small kernel of its
    own; this has two divisions in all. The derivative reuses the factors,
    dx = M^-1 (db - dM x), which keeps the reverse pass short.
    """
    return _block_apply(_block_factor(matrix), rhs)


@block_spd_solve.defjvp
def _block_spd_solve_jvp(primals, tangents):
    matrix, rhs = primals
    d_matrix, d_rhs = tangents
    factor = _block_factor(matrix)
    x = _block_apply(factor, rhs)
    return x, _block_apply(factor, d_rhs - d_matrix @ x)


def point_kinematics(
    hub_radius: Float[Array, ""],
    x: Float[Array, " points"],
    shape: Float[Array, "points modes"],
    stiffening: Float[Array, "points modes modes"],
    eta: Float[Array, " modes"],
    eta_dot: Float[Array, " modes"],
    psi_dot: Float[Array, ""],
) -> PointKinematics:
    """Kinematics of points with undeformed root distances `x` (m); see the module doc."""
    g_eta = stiffening @ eta  # (points, modes)
    s = 0.5 * g_eta @ eta
    big_x = hub_radius + x - s
    big_y = shape @ eta
    x_dot = -(g_eta @ eta_dot)
    y_dot = shape @ eta_dot
    rho = jnp.stack([big_x, big_y], -1)
    rho_dot = jnp.stack([x_dot - psi_dot * big_y, y_dot + psi_dot * big_x], -1)
    n = x.shape[0]
    eye = jnp.broadcast_to(jnp.eye(2), (n, 2, 2))
    v_psi = jnp.stack([-big_y, big_x], -1)[:, :, None]
    v_eta = jnp.stack([-g_eta, shape], 1)  # (points, 2, modes)
    partial = jnp.concatenate([eye, v_psi, v_eta], axis=-1)
    quad = jnp.einsum("pmn,m,n->p", stiffening, eta_dot, eta_dot)
    bias = jnp.stack(
        [
            -quad - 2 * psi_dot * y_dot - psi_dot**2 * big_x,
            2 * psi_dot * x_dot - psi_dot**2 * big_y,
        ],
        -1,
    )
    return PointKinematics(rho=rho, rho_dot=rho_dot, partial=partial, bias=bias)


def _tidal_tensor(mu, big_r, theta):
    """`(k1, gamma, k2, tau)` of the expanded tidal field in hub axes, e = r/|r|:

        g(r + rho) - g(r) = k1 gamma rho + k2 |rho|^2-order term + O(|rho|^3 / R^5),

    with k1 = -mu/R^3, gamma = I - 3 e e^T, k2 = mu/R^4, and for rho = (a, 0) the second-
    order term k2 a^2 tau, tau = 3 e_1 (1, 0) + (3/2 - 15/2 e_1^2) e."""
    e = [jnp.cos(theta), -jnp.sin(theta)]
    gamma = [[1 - 3 * e[0] * e[0], -3 * e[0] * e[1]], [-3 * e[1] * e[0], 1 - 3 * e[1] * e[1]]]
    scale = 1.5 - 7.5 * e[0] ** 2
    tau = [3 * e[0] + scale * e[0], scale * e[1]]
    return -mu / big_r**3, gamma, mu / big_r**4, tau


class FlexibleSpacecraft(eqx.Module):
    """The planar hub + flexible beam in orbit: masses, stiffness and gravity.

    Fields are arrays (pytree leaves), so every parameter can be differentiated.
    `accelerations` returns d^2 q/dt^2 for given hub torque and tip force; the
    closed-loop vector field that diffrax integrates is [`csid_jax.ClosedLoop`][].

    The beam enters through its [`csid_jax.ModalIntegrals`][] (the mass matrix and the
    velocity-dependent forces are exact polynomials in eta). `gravity` selects the tidal
    force on the beam: `"expanded"` (default) expands g(p) - g(A*) about A* to second
    order in |rho|/R ~ 3e-6 (the third order is ~1e-11 of the tidal force, itself ~1e-3
    of the slew torque); `"exact"` sums the exact inverse-square field over the beam's
    mass points, the reference the expansion is tested against.

    `actuator`: the [`csid_jax.BeamPoint`][] where the force F acts (`None`: the tip).
    """

    beam: BeamModel
    integrals: ModalIntegrals
    mu: Float[Array, ""]
    hub_mass: Float[Array, ""]
    hub_inertia: Float[Array, ""]
    hub_radius: Float[Array, ""]
    beam_length: Float[Array, ""]
    gravity: Literal["expanded", "exact"] = eqx.field(static=True, default="expanded")
    actuator: BeamPoint | None = None

    @property
    def n_modes(self) -> int:
        """Number of retained beam modes nu."""
        return self.beam.omega.shape[0]

    def energy_and_momentum(self, q, u):
        """`(energy J, angular momentum about the Earth's centre kg m^2/s)` of one state: `q`
        = (R, phi, theta, eta), `u` their rates (m, rad, m/s, rad/s)."""
        b = self.beam
        big_r, theta = q[0], q[2]
        r_dot, phi_dot, theta_dot = u[0], u[1], u[2]
        eta, eta_dot = q[3:], u[3:]
        psi_dot = phi_dot + theta_dot
        kin = self.kinematics(eta, eta_dot, psi_dot)
        cos_t, sin_t = jnp.cos(theta), jnp.sin(theta)
        r_body = big_r * jnp.stack([cos_t, -sin_t])
        v_hub = r_dot * jnp.stack([cos_t, -sin_t]) + big_r * phi_dot * jnp.stack([sin_t, cos_t])
        v_points = v_hub[None] + kin.rho_dot
        p_points = r_body[None] + kin.rho
        kinetic = 0.5 * (
            self.hub_mass * v_hub @ v_hub
            + self.hub_inertia * psi_dot**2
            + jnp.sum(b.point_mass * jnp.sum(v_points**2, -1))
        )
        elastic = 0.5 * jnp.sum((b.omega * eta) ** 2)
        gravity = -self.mu * (
            self.hub_mass / big_r + jnp.sum(b.point_mass / jnp.linalg.norm(p_points, axis=-1))
        )

        def cross(a, c):
            return a[..., 0] * c[..., 1] - a[..., 1] * c[..., 0]

        momentum = (
            self.hub_mass * cross(r_body, v_hub)
            + self.hub_inertia * psi_dot
            + jnp.sum(b.point_mass * cross(p_points, v_points))
        )
        return kinetic + elastic + gravity, momentum

    def kinematics(self, eta, eta_dot, psi_dot) -> PointKinematics:
        """The kinematics of the beam's mass points for modal state (eta, deta) and
        inertial attitude rate dpsi (rad/s): a `PointKinematics` (an internal module) with
        `rho`, `rho_dot` (positions and velocities relative to A*, in hub axes), the
        partial velocities `partial` and the velocity-dependent accelerations `bias`."""
        b = self.beam
        return point_kinematics(
            self.hub_radius, b.point_x, b.point_shape, b.point_stiffening, eta, eta_dot, psi_dot
        )

    def tip_point(self, eta, eta_dot, psi_dot):
        """The force actuator's kinematics (at the tip, or at `actuator`): `(PointKinematics
        of the point, slope dw/dx there (rad))`."""
        b = self.beam
        if self.actuator is None:
            x, shape, stiffening, slope = (
                self.beam_length,
                b.tip_shape,
                b.tip_stiffening,
                b.tip_slope,
            )
        else:
            a = self.actuator
            x, shape, stiffening, slope = a.x, a.shape, a.stiffening, a.slope
        kin = point_kinematics(
            self.hub_radius, x[None], shape[None], stiffening[None], eta, eta_dot, psi_dot
        )
        return kin, slope @ eta

    def mass_matrix_and_forces(self, q, u):
        """Kane's generalized mass matrix M `(3 + modes, 3 + modes)` in the speeds
        (v_A, dpsi, deta) and the beam's velocity-dependent and tidal generalized forces
        `(3 + modes,)`, from the modal integrals (no loop over the beam's points)."""
        ig = self.integrals
        big_r, theta = q[0], q[2]
        eta, eta_dot = q[3:], u[3:]
        w = u[1] + u[2]  # dpsi
        nu = eta.shape[0]
        # Every contraction of the moments with eta and deta, as four matrix products
        # (each small product compiled alone would cost a kernel launch of its own).
        x = jnp.stack([eta, eta_dot], 1)  # (modes, 2)
        pairs = jnp.stack(
            [
                jnp.outer(a, b).ravel()
                for a, b in ((eta, eta), (eta, eta_dot), (eta_dot, eta), (eta_dot, eta_dot))
            ],
            1,
        )  # vec(a b^T), (modes^2, 4)
        lin = ig.linear @ x  # columns: eta, deta
        quad = ig.quadratic @ pairs  # columns: the four pairs above
        ln, qd = ig.layout.linear_rows, ig.layout.quadratic_rows
        psi_s = 0.5 * quad[qd["psi_g"], 0]  # sum m s psi
        s_g = 0.5 * quad[qd["g_g"], 0].reshape(nu, nu)  # sum m s G
        r_g = quad[qd["g_g"], 3].reshape(nu, nu)  # sum m G (deta^T G deta)
        second = jnp.concatenate([psi_s[None], quad[qd["psi_g"], 3][None], r_g, s_g]) @ x
        s_g_pairs = s_g.reshape(1, -1) @ pairs[:, :2]  # eta^T s_g eta, eta^T s_g deta
        # Point sums in hub axes, X = a - s and Y = psi.eta the point's coordinates:
        y_sum = lin[ln["psi"], 0]
        g_eta = lin[ln["g"], 0]  # sum m G eta
        a_g_eta = lin[ln["a_g"], 0]  # sum m a G eta
        psi_psi_eta = lin[ln["psi_psi"], 0]  # sum m Y psi
        s_g_eta = second[2 + nu :, 0]  # sum m s G eta (the rows of s_g in `second`)
        x_sum = ig.first - 0.5 * quad[qd["g"], 0]
        yy = quad[qd["psi_psi"], 0]
        xy = lin[ln["a_psi"], 0] - second[0, 0]
        xx = ig.second - quad[qd["a_g"], 0] + 0.5 * s_g_pairs[0, 0]
        x_g_eta = a_g_eta - s_g_eta  # sum m X G eta
        y_g_eta = quad[qd["psi_g_kjl"], 0]  # sum m Y G eta
        x_psi = ig.a_psi - psi_s  # sum m X psi
        g_eta_g_eta = quad[qd["g_g_ikjl"], 0].reshape(nu, nu)  # sum m (G eta)(G eta)^T

        hub = self.hub_mass + ig.mass
        zero = jnp.zeros(())
        top = jnp.stack(
            [
                jnp.stack([hub, zero, -y_sum]),
                jnp.stack([zero, hub, x_sum]),
                jnp.stack([-y_sum, x_sum, self.hub_inertia + xx + yy]),
            ]
        )
        coupling = jnp.stack([-g_eta, ig.psi, y_g_eta + x_psi])  # (3, modes)
        mass_matrix = jnp.block([[top, coupling], [coupling.T, g_eta_g_eta + ig.psi_psi]])

        # -sum m P^T (velocity-dependent acceleration of each point).
        x_g_eta_dot = quad[qd["a_g"], 1] - s_g_pairs[0, 1]  # (sum m X G eta) . deta
        inertial = jnp.concatenate(
            [
                jnp.stack(
                    [
                        quad[qd["g"], 3] + 2 * w * lin[ln["psi"], 1] + w**2 * x_sum,
                        2 * w * quad[qd["g"], 1] + w**2 * y_sum,
                        -second[1, 0] - 2 * w * (quad[qd["psi_psi"], 1] - x_g_eta_dot),
                    ]
                ),
                -second[2 : 2 + nu, 0]
                - 2 * w * quad[qd["psi_g_kjl"], 2]
                - w**2 * x_g_eta
                + 2 * w * quad[qd["psi_g"], 1]
                + w**2 * psi_psi_eta,
            ]
        )

        if self.gravity == "exact":
            kin = self.kinematics(eta, eta_dot, w)
            r_body = big_r * jnp.stack([jnp.cos(theta), -jnp.sin(theta)])
            tidal_points = relative_gravity(self.mu, r_body, kin.rho)
            tidal = jnp.einsum("p,pai,pa->i", self.beam.point_mass, kin.partial, tidal_points)
        else:
            # n_ab = sum m P[a, :] rho_b, P the points' partial velocities.
            k1, gamma, k2, tau = _tidal_tensor(self.mu, big_r, theta)
            n00 = jnp.concatenate([jnp.stack([x_sum, zero, -xy]), -x_g_eta])
            n01 = jnp.concatenate([jnp.stack([y_sum, zero, -yy]), -y_g_eta])
            n10 = jnp.concatenate([jnp.stack([zero, x_sum, xx]), x_psi])
            n11 = jnp.concatenate([jnp.stack([zero, y_sum, xy]), psi_psi_eta])
            first_order = gamma[0][0] * n00 + gamma[0][1] * (n01 + n10) + gamma[1][1] * n11
            # Second order with rho = (a, 0): its deflection terms are ~1e-3 of it.
            second_order = jnp.concatenate(
                [
                    jnp.stack([tau[0] * ig.second, tau[1] * ig.second, tau[1] * ig.third]),
                    tau[1] * ig.a2_psi,
                ]
            )
            tidal = k1 * first_order + k2 * second_order
        return mass_matrix, inertial + tidal

    def accelerations(
        self,
        q: Float[Array, " dof"],
        u: Float[Array, " dof"],
        torque: Float[Array, ""],
        tip_force: Float[Array, ""],
    ) -> Float[Array, " dof"]:
        """d^2 q / dt^2 from Kane's equations.

        **Arguments:**

        - `q`, `u`: coordinates [R (m), Phi (rad), Theta (rad), eta] and their rates.
        - `torque`: hub torque T about a3, N m. `tip_force`: F along the deformed beam's
          normal at the tip (or at `actuator`), N.

        **Returns:** d^2 q/dt^2, same shape as `q`.
        """
        b = self.beam
        eta = q[3:]
        mass_matrix, forces = self.mass_matrix_and_forces(q, u)
        # The tip force acts along the deformed beam's normal at the tip.
        tip, tip_slope = self.tip_point(eta, u[3:], u[1] + u[2])
        normal = tip_force * jnp.stack([-jnp.sin(tip_slope), jnp.cos(tip_slope)])
        tip_force_generalized = tip.partial[0].T @ normal
        elastic = jnp.concatenate([jnp.stack([0.0, 0.0, torque]), -(b.omega**2) * eta])
        z = block_spd_solve(mass_matrix, forces + tip_force_generalized + elastic)
        rigid = self._rigid_coordinates(q, u, z[0], z[1], z[2])
        return jnp.concatenate([rigid, z[3:]])

    def rigid_accelerations(
        self, q: Float[Array, " 3"], u: Float[Array, " 3"], torque: Float[Array, ""]
    ) -> Float[Array, " 3"]:
        """d^2 [R, Phi, Theta]/dt^2 of the same spacecraft flown rigid (eta = 0).

        Its mass matrix in (a_rel, d2psi) is constant, [[m, 0, 0], [0, m, S1],
        [0, S1, J3 + S2]] with S1, S2 the beam's first and second moments about A*, so
        the 3x3 solve is written out. `torque`: hub torque, N m. Gravity as in
        `accelerations` (`gravity`).
        """
        ig = self.integrals
        big_r, theta = q[0], q[2]
        psi_dot = u[1] + u[2]
        if self.gravity == "exact":
            b = self.beam
            arm = self.hub_radius + b.point_x
            r_body = big_r * jnp.stack([jnp.cos(theta), -jnp.sin(theta)])
            rho = jnp.stack([arm, jnp.zeros_like(arm)], -1)
            tidal = relative_gravity(self.mu, r_body, rho)
            pull = b.point_mass @ tidal  # sum m (g(p) - g(A*))
            moment = (b.point_mass * arm) @ tidal[:, 1]
        else:
            k1, gamma, k2, tau = _tidal_tensor(self.mu, big_r, theta)
            pull = [k1 * ig.first * gamma[i][0] + k2 * ig.second * tau[i] for i in range(2)]
            moment = k1 * ig.second * gamma[1][0] + k2 * ig.third * tau[1]
        total = self.hub_mass + ig.mass
        first, second = ig.first, ig.second
        f1 = pull[0] + psi_dot**2 * first  # centripetal pull of the beam
        f2 = pull[1]
        f3 = moment + torque
        inertia = self.hub_inertia + second
        det = total * inertia - first**2
        a2 = (inertia * f2 - first * f3) / det
        psi_ddot = (total * f3 - first * f2) / det
        return self._rigid_coordinates(q, u, f1 / total, a2, psi_ddot)

    def _rigid_coordinates(self, q, u, a1, a2, psi_ddot):
        """Map (a_A - g(A*)) in hub axes and d2psi to d^2 [R, Phi, Theta]/dt^2."""
        big_r, theta = q[0], q[2]
        r_dot, phi_dot = u[0], u[1]
        cos_t, sin_t = jnp.cos(theta), jnp.sin(theta)
        a_r = a1 * cos_t - a2 * sin_t
        a_t = a1 * sin_t + a2 * cos_t
        # d2R = e_r . a_A + R dPhi^2, with e_r . g(A*) = -mu/R^2.
        r_ddot = a_r - self.mu / big_r**2 + big_r * phi_dot**2
        phi_ddot = (a_t - 2 * r_dot * phi_dot) / big_r
        return jnp.stack([r_ddot, phi_ddot, psi_ddot - phi_ddot])
