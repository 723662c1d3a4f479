"""Pieces both models use: the beam points' kinematics, the bang-bang reference profile and its switch times, the
tidal gravity difference g(r + rho) - g(r), and the attitude inertia about a3 that bounds
the hub gains' rate."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


def reference_torque(t, amplitude, slew_time):
    """Bang-bang T_rb(t): +T* on [0, t_m/2), -T* on [t_m/2, t_m), 0 after; N m."""
    return jnp.where(t < 0.5 * slew_time, amplitude, jnp.where(t < slew_time, -amplitude, 0.0))


def torque_switch_times(slew_time) -> Float[Array, " 2"]:
    """Where `reference_torque` jumps, t_m/2 and t_m (s): the solves' step-size
    controllers are told of them."""
    return jnp.stack([0.5 * slew_time, slew_time])


def relative_gravity(
    mu: Float[Array, ""], r: Float[Array, " dim"], rho: Float[Array, "points dim"]
) -> Float[Array, "points dim"]:
    """g(r + rho) - g(r) for inverse-square gravity g(p) = -mu p / |p|^3, m/s^2.

    Written so that no term of size |g| is subtracted from another: accurate to machine
    precision *relative to the difference* even for |rho| / |r| ~ 1e-6.
    """
    d = r[None] + rho
    r2 = jnp.dot(r, r)
    d2 = jnp.sum(d * d, axis=-1)
    r1, d1 = jnp.sqrt(r2), jnp.sqrt(d2)
    r_minus_d = -(2 * rho @ r + jnp.sum(rho * rho, axis=-1)) / (r1 + d1)
    cube_diff = r_minus_d * (r2 + r1 * d1 + d2)  # r^3 - d^3
    inv_cube_diff = cube_diff / (r2 * r1 * d2 * d1)  # 1/d^3 - 1/r^3
    return -mu * (rho / (d2 * d1)[:, None] + r[None, :] * inv_cube_diff[:, None])


def hub_inertia_about_centre(xi, scenario) -> float:
    """J3 + the undeformed beam's inertia about the hub centre A*, kg m^2: the attitude's
    diagonal entry of the mass matrix (closed form, section by section; no JAX)."""
    xi = np.asarray(xi, dtype=np.float64)
    r_h, length = float(scenario.hub_radius), float(scenario.beam_length)
    ends = r_h + length * np.arange(xi.size + 1) / xi.size
    moments = (ends[1:] ** 3 - ends[:-1] ** 3) / 3  # int (r_h + x)^2 dx over each section
    return float(scenario.hub_inertia) + float(scenario.density * scenario.area_ref) * float(
        xi @ moments
    )


def nominal_rigid_inertia(scenario) -> Float[Array, ""]:
    """I*, kg m^2: in-plane inertia of the rigid spacecraft with the uniform beam (xi = 1)
    about its mass centre. The uniform beam of mass M = rho A0 L has moments
    M (r_h + L/2) and M (r_h^2 + r_h L + L^2/3) about A* (no eigensolve)."""
    s = scenario
    beam = s.mass_per_length_ref * s.beam_length
    first = beam * (s.hub_radius + 0.5 * s.beam_length)
    second = beam * (s.hub_radius**2 + s.hub_radius * s.beam_length + s.beam_length**2 / 3)
    return s.hub_inertia + second - first**2 / (s.hub_mass + beam)


class PointKinematics(eqx.Module):
    """Beam points relative to A*, in hub axes, of either model (d = 2 in the orbit plane,
    3 in space): positions `rho` `(points, d)`, relative velocities `rho_dot` (d rho/dt
    in the hub frame), the partial velocities `partial` `(points, d, dof)` of their
    inertial velocity w.r.t. the generalized speeds (planar: v_A, dpsi, deta; 3-D: u_A,
    omega, deta), and `bias` `(points, d)`, the part of their inertial acceleration that
    does not depend on the generalized accelerations."""

    rho: Float[Array, "points d"]
    rho_dot: Float[Array, "points d"]
    partial: Float[Array, "points d dof"]
    bias: Float[Array, "points d"]
