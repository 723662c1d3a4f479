"""The controlled 3-D system: its state, orbital frame, reference slew, feedback, and the
vector field `spatial_closed_loop`.

Translation is integrated relative to the initial circular orbit r_c(t) (exact free
fall), as delta = r_A - r_c: a few metres, kept to ~1e-9 m, where r_A itself is 7e6 m.
Attitude is the unit quaternion q_NB of the hub in inertial axes N; the attitude the
control and J see is relative to each body's own orbital frame E (radial e_r = r/|r|,
orbit normal e_n = the initial orbit normal N3 made normal to e_r, e_t = e_n x e_r),
which is the planar model's local vertical when the motion is planar.
"""

from __future__ import annotations

from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._model import AbstractClosedLoop, AbstractStateLayout, StateGroup
from .._saturation import ActuatorLimits
from .._shared import reference_torque, relative_gravity
from .._structure._fea import beam_model
from .._structure._frame import FrameBeam, frame_modes
from ._dynamics import AxialTorsionModes, SpatialSpacecraft, spatial_beam
from ._integrals import spatial_integrals
from ._rotation import (
    quat_conjugate,
    quat_from_euler321,
    quat_multiply,
    rotation_matrix,
    rotation_vector,
)
from ._scenario import SpatialScenario

# Pulls |q| back to 1 at this rate (1/s): the exact solution keeps |q| = 1, so the term
# only damps the integrator's drift, far slower than any step (docs/model.md).
QUATERNION_NORM_RATE = 0.1


class SpatialStateLayout(AbstractStateLayout):
    """Where each quantity lives in the flat 3-D state:

    `[delta (3), q (4), eta (nu), ddelta (3), omega (3), deta (nu)]` of the flexible
    spacecraft (delta = r_A - r_c inertial, m; q = q_NB; omega in hub axes; eta = [in-plane,
    out-of-plane, axial, torsion] modes), then
    `[delta, q, ddelta, omega]` (13) of its rigid reference, then the running integrals
    `[Q, R, S]` of J (unweighted).
    """

    n_modes: int = eqx.field(static=True)

    @property
    def n_flexible(self) -> int:
        return 2 * self.n_modes + 13

    @property
    def reference(self) -> slice:
        return slice(self.n_flexible, self.n_flexible + 13)

    @property
    def costs(self) -> slice:
        """The running integrals `[Q, R, S]`."""
        return slice(self.n_flexible + 13, self.n_flexible + 16)

    @property
    def size(self) -> int:
        return self.n_flexible + 16

    def split(self, y):
        """`(flexible, reference, costs)`: flexible = (delta, q, eta, ddelta, omega, deta),
        reference = (delta, q, ddelta, omega)."""
        nu = self.n_modes
        cuts = [3, 7, 7 + nu, 10 + nu, 13 + nu]
        flexible = jnp.split(y[: self.n_flexible], cuts)
        reference = jnp.split(y[self.reference], [3, 7, 10])
        return tuple(flexible), tuple(reference), y[self.costs]

    def join(self, flexible, reference, costs):
        return jnp.concatenate([*flexible, *reference, costs])


def circular_orbit(mu, radius, t):
    """`(r_c, v_c)` `(3,)` of the circular orbit in the N1-N2 plane through r_c(0) = R0 N1."""
    n = jnp.sqrt(mu / radius**3)
    c, s = jnp.cos(n * t), jnp.sin(n * t)
    return radius * jnp.stack([c, s, 0.0 * c]), radius * n * jnp.stack([-s, c, 0.0 * c])


def orbital_frame(r: Float[Array, " 3"]) -> Float[Array, "3 3"]:
    """C_NE `(3, 3)`: the columns e_r, e_t, e_n of the orbital frame at position r."""
    e_r = r / jnp.sqrt(r @ r)
    normal = jnp.array([0.0, 0.0, 1.0]) - e_r[2] * e_r
    e_n = normal / jnp.sqrt(normal @ normal)
    return jnp.stack([e_r, jnp.cross(e_n, e_r), e_n], 1)


def orbital_frame_rate(r, v) -> tuple[Float[Array, "3 3"], Float[Array, " 3"]]:
    """`(C_NE, omega_E)`: the orbital frame and its inertial angular velocity (N axes,
    rad/s) for position r and velocity v, differentiated exactly (jvp)."""
    frame, rate = jax.jvp(orbital_frame, (r,), (v,))
    spin = rate @ frame.T
    return frame, jnp.stack([spin[2, 1], spin[0, 2], spin[1, 0]])


