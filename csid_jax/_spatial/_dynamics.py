"""Equations of motion of the hub + flexible beam in 3-D (Kane's method, paper Sec. II).

A beam point at undeformed distance x from the root is, in hub axes (a1, a2, a3),

    rho(x) = (r_h + x + u(x) - s(x), v(x), w(x)),   v = Psi_v(x) . eta,   w = Psi_w(x) . eta,

with the foreshortening s(x) = 1/2 int_0^x (v'^2 + w'^2) dx = 1/2 eta^T G(x) eta of both
transverse deflections (geometric stiffening: it stiffens flapwise bending under spin
and softens lagwise bending) and the axial stretch u = Psi_u(x) . eta (zero unless axial
modes are kept). eta holds the in-plane bending modes (deflection v along a2, the planar
model's), the out-of-plane ones (w along a3), then the optional axial modes (u) and
torsion modes (twist theta_x = Psi_theta(x) . eta about a1).

A torsion mode moves no mass point (the section's centroid stays on the axis); it turns
the sections, whose polar rotary inertia J_p (rho I_p per length) spins at
omega_s = omega . a1 + Psi_theta . deta: kinetic energy 1/2 sum_k J_p,k omega_s,k^2,
angular momentum J_p omega_s a1 (Euler-Bernoulli and St Venant: the sections' transverse
rotary inertia is left out, as in bending, and the twist axis is a1, not the bent
tangent).

Kane's equations are formed with the generalized speeds (u_A, omega, deta): u_A the
inertial velocity of the hub centre A* and omega the hub's inertial angular velocity,
both in hub axes. As in the planar model, the translational unknown is the hub's
acceleration relative to its own free fall, a_A - g(A*), so only the tidal difference
g(p) - g(A*) of the beam's points enters the linear solve; it is the exact inverse-square
field summed over the beam's mass points (`relative_gravity`). The point sums run over
the same Gauss points that integrate the consistent mass exactly (the cubic bending
shapes' and the linear axial and torsion shapes'); the mass matrix and the velocity-
dependent forces come from the beam's modal integrals (`_integrals.py`), the point sums
staying as their reference (`SpatialSpacecraft.point_terms`).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
from jaxtyping import Array, Float

from .._shared import PointKinematics, relative_gravity
from .._structure._fea import BeamModel
from ._integrals import SpatialIntegrals, beam_sums, point_shapes, polar_mass_matrix
from ._rotation import skew


@jax.custom_jvp
def spd_solve(matrix: Float[Array, "n n"], rhs: Float[Array, " n"]) -> Float[Array, " n"]:
    """M^-1 b for Kane's symmetric positive definite mass matrix M, by Cholesky.

    The derivative reuses the factor, dx = M^-1 (db - dM x): a tangent (and, transposed,
    a cotangent: b_bar = M^-1 x_bar, M_bar = -b_bar x^T) costs two triangular solves,
    where JAX's own rule differentiates the factorisation itself (docs/performance.md,
    "The 3-D sensitivities"). The planar model's `block_spd_solve` has the same rule.
    """
    return jsl.cho_solve(jsl.cho_factor(matrix), rhs)


@spd_solve.defjvp
def _spd_solve_jvp(primals, tangents):
    matrix, rhs = primals
    d_matrix, d_rhs = tangents
    factor = jsl.cho_factor(matrix)
    x = jsl.cho_solve(factor, rhs)
    return x, jsl.cho_solve(factor, d_rhs - d_matrix @ x)


class SpatialBeam(eqx.Module):
    """The modal beam with bending in both planes: the in-plane family (v along a2) and
    the out-of-plane family (w along a3), then optionally axial (u along a1) and torsion
    (theta_x about a1) families; one modal vector eta `(modes,)` in that order.

    - `omega`: natural frequencies, rad/s, `(modes,)`.
    - `point_mass` (kg), `point_x` (m): the Gauss points, `(points,)`.
    - `point_shape`: `(points, 2, modes)`: (Psi_v, Psi_w) at each point, kg^(-1/2).
    - `point_stiffening`: G(x) `(points, modes, modes)`, block diagonal (bending blocks
      only), 1/(m kg).
    - `tip_shape` `(2, modes)`: (v, w) of each mode at the tip; `tip_slope` `(2, modes)`:
      (dv/dx, dw/dx) there; `tip_stiffening` G(L).
    - `point_axial` `(points, modes)`: Psi_u at each point, kg^(-1/2); `tip_axial`
      `(modes,)`: u(L). Zero outside the axial family.
    - `point_polar` `(points,)`: the sections' polar rotary inertia lumped at each point
      (rho I_p times the Gauss weight), kg m^2; `point_twist` `(points, modes)`:
      Psi_theta, rad kg^(-1/2) m^(-1) (mass-normalised on J_p). Zero outside the torsion
      family.
    - `mass`: beam mass, kg. Static: `n_in_plane` (modes of the in-plane family),
      `n_axial`, `n_torsion` (of the axial and torsion families, 0 by default: then the
      axial and torsion data are not used), `polar` (whether the sections' polar inertia
      is in the dynamics: with torsion modes, and in their rigid reference).
    """

    omega: Float[Array, " modes"]
    point_mass: Float[Array, " points"]
    point_x: Float[Array, " points"]
    point_shape: Float[Array, "points 2 modes"]
    point_stiffening: Float[Array, "points modes modes"]
    tip_shape: Float[Array, "2 modes"]
    tip_slope: Float[Array, "2 modes"]
    tip_stiffening: Float[Array, "modes modes"]
    mass: Float[Array, ""]
    point_axial: Float[Array, "points modes"]
    tip_axial: Float[Array, " modes"]
    point_polar: Float[Array, " points"]
    point_twist: Float[Array, "points modes"]
    n_in_plane: int = eqx.field(static=True)
    n_axial: int = eqx.field(static=True, default=0)
    n_torsion: int = eqx.field(static=True, default=0)
    polar: bool = eqx.field(static=True, default=False)

    @property
    def n_modes(self) -> int:
        return self.omega.shape[0]

    def mode_names(self) -> tuple[str, ...]:
        """Each mode's family and number, in eta's order: "in-plane 1", ...,
        "out-of-plane 1", ..., "axial 1", ..., "torsion 1", ..."""
        n_out = self.n_modes - self.n_in_plane - self.n_axial - self.n_torsion
        counts = (
            ("in-plane", self.n_in_plane),
            ("out-of-plane", n_out),
            ("axial", self.n_axial),
            ("torsion", self.n_torsion),
        )
        return tuple(f"{family} {k + 1}" for family, n in counts for k in range(n))

    def rigid(self) -> SpatialBeam:
        """The same beam without its modes: the rigid reference's (it keeps the sections'
        polar inertia where the beam has it)."""
        return SpatialBeam(
            omega=self.omega[:0],
            point_mass=self.point_mass,
            point_x=self.point_x,
            point_shape=self.point_shape[..., :0],
            point_stiffening=self.point_stiffening[:, :0, :0],
            tip_shape=self.tip_shape[:, :0],
            tip_slope=self.tip_slope[:, :0],
            tip_stiffening=self.tip_stiffening[:0, :0],
            mass=self.mass,
            point_axial=self.point_axial[:, :0],
            tip_axial=self.tip_axial[:0],
            point_polar=self.point_polar,
            point_twist=self.point_twist[:, :0],
            n_in_plane=0,
            polar=self.polar,
        )


def _block_diagonal(a, b):
    """[[a, 0], [0, b]] over the last two axes."""
    za = jnp.zeros(a.shape[:-1] + (b.shape[-1],))
    zb = jnp.zeros(b.shape[:-1] + (a.shape[-1],))
    return jnp.concatenate([jnp.concatenate([a, za], -1), jnp.concatenate([zb, b], -1)], -2)


class AxialTorsionModes(eqx.Module):
    """The axial and torsion families at a beam's Gauss points, for `spatial_beam`:
    `omega_axial` `(na,)`, `point_axial` `(points, na)`, `tip_axial` `(na,)`;
    `omega_torsion` `(nt,)`, `point_twist` `(points, nt)`; `point_polar` `(points,)` kg m^2
    (see [`csid_jax.SpatialBeam`][])."""

    omega_axial: Float[Array, " na"]
    point_axial: Float[Array, "points na"]
    tip_axial: Float[Array, " na"]
    omega_torsion: Float[Array, " nt"]
    point_twist: Float[Array, "points nt"]
    point_polar: Float[Array, " points"]


def spatial_beam(
    in_plane: BeamModel, out_of_plane: BeamModel, extra: AxialTorsionModes | None = None
) -> SpatialBeam:
    """The [`SpatialBeam`][csid_jax.SpatialBeam] of two bending families of one beam
    (the same mesh and Gauss points), each a [`csid_jax.BeamModel`][], and optionally its
    axial and torsion families (`extra`, at the same Gauss points)."""
    nv, nw = in_plane.omega.shape[0], out_of_plane.omega.shape[0]
    points = in_plane.point_shape.shape[0]
    if extra is not None and extra.omega_axial.shape[0] + extra.omega_torsion.shape[0] > 0:
        return _with_axial_torsion(spatial_beam(in_plane, out_of_plane), extra)
    shape_v = jnp.concatenate(
        [in_plane.point_shape, jnp.zeros((in_plane.point_shape.shape[0], nw))], -1
    )
    shape_w = jnp.concatenate(
        [jnp.zeros((out_of_plane.point_shape.shape[0], nv)), out_of_plane.point_shape], -1
    )

    def pad(v, w):
        return jnp.stack([jnp.concatenate([v, jnp.zeros(nw)]), jnp.concatenate([jnp.zeros(nv), w])])

    return SpatialBeam(
        omega=jnp.concatenate([in_plane.omega, out_of_plane.omega]),
        point_mass=in_plane.point_mass,
        point_x=in_plane.point_x,
        point_shape=jnp.stack([shape_v, shape_w], 1),
        point_stiffening=_block_diagonal(in_plane.point_stiffening, out_of_plane.point_stiffening),
        tip_shape=pad(in_plane.tip_shape, out_of_plane.tip_shape),
        tip_slope=pad(in_plane.tip_slope, out_of_plane.tip_slope),
        tip_stiffening=_block_diagonal(in_plane.tip_stiffening, out_of_plane.tip_stiffening),
        mass=in_plane.mass,
        point_axial=jnp.zeros((points, nv + nw)),
        tip_axial=jnp.zeros(nv + nw),
        point_polar=jnp.zeros(points),
        point_twist=jnp.zeros((points, nv + nw)),
        n_in_plane=nv,
    )


def _with_axial_torsion(bending: SpatialBeam, extra: AxialTorsionModes) -> SpatialBeam:
    """`bending` (the two bending families) with the axial and torsion modes appended."""
    nb = bending.n_modes
    na, nt = extra.omega_axial.shape[0], extra.omega_torsion.shape[0]
    n = nb + na + nt
    points = bending.point_mass.shape[0]

    def widen(a, axis=-1):  # zero columns for the new modes, along `axis`
        pad = [(0, 0)] * a.ndim
        pad[axis] = (0, na + nt)
        return jnp.pad(a, pad)

    axial = jnp.zeros((points, n)).at[:, nb : nb + na].set(extra.point_axial)
    twist = jnp.zeros((points, n)).at[:, nb + na :].set(extra.point_twist)
    return SpatialBeam(
        omega=jnp.concatenate([bending.omega, extra.omega_axial, extra.omega_torsion]),
        point_mass=bending.point_mass,
        point_x=bending.point_x,
        point_shape=widen(bending.point_shape),
        point_stiffening=widen(widen(bending.point_stiffening), -2),
        tip_shape=widen(bending.tip_shape),
        tip_slope=widen(bending.tip_slope),
        tip_stiffening=widen(widen(bending.tip_stiffening), -2),
        mass=bending.mass,
        point_axial=axial,
        tip_axial=jnp.zeros(n).at[nb : nb + na].set(extra.tip_axial),
        point_polar=extra.point_polar if nt > 0 else jnp.zeros(points),
        point_twist=twist,
        n_in_plane=bending.n_in_plane,
        n_axial=na,
        n_torsion=nt,
        polar=nt > 0,
    )


def point_kinematics(
    hub_radius, x, shape, stiffening, eta, eta_dot, omega, axial=None
) -> PointKinematics:
    """Kinematics of points at root distances `x` `(points,)` (m) with mode shapes `shape`
    `(points, 2, modes)`, stiffening G `(points, modes, modes)` and, where given, axial
    shapes Psi_u `axial` `(points, modes)`; see the module doc."""
    g_eta = stiffening @ eta  # (points, modes)
    s = 0.5 * g_eta @ eta
    lateral = shape @ eta  # (points, 2): v, w
    if axial is None:  # the bending-only model, op for op
        rho = jnp.concatenate([(hub_radius + x - s)[:, None], lateral], -1)
        jac = jnp.concatenate([-g_eta[:, None, :], shape], 1)  # d rho / d eta, (points, 3, modes)
    else:
        rho = jnp.concatenate([(hub_radius + x + axial @ eta - s)[:, None], lateral], -1)
        jac = jnp.concatenate([(axial - g_eta)[:, None, :], shape], 1)
    rho_dot = jac @ eta_dot
    n = x.shape[0]
    eye = jnp.broadcast_to(jnp.eye(3), (n, 3, 3))
    partial = jnp.concatenate([eye, -skew(rho), jac], -1)
    quad = jnp.einsum("pmn,m,n->p", stiffening, eta_dot, eta_dot)
    omega_b = jnp.broadcast_to(omega, rho.shape)
    bias = (
        jnp.cross(omega_b, jnp.cross(omega_b, rho))
        + 2 * jnp.cross(omega_b, rho_dot)
        - quad[:, None] * jnp.array([[1.0, 0.0, 0.0]])
    )
    return PointKinematics(rho=rho, rho_dot=rho_dot, partial=partial, bias=bias)


def tip_normals(tip_slope: Float[Array, " 2"]) -> Float[Array, "2 3"]:
    """The deformed tip section's transverse axes (n2, n3) in hub axes, for tip slopes
    (dv/dx, dw/dx): the section rotated by theta_y = -dw/dx about a2, then by
    theta_z = dv/dx about a3. With w = 0 this is the planar model's normal."""
    tz, ty = tip_slope[0], -tip_slope[1]
    n2 = jnp.stack([-jnp.sin(tz), jnp.cos(tz), jnp.zeros(())])
    n3 = jnp.stack([jnp.cos(tz) * jnp.sin(ty), jnp.sin(tz) * jnp.sin(ty), jnp.cos(ty)])
    return jnp.stack([n2, n3])


