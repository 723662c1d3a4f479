"""The planar model's trajectory: [`csid_jax.Trajectory`][], its energy and angular
momentum, from a solved [`csid_jax.ClosedLoop`][]."""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .._solve._simulate import readable_summary


class Trajectory(eqx.Module):
    """A simulated manoeuvre, every field an array over the save times `t` (s).

    `R` (m), `phi`, `theta`, `theta_ref` (rad), `theta_rate`, `theta_ref_rate` (rad/s),
    `eta` `(times, modes)`, `eta_rate`, `tip_deflection` w(L) (m), `torque` T (N m),
    `reference_torque` T_rb (N m), `force` F (N) (T and F as applied: with an actuator
    limit, `commanded_torque` and `commanded_force` are what the feedback asked), `energy` (J: kinetic + elastic +
    gravitational), `angular_momentum` (kg m^2/s, about the Earth's centre, normal to
    the orbit plane), `costs` `(times, 3)` running unweighted integrals [Q, R, S];
    `num_steps` and `succeeded` of the solve.
    """

    t: Float[Array, " times"]
    R: Float[Array, " times"]
    phi: Float[Array, " times"]
    theta: Float[Array, " times"]
    theta_ref: Float[Array, " times"]
    theta_rate: Float[Array, " times"]
    theta_ref_rate: Float[Array, " times"]
    eta: Float[Array, "times modes"]
    eta_rate: Float[Array, "times modes"]
    tip_deflection: Float[Array, " times"]
    torque: Float[Array, " times"]
    reference_torque: Float[Array, " times"]
    force: Float[Array, " times"]
    commanded_torque: Float[Array, " times"]
    commanded_force: Float[Array, " times"]
    energy: Float[Array, " times"]
    angular_momentum: Float[Array, " times"]
    costs: Float[Array, "times 3"]
    num_steps: Int[Array, ""]
    succeeded: Bool[Array, ""]

    def __repr__(self) -> str:
        return readable_summary(self, _trajectory_lines)


def _trajectory_lines(tr) -> list[str]:
    t = np.asarray(tr.t)
    tip = np.abs(np.asarray(tr.tip_deflection))
    error = np.asarray(tr.theta) - np.asarray(tr.theta_ref)
    energy = np.asarray(tr.energy)
    status = "succeeded" if bool(tr.succeeded) else "FAILED"
    return [
        f"{t.size} times, t = {t[0]:g} .. {t[-1]:g} s; solve: {int(tr.num_steps)} steps, {status}",
        f"  attitude Theta: {np.degrees(tr.theta[0]):.4g} -> {np.degrees(tr.theta[-1]):.4g} deg"
        f" (reference -> {np.degrees(tr.theta_ref[-1]):.4g} deg); max |Theta - Theta_ref| = {np.degrees(np.max(np.abs(error))):.3g} deg",
        f"  max |tip deflection| = {np.max(tip):.4g} m (at t = {t[np.argmax(tip)]:g} s); final {tip[-1]:.3g} m",
        f"  max |hub torque| = {np.max(np.abs(tr.torque)):.4g} N m; max |tip force| = {np.max(np.abs(tr.force)):.4g} N",
        f"  orbit radius {tr.R[0]:.7g} -> {tr.R[-1]:.7g} m; energy change {energy[-1] - energy[0]:.4g} J",
    ]


def planar_trajectory(field, ts, ys, sol, succeeded) -> Trajectory:
    """The planar model's [`csid_jax.Trajectory`][] of a solved [`csid_jax.ClosedLoop`][]."""
    q, u, q_ref, u_ref, costs = field.layout.split(ys)
    torque, t_rb, force = jax.vmap(field.controls)(ts, ys)
    commanded_torque, _, commanded_force = jax.vmap(field.commanded)(ts, ys)
    energy, momentum = jax.vmap(lambda a, b: field.flexible.energy_and_momentum(a, b))(q, u)
    return Trajectory(
        t=ts,
        R=q[:, 0],
        phi=q[:, 1],
        theta=q[:, 2],
        theta_ref=q_ref[:, 2],
        theta_rate=u[:, 2],
        theta_ref_rate=u_ref[:, 2],
        eta=q[:, 3:],
        eta_rate=u[:, 3:],
        tip_deflection=q[:, 3:] @ field.flexible.beam.tip_shape,
        torque=torque,
        reference_torque=t_rb,
        force=force,
        commanded_torque=commanded_torque,
        commanded_force=commanded_force,
        energy=energy,
        angular_momentum=momentum,
        costs=costs,
        num_steps=sol.stats["num_steps"],
        succeeded=succeeded,
    )