def _quat_of_near_identity(c):
    """The unit quaternion of a rotation matrix within ~90 deg of the identity."""
    w = 0.5 * jnp.sqrt(1.0 + jnp.trace(c))
    v = jnp.stack([c[2, 1] - c[1, 2], c[0, 2] - c[2, 0], c[1, 0] - c[0, 1]]) / (4 * w)
    return jnp.concatenate([w[None], v])


def quaternion_rate(q, omega):
    """dq/dt = 1/2 q * (0, omega) + k (1 - |q|^2) q (k = `QUATERNION_NORM_RATE`)."""
    pure = jnp.concatenate([jnp.zeros(1), omega])
    return 0.5 * quat_multiply(q, pure) + QUATERNION_NORM_RATE * (1 - q @ q) * q


def rigid_inertia_tensor(
    hub_inertia, hub_mass, hub_radius, point_mass, point_x
) -> Float[Array, "3 3"]:
    """Inertia tensor `(3, 3)` (kg m^2, hub axes) of the undeformed spacecraft about its
    mass centre: the hub's principal inertias plus the beam's points on the a1 axis."""
    arm = hub_radius + point_x
    mass = hub_mass + jnp.sum(point_mass)
    first = jnp.sum(point_mass * arm)
    second = jnp.sum(point_mass * arm**2)
    transverse = second - first**2 / mass  # about a2 and a3 through the mass centre
    return jnp.diag(hub_inertia + jnp.stack([0.0 * transverse, transverse, transverse]))


