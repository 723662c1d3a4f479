"""Kane's equations of a rigid hub carrying several flexible appendages.

Appendage i is clamped at r_i (hub axes, from A*) with its axes C_i = [axis, bending,
axis x bending] (`Appendage.frame`). Split its root as r_i = d_i a_i + o_i, d_i = r_i . a_i
along its own axis and o_i normal to it (zero for a radial root): its points sit at
rho = o_i + C_i rho_i, rho_i = (d_i + x + u - s, v, w), exactly the one-beam model's point
with hub radius d_i. Its share of Kane's equations is then the one-beam model's in its own
speeds, u_i = C_i^T (u_A + omega x o_i) (the foot point o_i's velocity) and
omega_i = C_i^T omega: its modal integrals (`csid_jax.SpatialIntegrals`, radius d_i) give
its mass matrix M_i and velocity-dependent forces F_i there, to which the foot point's
centripetal acceleration omega x (omega x o_i) adds -M_i[:, :3] C_i^T (omega x (omega x
o_i)). The map (u_A, omega, deta) -> (u_i, omega_i, deta_i) is linear and constant, T_i,
so the hub's equations gather T_i^T M_i T_i and T_i^T F_i over the appendages; the hub
couples them, and each appendage's modes are its own cantilever modes. The tidal force
is the exact inverse-square field at every appendage's mass points, as in the one-beam
model.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._shared import PointKinematics, relative_gravity
from .._spatial._dynamics import (
    SpatialBeam,
    point_kinematics,
    rigid_body_accelerations,
    spd_solve,
    tip_normals,
)
from .._spatial._integrals import SpatialIntegrals, beam_sums, point_shapes
from .._spatial._rotation import skew


class AppendageSpacecraft(eqx.Module):
    """The hub and its appendages: masses, stiffness and gravity.

    - `beams`: each appendage's [`csid_jax.SpatialBeam`][] (its two bending families),
      and `integrals` its [`csid_jax.SpatialIntegrals`][] about its root.
    - `mounts` `(appendages, 3)`: the roots r_i from A*, m; `frames` `(appendages, 3, 3)`:
      C_i (appendage to hub axes); `lengths` `(appendages,)`, m; `radii` `(appendages,)`:
      d_i = r_i . a_i, the root's distance along its own axis, m (in the integrals).
    - `hub_mass` (kg), `hub_inertia` `(3,)` (principal, about A*, kg m^2), `mu` (m^3/s^2).
    - `actuated` (static): which appendages carry a tip actuator; `names` (static): their
      names, for the labels of the linearization's modes.

    The modal vector eta is every appendage's modes in turn (first family, then second).
    """

    beams: tuple[SpatialBeam, ...]
    integrals: tuple[SpatialIntegrals, ...] | None
    mounts: Float[Array, "appendages 3"]
    frames: Float[Array, "appendages 3 3"]
    lengths: Float[Array, " appendages"]
    radii: Float[Array, " appendages"]
    mu: Float[Array, ""]
    hub_mass: Float[Array, ""]
    hub_inertia: Float[Array, " 3"]
    actuated: tuple[bool, ...] = eqx.field(static=True)
    names: tuple[str, ...] = eqx.field(static=True, default=())

    @property
    def n_modes(self) -> int:
        """Modes of the modal vector eta (every appendage's)."""
        return sum(b.n_modes for b in self.beams)

    def mode_names(self) -> tuple[str, ...]:
        """Each of eta's modes: its appendage's name (`names`, default "appendage i"),
        family and number ("wing+ in-plane 1")."""
        names = self.names or tuple(f"appendage {i + 1}" for i in range(len(self.beams)))
        return tuple(
            f"{a} {m}" for a, b in zip(names, self.beams, strict=True) for m in b.mode_names()
        )

    @property
    def modal_frequencies(self) -> Float[Array, " modes"]:
        """Each appendage's cantilever frequencies in turn, rad/s `(modes,)`."""
        return jnp.concatenate([b.omega for b in self.beams])

    @property
    def structural_mass(self) -> Float[Array, ""]:
        """The appendages' mass, kg."""
        return sum(b.mass for b in self.beams[1:]) + self.beams[0].mass

    def split(self, eta: Float[Array, "... modes"]) -> tuple[Float[Array, "... m"], ...]:
        """Each appendage's part of a modal vector (or of a batch of them)."""
        cuts, at = [], 0
        for b in self.beams[:-1]:
            at += b.n_modes
            cuts.append(at)
        return tuple(jnp.split(eta, cuts, axis=-1))

    @property
    def tip_sensor(self) -> Float[Array, "forces modes"]:
        """`(2 actuated, modes)`: each actuated appendage's tip (v(L), w(L)) per unit of
        each mode, in its own axes: what its tip feedback measures."""
        rows = []
        at = 0
        for b, actuated in zip(self.beams, self.actuated, strict=True):
            if actuated:
                rows.append(
                    jnp.zeros((2, self.n_modes)).at[:, at : at + b.n_modes].set(b.tip_shape)
                )
            at += b.n_modes
        return jnp.concatenate(rows) if rows else jnp.zeros((0, self.n_modes))

    def tip_deflection(self, eta: Float[Array, "... modes"]) -> Float[Array, "... appendages 2"]:
        """Each appendage's tip (v(L), w(L)) in its own axes, m, for modal states `eta`."""
        return jnp.stack(
            [e @ b.tip_shape.T for b, e in zip(self.beams, self.split(eta), strict=True)], -2
        )

    def rigid(self) -> AppendageSpacecraft:
        """The same spacecraft without modes (the rigid reference's)."""
        return eqx.tree_at(
            lambda s: (s.beams, s.integrals),
            self,
            (tuple(b.rigid() for b in self.beams), None),
            is_leaf=lambda x: x is None,
        )

    def _transform(self, i: int) -> Float[Array, "local dof"]:
        """T_i: the hub's speeds (u_A, omega, deta) to appendage i's speeds (u_i, omega_i,
        deta_i), u_i the velocity of its axis's foot point (the root offset)."""
        c_t, r = self.frames[i].T, self._root_offset(i)
        start = sum(b.n_modes for b in self.beams[:i])
        nu = self.beams[i].n_modes
        t = jnp.zeros((6 + nu, 6 + self.n_modes))
        t = t.at[:3, :3].set(c_t).at[:3, 3:6].set(-c_t @ skew(r)).at[3:6, 3:6].set(c_t)
        return t.at[6:, 6 + start : 6 + start + nu].set(jnp.eye(nu))

    def local_kinematics(self, i, eta_i, eta_dot_i, omega) -> PointKinematics:
        """Appendage i's mass points from its axis's foot point (the root offset), in its
        own axes and speeds."""
        b = self.beams[i]
        return point_kinematics(
            self.radii[i],
            b.point_x,
            b.point_shape,
            b.point_stiffening,
            eta_i,
            eta_dot_i,
            self.frames[i].T @ omega,
        )

    def _root_offset(self, i: int) -> Float[Array, " 3"]:
        """r_i minus its part along the appendage's axis, d_i a_i (d_i = r_i . a_i sits in
        the modal integrals, as the one-beam model's hub radius): zero for a radial root."""
        r, axis = self.mounts[i], self.frames[i][:, 0]
        return r - (r @ axis) * axis

    def mass_matrix_and_forces(self, r_body, omega, eta, eta_dot, torque, tip_force):
        """Kane's mass matrix `(dof, dof)` and generalized forces `(dof,)` (dof = 6 +
        modes) in the hub's speeds: the hub's inertia, the appendages' shares, the
        elastic, tidal, gyroscopic and gravity-gradient forces, the hub torque `torque`
        (N m, hub axes) and the tip forces (`tip_force` `(2 actuated,)`, N, on each
        actuated tip's deformed transverse axes)."""
        dof = 6 + self.n_modes
        matrix = (
            jnp.zeros((dof, dof))
            .at[:3, :3]
            .set(self.hub_mass * jnp.eye(3))
            .at[3:6, 3:6]
            .set(jnp.diag(self.hub_inertia))
        )
        big_r = jnp.sqrt(r_body @ r_body)
        e_r = r_body / big_r
        hub_torque = (
            torque
            - jnp.cross(omega, self.hub_inertia * omega)
            + 3 * self.mu / big_r**3 * jnp.cross(e_r, self.hub_inertia * e_r)
        )
        active = jnp.concatenate([jnp.zeros(3), hub_torque, -(self.modal_frequencies**2) * eta])
        inertial = jnp.zeros(dof)
        forces_at = iter(tip_force[2 * k : 2 * k + 2] for k in range(sum(self.actuated)))
        for i, (b, e, ed) in enumerate(
            zip(self.beams, self.split(eta), self.split(eta_dot), strict=True)
        ):
            c, offset = self.frames[i], self._root_offset(i)
            omega_i = c.T @ omega
            ig = self.integrals[i]
            local_matrix, local_forces = beam_sums(ig, e, ed, omega_i)
            # The root offset's centripetal acceleration, on every point of the appendage.
            offset_bias = c.T @ jnp.cross(omega, jnp.cross(omega, offset))
            local_forces = local_forces - local_matrix[:, :3] @ offset_bias
            # The tidal force at the points rho = offset + C ((d + x - s) a1 + Phi eta).
            g_eta = b.point_stiffening @ e
            phi = point_shapes(b)
            arm = self.radii[i] + b.point_x - 0.5 * g_eta @ e
            rho_local = phi @ e + arm[:, None] * jnp.array([[1.0, 0.0, 0.0]])
            rho = offset[None] + rho_local @ c.T
            tidal = b.point_mass[:, None] * relative_gravity(self.mu, r_body, rho)
            tidal_local = tidal @ c
            on_modes = jnp.einsum("pak,pa->k", phi, tidal_local) - tidal_local[:, 0] @ g_eta
            t = self._transform(i)
            start = 6 + sum(bb.n_modes for bb in self.beams[:i])
            tidal_forces = (
                jnp.zeros(dof)
                .at[:3]
                .set(jnp.sum(tidal, 0))
                .at[3:6]
                .set(jnp.sum(jnp.cross(rho, tidal), 0))
                .at[start : start + b.n_modes]
                .set(on_modes)
            )
            matrix = matrix + t.T @ (local_matrix + ig.polar_matrix) @ t
            inertial = inertial + (t.T @ local_forces + tidal_forces)
            if self.actuated[i]:
                tip = point_kinematics(
                    self.radii[i],
                    self.lengths[i][None],
                    b.tip_shape[None],
                    b.tip_stiffening[None],
                    e,
                    ed,
                    omega_i,
                )
                force = next(forces_at) @ tip_normals(b.tip_slope @ e)
                active = active + t.T @ (tip.partial[0].T @ force)
        return matrix, inertial + active

    def accelerations(self, r_body, omega, eta, eta_dot, torque, tip_force):
        """`(a_A - g(A*), domega/dt, d2eta/dt2)` from Kane's equations, the first two in
        hub axes (m/s^2, rad/s^2), for A* at `r_body` (m, hub axes), hub rate `omega`
        (rad/s), modal state `eta`, `eta_dot`, hub torque `torque` (N m, hub axes) and
        tip forces `tip_force` `(2 actuated,)` (N)."""
        matrix, forces = self.mass_matrix_and_forces(r_body, omega, eta, eta_dot, torque, tip_force)
        z = spd_solve(matrix, forces)
        return z[:3], z[3:6], z[6:]

    def _rigid_points(self) -> tuple[Float[Array, " points"], Float[Array, "points 3"]]:
        """Every appendage's mass points undeformed: masses (kg) and positions from A* (m,
        hub axes)."""
        masses = jnp.concatenate([b.point_mass for b in self.beams])
        rho = jnp.concatenate(
            [
                self.mounts[i][None] + b.point_x[:, None] * self.frames[i][:, 0][None]
                for i, b in enumerate(self.beams)
            ]
        )
        return masses, rho

    def rigid_accelerations(self, r_body, omega, torque):
        """`(a_A - g(A*), domega/dt)` of the spacecraft flown rigid (eta = 0), hub axes."""
        masses, rho = self._rigid_points()
        return rigid_body_accelerations(
            self.mu,
            self.hub_mass,
            self.hub_inertia,
            self.hub_mass + self.structural_mass,
            masses,
            rho,
            r_body,
            omega,
            torque,
        )

    def energy_and_momentum(self, r_a, v_a, rotation, omega, eta, eta_dot):
        """`(energy J, angular momentum (3,) kg m^2/s about the Earth's centre, inertial
        axes)` of one state: A* at `r_a` with velocity `v_a` (inertial, m and m/s),
        `rotation` C_NB (hub to inertial axes)."""
        u_a = rotation.T @ v_a
        r_hub = rotation.T @ r_a
        big_r = jnp.sqrt(r_a @ r_a)
        e = r_hub / big_r
        kinetic = 0.5 * (self.hub_mass * v_a @ v_a + omega @ (self.hub_inertia * omega))
        gravity = -self.mu * self.hub_mass / big_r - 0.5 * self.mu / big_r**3 * (
            jnp.sum(self.hub_inertia) - 3 * e @ (self.hub_inertia * e)
        )
        momentum = self.hub_mass * jnp.cross(r_hub, u_a) + self.hub_inertia * omega
        elastic = 0.5 * jnp.sum((self.modal_frequencies * eta) ** 2)
        for i, (b, e_i, ed_i) in enumerate(
            zip(self.beams, self.split(eta), self.split(eta_dot), strict=True)
        ):
            kin = self.local_kinematics(i, e_i, ed_i, omega)
            c = self.frames[i]
            rho = self._root_offset(i)[None] + kin.rho @ c.T
            velocity = u_a[None] + jnp.cross(jnp.broadcast_to(omega, rho.shape), rho)
            velocity = velocity + kin.rho_dot @ c.T
            position = r_hub[None] + rho
            m = b.point_mass
            kinetic = kinetic + 0.5 * jnp.sum(m * jnp.sum(velocity**2, -1))
            gravity = gravity - self.mu * jnp.sum(m / jnp.linalg.norm(position, axis=-1))
            momentum = momentum + jnp.sum(m[:, None] * jnp.cross(position, velocity), 0)
        return kinetic + elastic + gravity, rotation @ momentum
