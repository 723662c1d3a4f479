"""The controlled system: its state, the bang-bang reference slew, output feedback, and the
ODE vector field of a design, `closed_loop`."""

from __future__ import annotations

from typing import Literal

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._model import AbstractClosedLoop, AbstractStateLayout, StateGroup
from .._saturation import ActuatorLimits
from .._scenario._scenario import Scenario
from .._shared import nominal_rigid_inertia, reference_torque
from .._structure._fea import BeamModel, BeamPoint, beam_model, beam_point
from ._dynamics import FlexibleSpacecraft
from ._integrals import modal_integrals


class StateLayout(AbstractStateLayout):
    """Where each quantity lives in the flat ODE state (length `2 (3 + nu) + 9`).

    `[R, Phi, Theta, eta(nu), dR, dPhi, dTheta, deta(nu)]` of the flexible spacecraft,
    then `[R, Phi, Theta, dR, dPhi, dTheta]` of its rigid reference, then the three
    running integrals of the performance index `[Q, R, S]` (unweighted).
    """

    n_modes: int = eqx.field(static=True)

    @property
    def n_dof(self) -> int:
        """Degrees of freedom of the flexible spacecraft, `3 + n_modes` (R, Phi, Theta, eta)."""
        return 3 + self.n_modes

    @property
    def reference(self) -> slice:
        """The rigid reference's `[R, Phi, Theta, dR, dPhi, dTheta]`."""
        return slice(2 * self.n_dof, 2 * self.n_dof + 6)

    @property
    def costs(self) -> slice:
        """The running integrals `[Q, R, S]`."""
        return slice(2 * self.n_dof + 6, 2 * self.n_dof + 9)

    @property
    def size(self) -> int:
        """Length of the state vector, `2 (3 + n_modes) + 9`."""
        return 2 * self.n_dof + 9

    def split(self, y):
        """`(q, u, q_ref, u_ref, costs)` from a state vector."""
        n = self.n_dof
        ref = y[..., self.reference]
        return y[..., :n], y[..., n : 2 * n], ref[..., :3], ref[..., 3:], y[..., self.costs]

    def join(self, q, u, q_ref, u_ref, costs) -> Float[Array, " state"]:
        """The state vector of its parts, the inverse of `split` (one state, unbatched)."""
        parts = (q, u, q_ref, u_ref, costs)
        sizes = (self.n_dof, self.n_dof, 3, 3, 3)
        shapes = tuple(jnp.shape(p) for p in parts)
        if shapes != tuple((n,) for n in sizes):
            raise ValueError(
                f"StateLayout.join needs parts of lengths {sizes}, got shapes {shapes}."
            )
        return jnp.concatenate(parts)


def planar_initial_state(scenario: Scenario) -> Float[Array, " state"]:
    """`initial_state` of the planar model."""
    s = scenario
    orbit_rate = jnp.sqrt(s.mu / s.orbit_radius**3)
    rigid_q = jnp.stack([s.orbit_radius, jnp.zeros(()), s.theta0])
    rigid_u = jnp.stack([jnp.zeros(()), orbit_rate, s.theta_rate0])
    return StateLayout(s.n_modes).join(
        jnp.concatenate([rigid_q, s.eta0]),
        jnp.concatenate([rigid_u, s.eta_rate0]),
        rigid_q,
        rigid_u,
        jnp.zeros(3),
    )


def planar_state_scales(scenario: Scenario) -> Float[Array, " state"]:
    """Characteristic size of each state component; `atol * state_scales` is the
    absolute tolerance of each. Lengths m, angles rad, rates per s; the cost integrals
    are scaled by 1/weight so their tolerance is in units of J."""
    s = scenario
    rigid_q = jnp.stack([s.orbit_radius, jnp.ones(()), jnp.ones(())])
    rigid_u = jnp.array([1e-3, 1e-3, 1e-2])
    eta = jnp.full(s.n_modes, 1e-3)
    weights = jnp.stack([s.w_q, s.w_r, s.w_s])
    positive = weights > 0
    cost = jnp.where(positive, 1.0 / jnp.where(positive, weights, 1.0), 1e30)
    return StateLayout(s.n_modes).join(
        jnp.concatenate([rigid_q, eta]), jnp.concatenate([rigid_u, eta]), rigid_q, rigid_u, cost
    )


def spacecraft(
    beam: BeamModel, scenario: Scenario, actuator_position: Float[Array, ""] | None = None
) -> FlexibleSpacecraft:
    """The [`csid_jax.FlexibleSpacecraft`][] of a beam model in a scenario, its force
    actuator at `actuator_position` m (default: `scenario.actuator_position`, the tip if
    that is None)."""
    position = scenario.actuator_position if actuator_position is None else actuator_position
    return FlexibleSpacecraft(
        beam=beam,
        integrals=modal_integrals(beam, scenario.hub_radius),
        mu=scenario.mu,
        hub_mass=scenario.hub_mass,
        hub_inertia=scenario.hub_inertia,
        hub_radius=scenario.hub_radius,
        beam_length=scenario.beam_length,
        gravity=scenario.gravity,
        actuator=None if position is None else beam_point(beam, position, scenario.beam_length),
    )