class SpatialClosedLoop(AbstractClosedLoop):
    """Vector field `(t, y, args) -> dy/dt` of the 3-D flexible spacecraft, its rigid
    reference and the integrand of J, under the reference torque (`reference_torque`)
    and output feedback:

        T = T_rb - G1 phi - G2 (omega_B/E - C omega_Bref/Eref),
        F = -G3 (v(L), w(L)) - G4 (dv(L)/dt, dw(L)/dt),

    phi the rotation vector from the reference's attitude to the spacecraft's (both
    relative to their own orbital frames), `gains` =
    [G1 (N m/rad), G2 (N m s/rad), G3 (N/m), G4 (N s/m)], the planar gains on every axis.
    With a `torque_limit` (N m, per hub axis) or `force_limit` (N, per component), T and
    F are the applied values ([`csid_jax.saturate`][] of the commanded ones, `commanded`).
    """

    flexible: SpatialSpacecraft
    rigid: SpatialSpacecraft
    gains: Float[Array, " 4"]
    slew_axis: Float[Array, " 3"]
    slew_acceleration: Float[Array, ""]
    reference_inertia: Float[Array, "3 3"]
    slew_time: Float[Array, ""]
    lever_arm: Float[Array, ""]
    orbit_radius: Float[Array, ""]
    layout: SpatialStateLayout
    control_cost: Literal["feedback", "total"] = eqx.field(static=True)
    limits: ActuatorLimits = eqx.field(default_factory=ActuatorLimits)

    def _body(self, t, delta, q, delta_dot):
        """`(C_NB, C_NE, omega_E (N axes), r_A, v_A)` of one body."""
        r_c, v_c = circular_orbit(self.flexible.mu, self.orbit_radius, t)
        r_a, v_a = r_c + delta, v_c + delta_dot
        frame, frame_rate = orbital_frame_rate(r_a, v_a)
        return rotation_matrix(q), frame, frame_rate, r_a, v_a

    def errors(self, t, y):
        """`(phi (rad), rate error (rad/s))` `(3,)` each, hub axes: the attitude and
        rate of the spacecraft relative to its reference, each relative to its own
        orbital frame."""
        (delta, q, _, delta_dot, omega, _), (d_ref, q_ref, dd_ref, w_ref), _ = self.layout.split(y)
        c_nb, c_ne, w_e, _, _ = self._body(t, delta, q, delta_dot)
        c_nb_ref, c_ne_ref, w_e_ref, _, _ = self._body(t, d_ref, q_ref, dd_ref)
        # q_err = q_NBref^-1 * q_D * q_NB, q_D the tiny rotation from E to E_ref.
        q_d = _quat_of_near_identity(c_ne_ref @ c_ne.T)
        q_err = quat_multiply(quat_conjugate(q_ref), quat_multiply(q_d, q))
        c_err = rotation_matrix(q_err)  # hub axes -> reference hub axes
        rate = omega - c_nb.T @ w_e
        rate_ref = w_ref - c_nb_ref.T @ w_e_ref
        return rotation_vector(q_err), rate - c_err.T @ rate_ref

    def reference_torque(self, t) -> Float[Array, " 3"]:
        """T_rb(t) (N m, hub axes): the torque that turns the nominal rigid spacecraft
        (inertia I*) about the body-fixed axis k by `slew_angle` in t_m, at rest at both
        ends, with the bang-bang angular acceleration +-a (a = 4 slew_angle / t_m^2):

            T_rb = alpha(t) I* k + dtheta(t)^2 k x (I* k),

        alpha the bang-bang profile and dtheta its triangular rate. The second term holds
        the rotation on k against the gyroscopic torque when k is not a principal axis
        (a torque along k alone would tumble the spacecraft); about a principal axis it
        vanishes and T_rb is the planar model's T* k."""
        alpha = reference_torque(t, self.slew_acceleration, self.slew_time)
        half = 0.5 * self.slew_time
        rate = self.slew_acceleration * jnp.where(
            t < half, t, jnp.where(t < self.slew_time, self.slew_time - t, 0.0)
        )
        i_k = self.reference_inertia @ self.slew_axis
        return alpha * i_k + rate**2 * jnp.cross(self.slew_axis, i_k)

    def structural_mass(self) -> Float[Array, ""]:
        """The beam's mass M_B, kg."""
        return self.flexible.structural_mass

    def attitude_feedback(self, t, y):
        """The attitude feedback's torque T - T_rb `(3,)`, hub axes (N m): -G1 (attitude error) - G2 (rate error)."""
        torque, t_rb, _ = self.controls(t, y)
        return torque - t_rb

    def without_attitude_feedback(self):
        """The same loop with G1 = G2 = 0 (the tip feedback kept)."""
        return eqx.tree_at(lambda f: f.gains, self, self.gains.at[:2].set(0.0))

    def fastest_mode(self) -> Float[Array, ""]:
        """The highest kept natural frequency, rad/s (the families are concatenated, not sorted)."""
        return jnp.max(self.flexible.modal_frequencies)

    def state_groups(self) -> tuple[StateGroup, ...]:
        """The translation (delta and its rate, weighed by the spacecraft's mass), the
        attitude (q and omega, weighed by the reference's mean principal inertia I: 4 I
        for q, whose parts are half angles, I for omega) and each beam mode (eta_k and its rate, named by its
        family: the spacecraft's `mode_names()`)."""
        nu, sc = self.layout.n_modes, self.flexible
        rates = 7 + nu
        mass = sc.hub_mass + sc.structural_mass
        inertia = jnp.trace(self.reference_inertia) / 3
        attitude = jnp.concatenate([jnp.full(4, 4 * inertia), jnp.full(3, inertia)])
        return (
            StateGroup("translation", (0, 1, 2, rates, rates + 1, rates + 2), False, mass),
            StateGroup("attitude", (3, 4, 5, 6, rates + 3, rates + 4, rates + 5), False, attitude),
            *(
                StateGroup(name, (7 + k, rates + 6 + k), True)
                for k, name in enumerate(sc.mode_names())
            ),
        )

    def reference_torque_peak(self) -> Float[Array, " 3"]:
        """The largest |T_rb| of the slew on each hub axis, N m. Each component of T_rb
        is c_a alpha + c_g dtheta^2, monotone in dtheta^2 on each half of the slew, so its
        extremes lie at t = 0 and on either side of t_m / 2."""
        a = self.slew_acceleration
        i_k = self.reference_inertia @ self.slew_axis
        gyroscopic = (a * 0.5 * self.slew_time) ** 2 * jnp.cross(self.slew_axis, i_k)
        ends = jnp.stack([a * i_k, a * i_k + gyroscopic, -a * i_k + gyroscopic])
        return jnp.max(jnp.abs(ends), axis=0)

    def controls(self, t, y, errors=None):
        """`(T (3,), T_rb (3,), F)` applied: the commanded torque and force
        (`commanded`) through the actuators' limits."""
        return self.limits.applied(*self.commanded(t, y, errors))

    def commanded(self, t, y, errors=None):
        """`(T (3,), T_rb (3,), F (2,))` that the feedback asks for: hub torque and
        reference torque in hub axes (N m), tip force along the deformed tip section's
        transverse axes (N)."""
        (_, _, eta, _, _, eta_dot), _, _ = self.layout.split(y)
        g1, g2, g3, g4 = self.gains
        t_rb = self.reference_torque(t)
        phi, rate_error = self.errors(t, y) if errors is None else errors
        torque = t_rb - g1 * phi - g2 * rate_error
        tip = self.flexible.tip_sensor
        force = -g3 * (tip @ eta) - g4 * (tip @ eta_dot)
        return torque, t_rb, force

    def residuals(self, t, y, controls=None, errors=None):
        """The three residual vectors whose squared norms are J's integrands: `[deta,
        Omega eta]`, `[T_cost (N m), l F (N m)]`, `[phi (rad), rate error (rad/s)]`."""
        (_, _, eta, _, _, eta_dot), _, _ = self.layout.split(y)
        errors = self.errors(t, y) if errors is None else errors
        torque, t_rb, force = self.controls(t, y, errors) if controls is None else controls
        t_cost = torque - t_rb if self.control_cost == "feedback" else torque
        return (
            jnp.concatenate([eta_dot, self.flexible.modal_frequencies * eta]),
            jnp.concatenate([t_cost, self.lever_arm * force]),
            jnp.concatenate(errors),
        )

    def _body_rates(
        self, body: SpatialSpacecraft, t, delta, q, delta_dot, omega, eta, eta_dot, torque, force
    ):
        """The state rates of one body; `body = self.rigid` (no modes) takes the rigid
        closed form."""
        r_c, _ = circular_orbit(body.mu, self.orbit_radius, t)
        c_nb = rotation_matrix(q)
        r_body = c_nb.T @ (r_c + delta)
        if body.n_modes == 0:
            z_a, omega_dot = body.rigid_accelerations(r_body, omega, torque)
            eta_ddot = eta
        else:
            z_a, omega_dot, eta_ddot = body.accelerations(
                r_body, omega, eta, eta_dot, torque, force
            )
        # d2 delta/dt2 = (a_A - g(r_A)) + (g(r_A) - g(r_c)), the second without cancellation.
        delta_ddot = c_nb @ z_a + relative_gravity(body.mu, r_c, delta[None])[0]
        return delta_dot, quaternion_rate(q, omega), eta_dot, delta_ddot, omega_dot, eta_ddot

    def __call__(self, t, y, args):
        del args
        (delta, q, eta, delta_dot, omega, eta_dot), (d_ref, q_ref, dd_ref, w_ref), _ = (
            self.layout.split(y)
        )
        errors = self.errors(t, y)
        torque, t_rb, force = controls = self.controls(t, y, errors)
        flexible = self._body_rates(
            self.flexible, t, delta, q, delta_dot, omega, eta, eta_dot, torque, force
        )
        none = jnp.zeros(0)
        ref = self._body_rates(
            self.rigid, t, d_ref, q_ref, dd_ref, w_ref, none, none, t_rb, jnp.zeros(2)
        )
        rates = jnp.stack([r @ r for r in self.residuals(t, y, controls, errors)])
        return jnp.concatenate([*flexible, ref[0], ref[1], ref[3], ref[4], rates])