def rigid_body_accelerations(
    mu,
    hub_mass,
    hub_inertia,
    total_mass,
    point_mass,
    rho,
    r_body,
    omega,
    torque,
    extra_inertia=None,
    extra_moment=None,
) -> tuple[Float[Array, " 3"], Float[Array, " 3"]]:
    """`(a_A - g(A*), domega/dt)` (hub axes) of a rigid hub (mass `hub_mass` kg, principal
    inertias `hub_inertia` `(3,)` kg m^2 about A*) carrying rigid mass points `point_mass`
    `(points,)` at `rho` `(points, 3)` m from A*: Kane's equations with the points' sums in
    closed form, their first moment S and inertia I_b about A* (sum m rho x (w x (w x
    rho)) = w x I_b w), the tidal force summed exactly over the points. `total_mass` is
    the hub's and the points', kg; `extra_inertia` `(3, 3)` and `extra_moment` `(3,)`
    (the 3-D beam's sections' polar inertia and its gravity-gradient torque) are added
    where given."""
    m = point_mass
    first = m @ rho
    second = jnp.einsum("p,pa,pb->ab", m, rho, rho)
    inertia_beam = jnp.trace(second) * jnp.eye(3) - second
    tidal = relative_gravity(mu, r_body, rho)
    big_r = jnp.sqrt(r_body @ r_body)
    e = r_body / big_r
    if extra_inertia is not None:
        inertia_beam = inertia_beam + extra_inertia
    force = m @ tidal - jnp.cross(omega, jnp.cross(omega, first))
    moment = (
        torque
        + jnp.sum(m[:, None] * jnp.cross(rho, tidal), 0)
        - jnp.cross(omega, hub_inertia * omega + inertia_beam @ omega)
        + 3 * mu / big_r**3 * jnp.cross(e, hub_inertia * e)
    )
    if extra_moment is not None:
        moment = moment + extra_moment
    coupling = skew(first)
    mass_matrix = jnp.block(
        [
            [total_mass * jnp.eye(3), -coupling],
            [coupling, jnp.diag(hub_inertia) + inertia_beam],
        ]
    )
    z = spd_solve(mass_matrix, jnp.concatenate([force, moment]))
    return z[:3], z[3:]