def rigid_inertia(beam: BeamModel, scenario: Scenario) -> Float[Array, ""]:
    """In-plane inertia of the undeformed spacecraft about its mass centre, kg m^2."""
    arm = scenario.hub_radius + beam.point_x
    total_mass = scenario.hub_mass + beam.mass
    first = jnp.sum(beam.point_mass * arm)
    second = jnp.sum(beam.point_mass * arm**2)
    return scenario.hub_inertia + second - first**2 / total_mass


def reference_torque_amplitude(
    scenario: Scenario, beam: BeamModel | None = None
) -> Float[Array, ""]:
    """T* = 4 dTheta I* / t_m^2 (N m): the bang-bang torque that turns a rigid body of
    inertia I* through dTheta = `slew_angle` in t_m, at rest at both ends.

    With `scenario.reference == "nominal"` (the paper's, Sec. V-B) I* is the *nominal
    uniform* rigid spacecraft's (see `nominal_rigid_inertia`): the same torque for every
    design, and `beam` is not used. With `"design"` I* is `beam`'s own rigid spacecraft's
    ([`csid_jax.rigid_inertia`][]), so `beam` is required.
    """
    if scenario.reference == "design":
        if beam is None:
            raise ValueError(
                'Scenario.reference = "design": the reference torque needs the design\'s beam model.'
            )
        inertia = rigid_inertia(beam, scenario)
    else:
        inertia = nominal_rigid_inertia(scenario)
    return 4 * scenario.slew_angle * inertia / scenario.slew_time**2


class ClosedLoop(AbstractClosedLoop):
    """Vector field `(t, y, args) -> dy/dt` of the flexible spacecraft, its rigid reference
    and the integrand of J, under the reference torque and output feedback:

        T = T_rb - G1 (Theta - Theta_ref) - G2 (dTheta - dTheta_ref),
        F = -G3 w(x_s) - G4 dw(x_s)/dt,

    w(x_s) the deflection at the sensor (`sensor`; the tip L by default), F acting at the
    actuator (`flexible.actuator`; the tip by default).

    `gains` are [G1 (N m/rad), G2 (N m s/rad), G3 (N/m), G4 (N s/m)]. With a
    `torque_limit` (N m) or `force_limit` (N), T and F are the applied values
    ([`csid_jax.saturate`][] of the commanded ones, `commanded`).
    """

    flexible: FlexibleSpacecraft
    gains: Float[Array, " n_gains"]
    torque_amplitude: Float[Array, ""]
    slew_time: Float[Array, ""]
    lever_arm: Float[Array, ""]
    layout: StateLayout
    control_cost: Literal["feedback", "total"] = eqx.field(static=True)
    limits: ActuatorLimits = eqx.field(default_factory=ActuatorLimits)
    sensor: BeamPoint | None = None

    @property
    def sensor_shape(self) -> Float[Array, " modes"]:
        """Psi at the deflection sensor (the tip, or `sensor`), kg^(-1/2)."""
        return self.flexible.beam.tip_shape if self.sensor is None else self.sensor.shape

    def commanded(self, t, y):
        """`(T, T_rb, F)` that the feedback asks for at time t (s) and state y: torques
        N m, force N."""
        q, u, q_ref, u_ref, _ = self.layout.split(y)
        sensor = self.sensor_shape
        g1, g2, g3, g4 = self.gains
        t_rb = reference_torque(t, self.torque_amplitude, self.slew_time)
        torque = t_rb - g1 * (q[2] - q_ref[2]) - g2 * (u[2] - u_ref[2])
        force = -g3 * (sensor @ q[3:]) - g4 * (sensor @ u[3:])
        return torque, t_rb, force

    def controls(self, t, y):
        """`(T, T_rb, F)` applied at time t (s) and state y: the commanded torque and
        force through the actuators' limits. Torques N m, force N."""
        return self.limits.applied(*self.commanded(t, y))

    def reference_torque_peak(self) -> Float[Array, ""]:
        """The largest |T_rb| of the slew, N m: the bang-bang amplitude |T*|."""
        return jnp.abs(self.torque_amplitude)

    def state_groups(self) -> tuple[StateGroup, ...]:
        """The orbit (R, Phi and their rates, weighed by the spacecraft's mass), the
        attitude (Theta, dTheta: the undeformed inertia about the hub centre) and each
        beam mode (eta_k, deta_k: "in-plane k")."""
        n, sc = self.layout.n_dof, self.flexible
        arm = sc.hub_radius + sc.beam.point_x
        inertia = sc.hub_inertia + jnp.sum(sc.beam.point_mass * arm**2)
        return (
            StateGroup("orbit", (0, 1, n, n + 1), False, sc.hub_mass + sc.beam.mass),
            StateGroup("attitude", (2, n + 2), False, inertia),
            *(StateGroup(f"in-plane {k + 1}", (3 + k, n + 3 + k), True) for k in range(n - 3)),
        )

    def residuals(self, t, y, controls=None):
        """The three residual vectors whose squared norms are J's integrands (unweighted):
        `[deta, Omega eta]` (modes per s), `[T_cost (N m), l F (N m)]`,
        `[Theta - Theta_ref (rad), dTheta - dTheta_ref (rad/s)]`."""
        q, u, q_ref, u_ref, _ = self.layout.split(y)
        torque, t_rb, force = self.controls(t, y) if controls is None else controls
        eta, eta_dot = q[3:], u[3:]
        t_cost = torque - t_rb if self.control_cost == "feedback" else torque
        return (
            jnp.concatenate([eta_dot, self.flexible.beam.omega * eta]),
            jnp.stack([t_cost, self.lever_arm * force]),
            jnp.stack([q[2] - q_ref[2], u[2] - u_ref[2]]),
        )

    def structural_mass(self) -> Float[Array, ""]:
        """The beam's mass M_B, kg."""
        return self.flexible.beam.mass

    def attitude_feedback(self, t, y):
        """The attitude feedback's torque T - T_rb (N m): -G1 (attitude error) - G2 (rate error)."""
        torque, t_rb, _ = self.controls(t, y)
        return torque - t_rb

    def without_attitude_feedback(self):
        """The same loop with G1 = G2 = 0 (the tip feedback kept)."""
        return eqx.tree_at(lambda f: f.gains, self, self.gains.at[:2].set(0.0))

    def fastest_mode(self) -> Float[Array, ""]:
        """The beam's highest kept natural frequency, rad/s."""
        return jnp.max(self.flexible.beam.omega)

    def __call__(self, t, y, args):
        del args
        q, u, q_ref, u_ref, _ = self.layout.split(y)
        torque, t_rb, force = controls = self.controls(t, y)
        accel = self.flexible.accelerations(q, u, torque, force)
        accel_ref = self.flexible.rigid_accelerations(q_ref, u_ref, t_rb)
        rates = jnp.stack([r @ r for r in self.residuals(t, y, controls)])
        return jnp.concatenate([u, accel, u_ref, accel_ref, rates])