def axial_torsion_modes(xi, scenario) -> AxialTorsionModes:
    """The scenario's `n_modes_axial` axial and `n_modes_torsion` torsion modes of areas
    `xi` at the bending families' Gauss points: the frame elements
    (`csid_jax.frame_modes` of `FrameBeam.from_material`, same mesh: axial stiffness
    E A0 xi, torsion constant 2 I0 xi with G = E / (2 (1 + poisson_ratio)), polar inertia
    rho 2 I0 xi), their linear nodal shapes interpolated linearly. The Gauss rule
    (`quadrature_points` >= 2) integrates the linear elements' consistent mass exactly,
    so the shapes stay mass-orthonormal on the points (axial on the point masses,
    torsion on the points' polar inertias)."""
    s = scenario
    beam = FrameBeam.from_material(
        s.beam_length,
        s.area_ref,
        s.density,
        s.youngs_modulus,
        s.inertia_ref,
        poisson_ratio=s.poisson_ratio,
        n_sections=s.n_sections,
        elements_per_section=s.elements_per_section,
    )
    modes = frame_modes(xi, beam, s.n_modes_axial, s.n_modes_torsion, 0, 0)
    n_el = s.n_elements
    h = s.beam_length / n_el
    gauss, weights = np.polynomial.legendre.leggauss(s.quadrature_points)
    gauss, weights = 0.5 * (gauss + 1.0), 0.5 * weights
    linear = np.stack([1.0 - gauss, gauss], -1)  # (gauss, 2): the two nodes of an element
    ends = np.arange(n_el)[:, None] + np.arange(2)[None, :]  # (elements, 2) node numbers

    def at_points(nodal):  # (nodes, modes) -> (points, modes)
        return jnp.einsum("gd,edm->egm", linear, nodal[ends]).reshape(
            n_el * gauss.size, nodal.shape[-1]
        )

    u = modes.shapes_axial[:, 0, :]
    twist = modes.shapes_torsion[:, 3, :]
    section = np.arange(n_el) // s.elements_per_section
    polar = (beam.polar_inertia * xi[section])[:, None] * h * weights[None, :]
    return AxialTorsionModes(
        omega_axial=modes.omega_axial,
        point_axial=at_points(u),
        tip_axial=u[-1],
        omega_torsion=modes.omega_torsion,
        point_twist=at_points(twist),
        point_polar=polar.reshape(-1),
    )


