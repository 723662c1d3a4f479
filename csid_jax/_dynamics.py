"""Equations of motion of the orbiting hub + flexible beam (Kane's method, planar).

Coordinates q = [R, Phi, Theta, eta_1..eta_nu] and speeds u = dq/dt (MODEL.md section 1).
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

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ._fea import BeamModel


def relative_gravity(
    mu: Float[Array, ""], r: Float[Array, " 2"], rho: Float[Array, "points 2"]
) -> Float[Array, "points 2"]:
    """g(r + rho) - g(r) for inverse-square gravity g(p) = -mu p / |p|^3, m/s^2.

    Written so that no term of size |g| is subtracted from another: accurate to machine
    precision *relative to the difference* even for |rho| / |r| ~ 1e-6.
    """
    d = r + rho
    r2 = jnp.dot(r, r)
    d2 = jnp.sum(d * d, axis=-1)
    r1, d1 = jnp.sqrt(r2), jnp.sqrt(d2)
    r_minus_d = -(2 * rho @ r + jnp.sum(rho * rho, axis=-1)) / (r1 + d1)
    cube_diff = r_minus_d * (r2 + r1 * d1 + d2)  # r^3 - d^3
    inv_cube_diff = cube_diff / (r2 * r1 * d2 * d1)  # 1/d^3 - 1/r^3
    return -mu * (rho / (d2 * d1)[:, None] + r[None, :] * inv_cube_diff[:, None])


def _cholesky(matrix):
    """Unrolled Cholesky factor of a small SPD matrix, as nested lists of scalars."""
    n = matrix.shape[0]
    low = [[None] * n for _ in range(n)]
    for j in range(n):
        low[j][j] = jnp.sqrt(matrix[j, j] - sum(low[j][k] ** 2 for k in range(j)))
        for i in range(j + 1, n):
            low[i][j] = (matrix[i, j] - sum(low[i][k] * low[j][k] for k in range(j))) / low[j][j]
    return low


def _cholesky_solve(low, rhs):
    n = len(low)
    y = [None] * n
    for i in range(n):
        y[i] = (rhs[i] - sum(low[i][k] * y[k] for k in range(i))) / low[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(low[k][i] * x[k] for k in range(i + 1, n))) / low[i][i]
    return jnp.stack(x)


@jax.custom_jvp
def small_spd_solve(matrix: Float[Array, "n n"], rhs: Float[Array, " n"]) -> Float[Array, " n"]:
    """Solve a small symmetric positive definite system by an unrolled Cholesky.

    For n <= ~10 this fuses into one XLA kernel, about twice as fast on CPU as the LAPACK
    call, which matters inside a vector field evaluated ~10^4 times per solve. The
    derivative reuses the factor (dx = M^-1 (db - dM x)) instead of differentiating
    through the factorisation, which makes reverse mode ~25% cheaper.
    """
    return _cholesky_solve(_cholesky(matrix), rhs)


@small_spd_solve.defjvp
def _small_spd_solve_jvp(primals, tangents):
    matrix, rhs = primals
    d_matrix, d_rhs = tangents
    low = _cholesky(matrix)
    x = _cholesky_solve(low, rhs)
    return x, _cholesky_solve(low, d_rhs - d_matrix @ x)


class BodyKinematics(eqx.Module):
    """Positions and velocities of the beam points relative to A*, in hub axes (a1, a2).

    Also the partial velocities P (`(points, 2, 3 + modes)`): d(velocity)/d(v_A, dpsi,
    deta), and the velocity-dependent part `bias` of each point's relative acceleration.
    """

    rho: Float[Array, "points 2"]
    rho_dot: Float[Array, "points 2"]
    partial: Float[Array, "points 2 dof"]
    bias: Float[Array, "points 2"]


def body_kinematics(
    hub_radius: Float[Array, ""],
    x: Float[Array, " points"],
    shape: Float[Array, "points modes"],
    stiffening: Float[Array, "points modes modes"],
    eta: Float[Array, " modes"],
    eta_dot: Float[Array, " modes"],
    psi_dot: Float[Array, ""],
) -> BodyKinematics:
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
    return BodyKinematics(rho=rho, rho_dot=rho_dot, partial=partial, bias=bias)


class FlexibleSpacecraft(eqx.Module):
    """The planar hub + flexible beam in orbit: masses, stiffness and gravity.

    Fields are arrays (pytree leaves), so every parameter can be differentiated.
    `accelerations` returns d^2 q/dt^2 for given hub torque and tip force; the
    closed-loop vector field that diffrax integrates is [`csid_jax.ClosedLoop`][].
    """

    beam: BeamModel
    mu: Float[Array, ""]
    hub_mass: Float[Array, ""]
    hub_inertia: Float[Array, ""]
    hub_radius: Float[Array, ""]
    beam_length: Float[Array, ""]

    @property
    def n_modes(self) -> int:
        return self.beam.omega.shape[0]

    def beam_kinematics(self, eta, eta_dot, psi_dot) -> BodyKinematics:
        """[`BodyKinematics`][] of the beam's mass points for modal state (eta, deta) and
        inertial attitude rate dpsi (rad/s)."""
        b = self.beam
        return body_kinematics(
            self.hub_radius, b.point_x, b.point_shape, b.point_stiffening, eta, eta_dot, psi_dot
        )

    def tip_point(self, eta, eta_dot, psi_dot):
        """Tip kinematics: `(BodyKinematics of the tip, slope dw/dx at the tip (rad))`."""
        b = self.beam
        kin = body_kinematics(
            self.hub_radius,
            self.beam_length[None],
            b.tip_shape[None],
            b.tip_stiffening[None],
            eta,
            eta_dot,
            psi_dot,
        )
        return kin, b.tip_slope @ eta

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
        - `torque`: hub torque T about a3, N m. `tip_force`: F along b2 at the tip, N.

        **Returns:** d^2 q/dt^2, same shape as `q`.
        """
        b = self.beam
        big_r, theta = q[0], q[2]
        eta, eta_dot = q[3:], u[3:]
        psi_dot = u[1] + u[2]
        kin = self.beam_kinematics(eta, eta_dot, psi_dot)
        partial = kin.partial
        cos_t, sin_t = jnp.cos(theta), jnp.sin(theta)
        r_body = big_r * jnp.stack([cos_t, -sin_t])  # R e_r in (a1, a2)
        tidal = relative_gravity(self.mu, r_body, kin.rho)

        hub = jnp.concatenate([jnp.stack([self.hub_mass, self.hub_mass, self.hub_inertia]), jnp.zeros(self.n_modes)])
        mass_matrix = jnp.diag(hub) + jnp.einsum("p,pai,paj->ij", b.point_mass, partial, partial)
        forces = jnp.einsum("p,pai,pa->i", b.point_mass, partial, tidal - kin.bias)

        tip_kin, tip_slope = self.tip_point(eta, eta_dot, psi_dot)
        normal = tip_force * jnp.stack([-jnp.sin(tip_slope), jnp.cos(tip_slope)])
        forces = forces + tip_kin.partial[0].T @ normal
        forces = forces.at[2].add(torque)
        forces = forces.at[3:].add(-(b.omega**2) * eta)

        z = small_spd_solve(mass_matrix, forces)
        rigid = self._rigid_coordinates(q, u, z[0], z[1], z[2])
        return jnp.concatenate([rigid, z[3:]])

    def rigid_accelerations(
        self, q: Float[Array, " 3"], u: Float[Array, " 3"], torque: Float[Array, ""]
    ) -> Float[Array, " 3"]:
        """d^2 [R, Phi, Theta]/dt^2 of the same spacecraft flown rigid (eta = 0).

        Its mass matrix in (a_rel, d2psi) is constant, [[m, 0, 0], [0, m, S1],
        [0, S1, J3 + S2]] with S1, S2 the beam's first and second moments about A*, so
        the 3x3 solve is written out. `torque`: hub torque, N m.
        """
        b = self.beam
        big_r, theta = q[0], q[2]
        psi_dot = u[1] + u[2]
        arm = self.hub_radius + b.point_x
        cos_t, sin_t = jnp.cos(theta), jnp.sin(theta)
        r_body = big_r * jnp.stack([cos_t, -sin_t])
        rho = jnp.stack([arm, jnp.zeros_like(arm)], -1)
        tidal = relative_gravity(self.mu, r_body, rho)
        total = self.hub_mass + b.mass
        first, second = b.point_mass @ arm, b.point_mass @ arm**2
        f1 = b.point_mass @ tidal[:, 0] + psi_dot**2 * first  # centripetal pull of the beam
        f2 = b.point_mass @ tidal[:, 1]
        f3 = (b.point_mass * arm) @ tidal[:, 1] + torque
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
