"""A simulated 3-D manoeuvre: `SpatialTrajectory`, what `simulate` returns for a
[`csid_jax.SpatialScenario`][]."""

from __future__ import annotations

import equinox as eqx
import jax
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .._solve._simulate import readable_summary
from ._closed_loop import SpatialClosedLoop, circular_orbit, orbital_frame
from ._rotation import euler321, quat_from_matrix, rotation_matrix


class SpatialTrajectory(eqx.Module):
    """A simulated 3-D manoeuvre, every field an array over the save times `t` (s).

    - `attitude`, `attitude_ref` `(times, 3)`: (roll, pitch, yaw) of the spacecraft and of
      its rigid reference relative to their orbital frames, 3-2-1, rad.
    - `attitude_error` `(times, 3)`: phi, the rotation vector from the reference to the
      spacecraft (hub axes), rad; `rate_error` `(times, 3)`, rad/s.
    - `eta`, `eta_rate` `(times, modes)`: in-plane modes first, then out-of-plane, then
      the axial and torsion modes where the scenario keeps them.
    - `tip_deflection` `(times, 2)`: (v(L), w(L)), in and out of the orbit plane, m.
    - `torque`, `reference_torque` `(times, 3)`, hub axes, N m; `force` `(times, 2)`, N
        (T and F as applied; `commanded_torque`, `commanded_force`: what the feedback
        asked, the same without an actuator limit).
    - `orbit_offset` `(times, 3)`: delta = r_A - r_c, inertial axes, m.
    - `energy` (J) and `angular_momentum` `(times, 3)` (kg m^2/s, inertial axes, about
      the Earth's centre); `costs` `(times, 3)`: the running integrals [Q, R, S].
    - `num_steps`, `succeeded` of the solve.
    """

    t: Float[Array, " times"]
    attitude: Float[Array, "times 3"]
    attitude_ref: Float[Array, "times 3"]
    attitude_error: Float[Array, "times 3"]
    rate_error: Float[Array, "times 3"]
    eta: Float[Array, "times modes"]
    eta_rate: Float[Array, "times modes"]
    tip_deflection: Float[Array, "times 2"]
    torque: Float[Array, "times 3"]
    reference_torque: Float[Array, "times 3"]
    force: Float[Array, "times 2"]
    commanded_torque: Float[Array, "times 3"]
    commanded_force: Float[Array, "times 2"]
    orbit_offset: Float[Array, "times 3"]
    energy: Float[Array, " times"]
    angular_momentum: Float[Array, "times 3"]
    costs: Float[Array, "times 3"]
    num_steps: Int[Array, ""]
    succeeded: Bool[Array, ""]

    @property
    def theta(self) -> Float[Array, " times"]:
        """Yaw about a3 relative to the orbital frame, rad: the planar model's Theta (what
        the sweep's attitude figures plot)."""
        return self.attitude[..., 2]

    @property
    def theta_ref(self) -> Float[Array, " times"]:
        """The reference's yaw, rad."""
        return self.attitude_ref[..., 2]

    def __repr__(self) -> str:
        return readable_summary(self, _lines)


def _lines(tr) -> list[str]:
    t = np.asarray(tr.t)
    tip = np.abs(np.asarray(tr.tip_deflection))
    error = np.degrees(np.linalg.norm(np.asarray(tr.attitude_error), axis=1))
    status = "succeeded" if bool(tr.succeeded) else "FAILED"
    start, end = np.degrees(np.asarray(tr.attitude[0])), np.degrees(np.asarray(tr.attitude[-1]))
    return [
        f"{t.size} times, t = {t[0]:g} .. {t[-1]:g} s; solve: {int(tr.num_steps)} steps, {status}",
        f"  attitude (roll, pitch, yaw): ({start[0]:.3g}, {start[1]:.3g}, {start[2]:.4g}) -> "
        f"({end[0]:.3g}, {end[1]:.3g}, {end[2]:.4g}) deg; max |phi| = {np.max(error):.3g} deg",
        f"  max |tip deflection|: {np.max(tip[:, 0]):.4g} m in the orbit plane, {np.max(tip[:, 1]):.4g} m out of it",
        f"  max |hub torque| = {np.max(np.linalg.norm(tr.torque, axis=1)):.4g} N m; "
        f"max |tip force| = {np.max(np.linalg.norm(tr.force, axis=1)):.4g} N",
    ]


def _attitude_in_orbit_frame(t, delta, q, field: SpatialClosedLoop):
    """(roll, pitch, yaw) of q_NB relative to the orbital frame at r_c(t) + delta."""
    r_c, _ = circular_orbit(field.flexible.mu, field.orbit_radius, t)
    c_eb = orbital_frame(r_c + delta).T @ rotation_matrix(q)
    return euler321(quat_from_matrix(c_eb))


def spatial_trajectory(
    field: SpatialClosedLoop, ts, ys, sol, succeeded, kind: type = SpatialTrajectory
) -> SpatialTrajectory:
    """The 3-D model's [`csid_jax.SpatialTrajectory`][] of a solved
    [`csid_jax.SpatialClosedLoop`][] (or `kind`, a subclass with its spacecraft's
    shapes)."""
    (delta, q, eta, delta_dot, omega, eta_dot), (d_ref, q_ref, _, _), costs = jax.vmap(
        field.layout.split
    )(ys)
    errors = jax.vmap(field.errors)(ts, ys)
    torque, t_rb, force = jax.vmap(field.controls)(ts, ys)
    commanded_torque, _, commanded_force = jax.vmap(field.commanded)(ts, ys)
    sc = field.flexible

    def invariants(t, d, qq, dd, w, e, ed):
        r_c, v_c = circular_orbit(sc.mu, field.orbit_radius, t)
        return sc.energy_and_momentum(r_c + d, v_c + dd, rotation_matrix(qq), w, e, ed)

    energy, momentum = jax.vmap(invariants)(ts, delta, q, delta_dot, omega, eta, eta_dot)
    attitude = jax.vmap(lambda t, d, qq: _attitude_in_orbit_frame(t, d, qq, field))
    return kind(
        t=ts,
        attitude=attitude(ts, delta, q),
        attitude_ref=attitude(ts, d_ref, q_ref),
        attitude_error=errors[0],
        rate_error=errors[1],
        eta=eta,
        eta_rate=eta_dot,
        tip_deflection=sc.tip_deflection(eta),
        torque=torque,
        reference_torque=t_rb,
        force=force,
        commanded_torque=commanded_torque,
        commanded_force=commanded_force,
        orbit_offset=delta,
        energy=energy,
        angular_momentum=momentum,
        costs=costs,
        num_steps=sol.stats["num_steps"],
        succeeded=succeeded,
    )