def spatial_spacecraft(xi, scenario) -> SpatialSpacecraft:
    """The [`csid_jax.SpatialSpacecraft`][] of areas `xi` in a
    [`csid_jax.SpatialScenario`][]: the in-plane bending family is the planar model's,
    the out-of-plane family has E I_y0 = bending_inertia_ratio E I0, and the axial and
    torsion families (`n_modes_axial`, `n_modes_torsion`) are `axial_torsion_modes`'."""
    in_plane = beam_model(xi, scenario)
    out_of_plane = beam_model(
        xi,
        scenario,
        n_modes=scenario.n_modes_out,
        flexural_rigidity=scenario.flexural_rigidity_ref * scenario.bending_inertia_ratio,
    )
    extra = None
    if scenario.n_modes_axial + scenario.n_modes_torsion > 0:
        extra = axial_torsion_modes(jnp.asarray(xi, dtype=jnp.float64), scenario)
    beam = spatial_beam(in_plane, out_of_plane, extra)
    return SpatialSpacecraft(
        beam=beam,
        mu=scenario.mu,
        hub_mass=scenario.hub_mass,
        hub_inertia=scenario.hub_inertias,
        hub_radius=scenario.hub_radius,
        beam_length=scenario.beam_length,
        integrals=spatial_integrals(beam, scenario.hub_radius),
    )


def spatial_rigid_inertia(scenario, sc: SpatialSpacecraft | None = None) -> Float[Array, "3 3"]:
    """The rigid spacecraft's inertia tensor about its mass centre, kg m^2 (hub axes):
    of the nominal uniform beam (xi = 1) for `reference = "nominal"`, else of `sc`."""
    if scenario.reference == "design":
        if sc is None:
            raise ValueError(
                'Scenario.reference = "design": the reference torque needs the design\'s spacecraft.'
            )
        b = sc.beam
        return rigid_inertia_tensor(
            sc.hub_inertia, sc.hub_mass, sc.hub_radius, b.point_mass, b.point_x
        )
    s = scenario
    beam = s.mass_per_length_ref * s.beam_length
    first = beam * (s.hub_radius + 0.5 * s.beam_length)
    second = beam * (s.hub_radius**2 + s.hub_radius * s.beam_length + s.beam_length**2 / 3)
    transverse = second - first**2 / (s.hub_mass + beam)
    return jnp.diag(s.hub_inertias + jnp.stack([0.0 * transverse, transverse, transverse]))


def _n_modes(scenario) -> int:
    """Every kept mode: in-plane, out-of-plane, axial, torsion."""
    return (
        scenario.n_modes + scenario.n_modes_out + scenario.n_modes_axial + scenario.n_modes_torsion
    )