class SpatialSpacecraft(eqx.Module):
    """The hub + two-plane bending beam in 3-D: masses, stiffness and gravity.

    The hub is a rigid body of mass `hub_mass` (kg) and principal inertias `hub_inertia`
    `(3,)` (kg m^2) about A*, along (a1, a2, a3); the beam root is at `hub_radius` (m)
    along a1. `accelerations` returns the speeds' rates for a given hub torque and tip
    force; the closed loop is [`csid_jax.SpatialClosedLoop`][]. `integrals`: the beam's
    [`csid_jax.SpatialIntegrals`][] (`csid_jax.spatial_spacecraft` computes them), or
    None to sum Kane's terms over the mass points at every call (the reference).
    """

    beam: SpatialBeam
    mu: Float[Array, ""]
    hub_mass: Float[Array, ""]
    hub_inertia: Float[Array, " 3"]
    hub_radius: Float[Array, ""]
    beam_length: Float[Array, ""]
    integrals: SpatialIntegrals | None = None

    @property
    def n_modes(self) -> int:
        """Modes of the modal vector eta (every family)."""
        return self.beam.n_modes

    @property
    def modal_frequencies(self) -> Float[Array, " modes"]:
        """The natural frequencies of eta's modes, rad/s `(modes,)`."""
        return self.beam.omega

    def mode_names(self) -> tuple[str, ...]:
        """Each of eta's modes by family and number ([`csid_jax.SpatialBeam.mode_names`][])."""
        return self.beam.mode_names()

    @property
    def structural_mass(self) -> Float[Array, ""]:
        """The beam's mass, kg."""
        return self.beam.mass

    @property
    def tip_sensor(self) -> Float[Array, "2 modes"]:
        """The tip's (v(L), w(L)) per unit of each mode `(2, modes)`: what the tip
        feedback measures."""
        return self.beam.tip_shape

    def tip_deflection(self, eta: Float[Array, "... modes"]) -> Float[Array, "... 2"]:
        """(v(L), w(L)) of modal states `eta` `(..., modes)`, m."""
        return eta @ self.beam.tip_shape.T

    def kinematics(self, eta, eta_dot, omega) -> PointKinematics:
        """[`PointKinematics`][csid_jax.PointKinematics] of the beam's mass points."""
        b = self.beam
        axial = b.point_axial if b.n_axial else None
        return point_kinematics(
            self.hub_radius,
            b.point_x,
            b.point_shape,
            b.point_stiffening,
            eta,
            eta_dot,
            omega,
            axial,
        )

    def tip(self, eta, eta_dot, omega) -> PointKinematics:
        """[`PointKinematics`][csid_jax.PointKinematics] of the tip (one point)."""
        b = self.beam
        axial = b.tip_axial[None] if b.n_axial else None
        return point_kinematics(
            self.hub_radius,
            self.beam_length[None],
            b.tip_shape[None],
            b.tip_stiffening[None],
            eta,
            eta_dot,
            omega,
            axial,
        )

    def section_spin(self, omega, eta_dot) -> Float[Array, " points"]:
        """omega_s = omega . a1 + Psi_theta . deta `(points,)`, rad/s: the sections'
        inertial angular velocity about the beam axis (zero-size data without torsion)."""
        return omega[0] + self.beam.point_twist @ eta_dot

    def _polar_gravity_gradient(self, r_body) -> Float[Array, " 3"]:
        """The gravity-gradient torque on the sections' polar inertia, hub axes:
        3 mu / R^3 e x (I_p e), I_p = (sum J_p) a1 a1^T."""
        big_r = jnp.sqrt(r_body @ r_body)
        e = r_body / big_r
        a1 = jnp.array([1.0, 0.0, 0.0])
        return 3 * self.mu / big_r**3 * jnp.sum(self.beam.point_polar) * e[0] * jnp.cross(e, a1)

    def _polar_twist(self) -> Float[Array, " modes"]:
        """sum J_p Psi_theta, kg^(1/2): the torsion modes' share of the sections' spin."""
        if self.integrals is not None:
            return self.integrals.polar_twist
        return self.beam.point_polar @ self.beam.point_twist

    def beam_terms(
        self,
        r_body: Float[Array, " 3"],
        omega: Float[Array, " 3"],
        eta: Float[Array, " modes"],
        eta_dot: Float[Array, " modes"],
    ) -> tuple[Float[Array, "dof dof"], Float[Array, " dof"]]:
        """The beam's share of Kane's equations in the speeds (u_A, omega, deta), dof =
        6 + modes: its mass matrix (the sections' polar inertia included) and its
        generalized velocity-dependent and tidal forces, -sum m P^T (bias - (g(p) - g(A*))).

        From the modal integrals where the spacecraft has them (`integrals`), else summed
        over the mass points (`point_terms`, the reference); the tidal force is the exact
        inverse-square field at the points either way."""
        if self.integrals is None:
            return self.point_terms(r_body, omega, eta, eta_dot)
        b = self.beam
        ig = self.integrals
        matrix, inertial = beam_sums(ig, eta, eta_dot, omega)
        # The tidal force at the points, rho_p = (a_p - s_p) a1 + Phi_p eta, projected on
        # the partial velocities (I, -[rho]x, Phi - a1 (G eta)^T).
        m = b.point_mass
        g_eta = b.point_stiffening @ eta
        phi = point_shapes(b)
        arm = self.hub_radius + b.point_x - 0.5 * g_eta @ eta
        rho = phi @ eta + arm[:, None] * jnp.array([[1.0, 0.0, 0.0]])
        tidal = m[:, None] * relative_gravity(self.mu, r_body, rho)
        on_modes = jnp.einsum("pak,pa->k", phi, tidal) - tidal[:, 0] @ g_eta
        forces = jnp.concatenate([jnp.sum(tidal, 0), jnp.sum(jnp.cross(rho, tidal), 0), on_modes])
        return matrix + ig.polar_matrix, inertial + forces

    def point_terms(self, r_body, omega, eta, eta_dot):
        """`beam_terms` summed over the beam's mass points at every call: the reference
        the modal integrals are tested against."""
        b = self.beam
        kin = self.kinematics(eta, eta_dot, omega)
        tidal = relative_gravity(self.mu, r_body, kin.rho)
        m = b.point_mass
        matrix = jnp.einsum("p,pai,paj->ij", m, kin.partial, kin.partial)
        forces = -jnp.einsum("p,pai,pa->i", m, kin.partial, kin.bias - tidal)
        if b.polar:
            # The sections' polar inertia: the partial angular velocity about a1 of
            # (omega, deta) is c_k = (0 0 0, 1 0 0, Psi_theta,k); d/dt of J_p omega_s a1
            # projected on c_k leaves this mass term (and the gyroscopic one, in
            # `accelerations`).
            matrix = matrix + polar_mass_matrix(b)
        return matrix, forces

    def accelerations(
        self,
        r_body: Float[Array, " 3"],
        omega: Float[Array, " 3"],
        eta: Float[Array, " modes"],
        eta_dot: Float[Array, " modes"],
        torque: Float[Array, " 3"],
        tip_force: Float[Array, " 2"],
    ) -> tuple[Float[Array, " 3"], Float[Array, " 3"], Float[Array, " modes"]]:
        """`(a_A - g(A*), domega/dt, d2eta/dt2)` from Kane's equations, the first two in
        hub axes (m/s^2, rad/s^2).

        **Arguments:** `r_body`: A*'s position from the Earth's centre in hub axes, m;
        `omega`: hub angular velocity in hub axes, rad/s; `eta`, `eta_dot`: modal state;
        `torque`: hub torque in hub axes, N m; `tip_force`: (F2, F3), N, along the
        deformed tip section's transverse axes (`tip_normals`).
        """
        b = self.beam
        nu = b.n_modes
        beam_matrix, beam_forces = self.beam_terms(r_body, omega, eta, eta_dot)
        hub = (
            jnp.zeros((6 + nu, 6 + nu))
            .at[:3, :3]
            .set(self.hub_mass * jnp.eye(3))
            .at[3:6, 3:6]
            .set(jnp.diag(self.hub_inertia))
        )
        mass_matrix = hub + beam_matrix
        # The hub's own gravity-gradient torque, 3 mu / R^3 e x (I e).
        big_r = jnp.sqrt(r_body @ r_body)
        e = r_body / big_r
        hub_torque = (
            torque
            - jnp.cross(omega, self.hub_inertia * omega)
            + 3 * self.mu / big_r**3 * jnp.cross(e, self.hub_inertia * e)
        )
        tip = self.tip(eta, eta_dot, omega)
        force = tip_force @ tip_normals(b.tip_slope @ eta)
        inertial = beam_forces
        if b.polar:
            # The sections' spin J_p omega_s a1: on the omega rows, the gyroscopic
            # J_p omega_s (omega x a1) (its mass term is in `beam_terms`).
            spin = jnp.sum(b.point_polar) * omega[0] + self._polar_twist() @ eta_dot
            gyro = spin * jnp.cross(omega, jnp.array([1.0, 0.0, 0.0]))
            inertial = inertial - jnp.concatenate([jnp.zeros(3), gyro, jnp.zeros(nu)])
            hub_torque = hub_torque + self._polar_gravity_gradient(r_body)
        active = (
            jnp.concatenate([jnp.zeros(3), hub_torque, -(b.omega**2) * eta])
            + tip.partial[0].T @ force
        )
        z = spd_solve(mass_matrix, inertial + active)
        return z[:3], z[3:6], z[6:]

    def rigid_accelerations(
        self, r_body: Float[Array, " 3"], omega: Float[Array, " 3"], torque: Float[Array, " 3"]
    ) -> tuple[Float[Array, " 3"], Float[Array, " 3"]]:
        """`(a_A - g(A*), domega/dt)` of the same spacecraft flown rigid (eta = 0), in hub
        axes (`rigid_body_accelerations` of the beam's points on the a1 axis)."""
        b = self.beam
        rho = jnp.stack(
            [self.hub_radius + b.point_x, jnp.zeros_like(b.point_x), jnp.zeros_like(b.point_x)], -1
        )
        polar_inertia = polar_moment = None
        if b.polar:  # the sections' polar inertia, a rigid J_p a1 a1^T
            polar_inertia = jnp.sum(b.point_polar) * jnp.diag(jnp.array([1.0, 0.0, 0.0]))
            polar_moment = self._polar_gravity_gradient(r_body)
        return rigid_body_accelerations(
            self.mu,
            self.hub_mass,
            self.hub_inertia,
            self.hub_mass + b.mass,
            b.point_mass,
            rho,
            r_body,
            omega,
            torque,
            polar_inertia,
            polar_moment,
        )

    def energy_and_momentum(self, r_a, v_a, rotation, omega, eta, eta_dot):
        """`(energy J, angular momentum (3,) kg m^2/s about the Earth's centre, inertial
        axes)` of one state: A* at `r_a` with velocity `v_a` (inertial, m and m/s),
        `rotation` C_NB (hub to inertial axes)."""
        b = self.beam
        kin = self.kinematics(eta, eta_dot, omega)
        u_a = rotation.T @ v_a
        v_points = (
            u_a[None] + jnp.cross(jnp.broadcast_to(omega, kin.rho.shape), kin.rho) + kin.rho_dot
        )
        p_points = (rotation.T @ r_a)[None] + kin.rho  # body axes
        kinetic = 0.5 * (
            self.hub_mass * v_a @ v_a
            + omega @ (self.hub_inertia * omega)
            + jnp.sum(b.point_mass * jnp.sum(v_points**2, -1))
        )
        elastic = 0.5 * jnp.sum((b.omega * eta) ** 2)
        big_r = jnp.sqrt(r_a @ r_a)
        gravity = -self.mu * (
            self.hub_mass / big_r + jnp.sum(b.point_mass / jnp.linalg.norm(p_points, axis=-1))
        )
        # The hub's own gravity-gradient potential, -mu/(2 R^3) (tr I - 3 e.I e).
        e = rotation.T @ r_a / big_r
        gravity = gravity - 0.5 * self.mu / big_r**3 * (
            jnp.sum(self.hub_inertia) - 3 * e @ (self.hub_inertia * e)
        )
        momentum_body = (
            self.hub_mass * jnp.cross(rotation.T @ r_a, u_a)
            + self.hub_inertia * omega
            + jnp.sum(b.point_mass[:, None] * jnp.cross(p_points, v_points), 0)
        )
        if b.polar:  # the sections' spin about a1 and its gravity-gradient potential
            spin = self.section_spin(omega, eta_dot)
            polar = b.point_polar
            j_p = jnp.sum(polar)
            kinetic = kinetic + 0.5 * jnp.sum(polar * spin**2)
            gravity = gravity - 0.5 * self.mu / big_r**3 * (j_p - 3 * j_p * e[0] ** 2)
            momentum_body = momentum_body + (polar @ spin) * jnp.array([1.0, 0.0, 0.0])
        return kinetic + elastic + gravity, rotation @ momentum_body