def planar_closed_loop(gamma: Float[Array, " n_design"], scenario: Scenario) -> ClosedLoop:
    """The planar model's [`csid_jax.ClosedLoop`][] of design `gamma`."""
    gamma = jnp.asarray(gamma)
    if not jnp.issubdtype(gamma.dtype, jnp.floating):
        gamma = gamma.astype(jnp.float64)
    layout = scenario.design
    xi, gains = layout.split(gamma)
    xi = eqx.error_if(xi, ~jnp.all(jnp.isfinite(xi)), "gamma: area ratios xi must be finite.")
    xi = eqx.error_if(xi, ~jnp.all(xi > 0), "gamma: every area ratio xi must be positive.")
    gains = eqx.error_if(gains, ~jnp.all(jnp.isfinite(gains)), "gamma: gains must be finite.")
    beam = beam_model(xi, scenario)
    actuator, sensor = _design_positions(layout, layout.positions(gamma), scenario)
    return ClosedLoop(
        flexible=spacecraft(beam, scenario, actuator),
        gains=gains,
        torque_amplitude=reference_torque_amplitude(scenario, beam),
        slew_time=scenario.slew_time,
        lever_arm=scenario.lever_arm,
        layout=StateLayout(scenario.n_modes),
        control_cost=scenario.control_cost,
        limits=ActuatorLimits.of(scenario),
        sensor=None if sensor is None else beam_point(beam, sensor, scenario.beam_length),
    )


def _design_positions(layout, placed, scenario: Scenario):
    """`(actuator, sensor)` positions, m (None: the tip): the positions `placed` (s = x / L,
    which must lie in their box) that `layout` designs, else the scenario's fields."""
    if not layout.n_positions:
        return scenario.actuator_position, scenario.sensor_position
    lower = layout.position_lower
    inside = (placed >= lower) & (placed <= 1.0)
    placed = eqx.error_if(
        placed,
        ~jnp.all(inside),
        f"gamma: the design positions s = x / L must lie in [{lower:.6g}, 1] (Scenario.design_positions).",
    )
    x = dict(zip(layout.position_names, placed * scenario.beam_length, strict=True))
    return (
        x.get("s_actuator", scenario.actuator_position),
        x.get("s_sensor", scenario.sensor_position),
    )