def spatial_closed_loop(gamma, scenario) -> SpatialClosedLoop:
    """The [`csid_jax.SpatialClosedLoop`][] of design `gamma` `(n_design,)` in a
    [`csid_jax.SpatialScenario`][]."""
    gamma = jnp.asarray(gamma)
    if not jnp.issubdtype(gamma.dtype, jnp.floating):
        gamma = gamma.astype(jnp.float64)
    xi, gains = scenario.design.split(gamma)
    gains = eqx.error_if(gains, ~jnp.all(jnp.isfinite(gains)), "gamma: gains must be finite.")
    sc = spatial_spacecraft(xi, scenario)
    # The reference flies rigid, in closed form (`rigid_accelerations`): no modal integrals.
    rigid = eqx.tree_at(
        lambda s: (s.beam, s.integrals), sc, (sc.beam.rigid(), None), is_leaf=lambda x: x is None
    )
    return SpatialClosedLoop(
        flexible=sc,
        rigid=rigid,
        gains=gains,
        slew_axis=scenario.slew_unit_axis,
        slew_acceleration=4 * scenario.slew_angle / scenario.slew_time**2,
        reference_inertia=spatial_rigid_inertia(scenario, sc),
        slew_time=scenario.slew_time,
        lever_arm=scenario.lever_arm,
        orbit_radius=scenario.orbit_radius,
        layout=SpatialStateLayout(_n_modes(scenario)),
        control_cost=scenario.control_cost,
        limits=ActuatorLimits.of(scenario),
    )


def initial_attitude(scenario: SpatialScenario) -> tuple[Float[Array, " 4"], Float[Array, " 3"]]:
    """`(q_NB, omega)` at t = 0: attitude (roll0, pitch0, theta0) relative to the orbital
    frame (3-2-1), body rates relative to it (roll_rate0, pitch_rate0, theta_rate0) plus
    the frame's own rate (hub axes, rad/s)."""
    s = scenario
    q = quat_from_euler321(s.roll0, s.pitch0, s.theta0)  # E(0) = N
    _, v_c = circular_orbit(s.mu, s.orbit_radius, jnp.zeros(()))
    _, w_e = orbital_frame_rate(jnp.stack([s.orbit_radius, 0.0, 0.0]), v_c)
    omega = rotation_matrix(q).T @ w_e + jnp.stack([s.roll_rate0, s.pitch_rate0, s.theta_rate0])
    return q, omega


def spatial_initial_state(scenario: SpatialScenario) -> Float[Array, " state"]:
    """The 3-D state at t = 0: A* on the circular orbit (delta = 0), attitude (roll0,
    pitch0, theta0) relative to the orbital frame (3-2-1), body rates relative to it
    (roll_rate0, pitch_rate0, theta_rate0) plus the frame's own rate."""
    s = scenario
    q, omega = initial_attitude(s)
    zero = jnp.zeros(3)
    eta = jnp.concatenate([s.eta0, s.eta0_out])
    eta_dot = jnp.concatenate([s.eta_rate0, s.eta_rate0_out])
    extra = s.n_modes_axial + s.n_modes_torsion
    if extra:  # the axial and torsion modes start at rest, undeformed
        eta, eta_dot = (jnp.concatenate([e, jnp.zeros(extra)]) for e in (eta, eta_dot))
    layout = SpatialStateLayout(_n_modes(s))
    return layout.join((zero, q, eta, zero, omega, eta_dot), (zero, q, zero, omega), jnp.zeros(3))


def spatial_state_scales(scenario: SpatialScenario) -> Float[Array, " state"]:
    """Characteristic size of each 3-D state component (`atol * scales` is its absolute
    tolerance): delta 1 m, q 1, eta 1e-3, ddelta 1e-3 m/s, omega 1e-2 rad/s; the cost
    integrals by 1/weight (tolerance in units of J)."""
    return state_scales_for(scenario, _n_modes(scenario))


def state_scales_for(scenario, nu: int) -> Float[Array, " state"]:
    """`spatial_state_scales` of a 3-D state with `nu` modes."""
    s = scenario
    weights = jnp.stack([s.w_q, s.w_r, s.w_s])
    positive = weights > 0
    cost = jnp.where(positive, 1.0 / jnp.where(positive, weights, 1.0), 1e30)
    rigid = (jnp.ones(3), jnp.ones(4), jnp.full(3, 1e-3), jnp.full(3, 1e-2))
    eta = jnp.full(nu, 1e-3)
    flexible = (rigid[0], rigid[1], eta, rigid[2], rigid[3], eta)
    return SpatialStateLayout(nu).join(flexible, rigid, cost)
