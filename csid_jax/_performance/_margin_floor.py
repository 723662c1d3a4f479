"""[`csid_jax.MarginFloor`][]: J plus a penalty on the closed loop's damping ratios and
phase margins below a floor, for the optimizers that take any objective."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp

from .._scenario._scenario import Scenario
from .._solve._linearize import linearize
from ._objective import PerformanceObjective


def _shortfalls(z, scenario, min_damping, min_phase_margin, above, min_gain_margin=None):
    """`(modes + axes [+ axes],)`: max(0, floor - value) of each damping ratio of a mode
    above `above` rad/s, of each axis' phase margin over `min_phase_margin` (deg, scaled
    to a ratio) and of each axis' gain margin in dB over `min_gain_margin` (dB, scaled to
    a ratio), at the initial state."""
    lin = linearize(scenario.design.from_scaled(z), scenario, "initial")
    fast = lin.frequencies > above
    out = [jnp.where(fast, jnp.maximum(0.0, min_damping - lin.damping_ratios), 0.0)]
    if min_phase_margin is not None or min_gain_margin is not None:
        margins = lin.margins()
    if min_phase_margin is not None:
        margin = margins.phase_margin
        out.append(jnp.maximum(0.0, (min_phase_margin - margin) / min_phase_margin))
    if min_gain_margin is not None:
        # No phase crossover: an infinite gain margin, no shortfall (and no NaN gradient).
        finite = jnp.isfinite(margins.gain_margin)
        decibels = 20 * jnp.log10(jnp.where(finite, margins.gain_margin, 1.0))
        short = jnp.maximum(0.0, (min_gain_margin - decibels) / min_gain_margin)
        out.append(jnp.where(finite, short, 0.0))
    return jnp.concatenate(out)


_shortfall_values = eqx.filter_jit(_shortfalls)


@eqx.filter_jit
def _penalty_and_jacobian(z, scenario, floors):
    """`(shortfalls, their Jacobian in z)`."""
    residuals = lambda x: _shortfalls(x, scenario, *floors)  # noqa: E731
    return residuals(z), jax.jacfwd(residuals)(z)


class MarginFloor(PerformanceObjective):
    """J + w/2 |r|^2 with r the closed loop's shortfalls below its floors, linearized at
    the initial state ([`csid_jax.linearize`][] with `at="initial"`, an equilibrium where
    the spacecraft starts at rest; no solve):

    - max(0, `min_damping` - zeta) for each eigenvalue faster than `above` rad/s (a
      complex pair counts twice);
    - max(0, (`min_phase_margin` - PM) / `min_phase_margin`) for each axis of the
      attitude loop broken at the hub torque (deg; None: no phase-margin floor);
    - max(0, (`min_gain_margin` - GM) / `min_gain_margin`) for each axis' gain margin GM
      in dB (None: no gain-margin floor; an axis with no phase crossover, an infinite
      gain margin, has none).

    **Why a penalty.** The projected optimizers project onto the areas' box and mass
    equality, which are convex and cheap to project onto. A damping ratio or a margin is
    a nonconvex function of every design variable, with no projection to take. The
    quadratic exterior penalty keeps J smooth where the floors hold (r = 0 there, so J
    and its optimum are unchanged). Where a floor binds, the optimum violates it by
    about |dJ/dz| / (w |dr/dz|^2), which shrinks as `weight` w grows. Its Gauss-Newton
    matrix is w Dr^T Dr, added to J's: [`csid_jax.ProjectedGaussNewton`][] takes it as
    it takes J.

    `weight` w is in J's units. Take it large against J's own scale: 1e3 J0, say. The
    exact Hessian is not offered ([`csid_jax.ProjectedNewton`][] refuses it).
    """

    def __init__(
        self,
        scenario: Scenario,
        min_damping: float = 0.05,
        *,
        min_phase_margin: float | None = None,
        min_gain_margin: float | None = None,
        above: float = 0.1,
        weight: float = 1e3,
        trial_step_factor: float | None = 2.0,
    ):
        super().__init__(scenario, trial_step_factor=trial_step_factor)
        for name, value in (("min_damping", min_damping), ("above", above), ("weight", weight)):
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float)
                or not math.isfinite(value)
                or value < 0
            ):
                raise ValueError(f"MarginFloor.{name} must be a finite number >= 0, got {value!r}.")
        if min_phase_margin is not None and (
            isinstance(min_phase_margin, bool)
            or not isinstance(min_phase_margin, int | float)
            or not 0 < min_phase_margin < 180
        ):
            raise ValueError(
                f"MarginFloor.min_phase_margin must be None or a number of degrees in (0, 180), got {min_phase_margin!r}."
            )
        if min_gain_margin is not None and (
            isinstance(min_gain_margin, bool)
            or not isinstance(min_gain_margin, int | float)
            or not 0 < min_gain_margin < math.inf
        ):
            raise ValueError(
                f"MarginFloor.min_gain_margin must be None or a positive number of dB, got {min_gain_margin!r}."
            )
        self.min_gain_margin = None if min_gain_margin is None else float(min_gain_margin)
        self.min_damping = float(min_damping)
        self.min_phase_margin = None if min_phase_margin is None else float(min_phase_margin)
        self.above = float(above)
        self.weight = float(weight)

    def _floors(self) -> tuple:
        return (self.min_damping, self.min_phase_margin, self.above, self.min_gain_margin)

    def shortfalls(self, z):
        """r `(modes + axes,)` at scaled design `z` (zero where every floor holds)."""
        return _shortfall_values(jnp.asarray(z), self.scenario, *self._floors())

    def _penalty(self, z):
        r, jac = _penalty_and_jacobian(jnp.asarray(z), self.scenario, self._floors())
        return 0.5 * self.weight * r @ r, self.weight * jac.T @ r, self.weight * jac.T @ jac

    def value(self, z):
        # J-only (a line search's trial): the shortfalls without their Jacobian.
        r = self.shortfalls(z)
        return super().value(z) + 0.5 * self.weight * r @ r

    def value_and_grad(self, z) -> tuple:
        f, g = super().value_and_grad(z)
        p, dp, _ = self._penalty(z)
        return f + p, g + dp

    def value_grad_hessian(self, z) -> tuple:
        f, g, h = super().value_grad_hessian(z)
        p, dp, hp = self._penalty(z)
        return f + p, g + dp, h + hp

    def value_grad_exact_hessian(self, z) -> tuple:
        raise NotImplementedError(
            "MarginFloor offers no exact Hessian: use csid_jax.ProjectedGaussNewton or ProjectedBFGS."
        )

    def identity(self) -> dict:
        """The scenario's fields and the floors (a resumed run must have the same)."""
        return {
            **super().identity(),
            "margin_floor": {
                "min_damping": self.min_damping,
                "min_phase_margin": self.min_phase_margin,
                "min_gain_margin": self.min_gain_margin,
                "above": self.above,
                "weight": self.weight,
            },
        }
