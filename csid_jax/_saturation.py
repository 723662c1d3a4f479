"""Actuators that saturate: the applied torque or force of a commanded one, smoothly."""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

DEFAULT_SATURATION_WIDTH = 0.05
"""`Scenario.saturation_width`'s default: the blend spans 5 % of the limit on either side."""


def saturate(
    command: Float[Array, "*axes"], limit: Float[Array, "*axes"], width: Float[Array, ""]
) -> Float[Array, "*axes"]:
    """The value an actuator of limit `limit` (> 0) applies for `command`, each component
    on its own (units of `command`).

    With h = `width` * `limit` (`width` in [0, 1)): the command itself where
    |command| <= limit - h, the limit (with the command's sign) where |command| >=
    limit + h, and between them the quadratic blend s - (s - limit + h)^2 / (4 h) of s =
    |command|, whose value and slope meet both sides. So the function is continuously
    differentiable (its slope falls linearly from 1 to 0 across the band), never exceeds
    the limit, is exact below limit - h (a command that stays there is applied bit for
    bit) and differs from the hard clip by at most h / 4 (at |command| = limit). `width
    = 0` is the hard clip. Chosen over tanh or a softplus because those change every
    command, however small, and have no band outside which they are exact.
    """
    size = jnp.abs(command)
    band = width * limit
    lower, upper = limit - band, limit + band
    safe_band = jnp.where(band > 0, band, 1.0)  # width 0: the blend is never selected
    blend = size - (size - lower) ** 2 / (4 * safe_band)
    # The command itself below the band (not sign * |command|, whose slope JAX takes as
    # 0 at a zero command: the linearization about a rest state would lose the feedback).
    outside = jnp.sign(command) * jnp.where(size >= upper, limit, blend)
    return jnp.where(size <= lower, command, outside)


class ActuatorLimits(eqx.Module):
    """A closed loop's actuator limits: the hub torque's `torque` (N m, one per hub axis in
    the 3-D models), the tip force's `force` (N, each component) and the saturation
    `width` (`Scenario.saturation_width`). `None`: that actuator is ideal."""

    torque: Float[Array, "*axes"] | None = None
    force: Float[Array, ""] | None = None
    width: Float[Array, ""] | None = None

    @classmethod
    def of(cls, scenario) -> ActuatorLimits:
        """The limits of `scenario` (its `torque_limit`, `force_limit`, `saturation_width`)."""
        torque, force = scenario.torque_limit, scenario.force_limit
        if torque is None and force is None:
            return cls()  # ideal: no leaf, the closed loop as without limits
        return cls(torque, force, scenario.saturation_width)

    def applied(self, torque, t_rb, force):
        """`(T, T_rb, F)` applied for the commanded `(T, T_rb, F)`."""
        if self.torque is not None:
            torque = saturate(torque, self.torque, self.width)
        if self.force is not None:
            force = saturate(force, self.force, self.width)
        return torque, t_rb, force
