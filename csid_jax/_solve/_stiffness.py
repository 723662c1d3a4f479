"""Why a solve failed: a design too stiff for the explicit solver (huge gains, tiny areas)
told apart from a step limit that is itself too small, and from a non-finite state.

An explicit Runge-Kutta step h is stable only while h lambda lies in the method's region
of absolute stability for every eigenvalue lambda of the vector field's Jacobian, so a
solve over [0, t_f] takes at least t_f rho / r steps, rho the Jacobian's spectral radius
and r the region's largest radius. rho is taken at t = 0 (the feedback and the beam are
nearly linear, so it barely changes along the manoeuvre). An adaptive solve takes more
steps than this bound (docs/ gives the measured ratio).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._model import attitude_inertia, closed_loop, initial_state
from .._scenario._scenario import Scenario

STABILITY_RADIUS = {"dopri8": 5.51, "tsit5": 3.55, "dopri5": 3.40}
"""The largest |z| with |R(z)| <= 1, R the stability function of each `Scenario.solver`
(from diffrax's Butcher tableaux; tests/test_bad_inputs.py recomputes them)."""

STIFF_RATIO = 100.0
"""A design is too stiff when its fastest closed-loop rate exceeds this many times the
highest kept natural frequency of its beam: the feedback, not the structure, sets the step."""


class Stiffness(NamedTuple):
    """`rate`: spectral radius of the closed loop's Jacobian at t = 0, 1/s; `beam_rate`:
    the beam's highest kept natural frequency, rad/s; `min_steps`: the steps an explicit
    solve over t_final needs at least."""

    rate: float
    beam_rate: float
    min_steps: int

    @property
    def stiff(self) -> bool:
        """Whether the feedback makes the loop more than `STIFF_RATIO` times faster than the beam."""
        return self.rate > STIFF_RATIO * self.beam_rate


@eqx.filter_jit
def _jacobian(gamma, scenario: Scenario):
    field = closed_loop(gamma, scenario)
    jacobian = jax.jacfwd(lambda y: field(jnp.zeros(()), y, None))(initial_state(scenario))
    return jacobian, field.fastest_mode()


def stiffness(gamma, scenario: Scenario) -> Stiffness:
    """The `Stiffness` of design `gamma` (physical units) in a concrete `scenario`."""
    jacobian, beam_rate = _jacobian(jnp.asarray(gamma, dtype=jnp.float64), scenario)
    if not np.all(np.isfinite(np.asarray(jacobian))):
        raise FloatingPointError("the vector field's Jacobian at t = 0 is not finite")
    rate = float(np.max(np.abs(np.linalg.eigvals(np.asarray(jacobian)))))
    steps = float(scenario.t_final) * rate / STABILITY_RADIUS[scenario.solver]
    return Stiffness(rate, float(beam_rate), math.ceil(steps) if math.isfinite(steps) else 2**62)


def _design(gamma, scenario: Scenario) -> str:
    gamma = np.asarray(gamma, dtype=np.float64)
    gains = ", ".join(f"{g:.3g}" for g in scenario.design.gains(gamma))
    return f"gains G = [{gains}], smallest area ratio {np.min(scenario.design.areas(gamma)):.3g}"


def _limit_message(s: Stiffness, gamma, scenario: Scenario, limit: int, reached: str) -> str:
    if s.stiff and s.min_steps > limit:
        return (
            f"{reached} its step limit, {limit} steps, because the design is too stiff for the explicit "
            f"solver: its fastest closed-loop rate, {s.rate:.3g} 1/s ({s.rate / s.beam_rate:.3g} times the "
            f"beam's highest kept mode), needs at least {s.min_steps} steps over t_final. Huge gains or tiny "
            f"areas make the explicit solver take tiny steps ({_design(gamma, scenario)}); a "
            "larger max_steps would only take longer"
        )
    if s.stiff:  # stability alone fits in the limit, but the rates are far beyond the beam's
        return (
            f"{reached} its step limit, {limit} steps (Scenario.max_steps = {scenario.max_steps}), most likely "
            f"because the design is stiff: its fastest closed-loop rate, {s.rate:.3g} 1/s, is {s.rate / s.beam_rate:.3g} "
            f"times the beam's highest kept mode, so the explicit solver takes tiny steps (at least {s.min_steps} "
            f"for stability alone; accuracy asks more). Check the design first "
            f"({_design(gamma, scenario)}): huge gains or tiny areas; a larger max_steps only helps "
            "a design that is meant to be this stiff"
        )
    return (
        f"{reached} its step limit, {limit} steps (Scenario.max_steps = {scenario.max_steps}), before "
        f"t_final = {float(scenario.t_final):g} s; the design is not too stiff (it needs at least {s.min_steps} "
        f"steps for the solver's stability), so increase Scenario.max_steps, or loosen rtol = "
        f"{float(scenario.rtol):g} and atol = {float(scenario.atol):g}"
    )


def step_limit_failure(gamma, scenario: Scenario, limit: int) -> str:
    """Why a solve of `gamma` reached its step `limit`: a design too stiff for the explicit
    solver, or a limit too small for a sound design. One sentence, no prefix."""
    try:
        s = stiffness(gamma, scenario)
    except FloatingPointError:
        return (
            f"the solve reached its step limit, {limit} steps, before t_final: the dynamics are not finite at "
            "t = 0 (a NaN or inf, or values so large they overflow: check the initial state and the design), "
            "so every step was rejected"
        )
    except Exception:  # a design the vector field refuses: say only what happened
        return f"the solve reached its step limit, {limit} steps, before t_final"
    return _limit_message(s, gamma, scenario, limit, "the solve reached")


def solve_failure(gamma, scenario: Scenario, steps: int, limit: int) -> str:
    """Why a solve of `gamma` that made `steps` steps under a step `limit` failed."""
    if steps >= limit:
        return step_limit_failure(gamma, scenario, limit)
    return f"the solve failed after {steps} steps: its state became non-finite (NaN or inf)"


def start_failure(gamma, scenario: Scenario) -> str | None:
    """Why a solve of `gamma` surely cannot finish within `Scenario.max_steps`, from the hub
    feedback alone (numpy, no compile), or None. The attitude loop's fastest rate is at
    least G2 / M and sqrt(G1 / M) (M the attitude's mass-matrix entry; e^T M^-1 e >= 1 /
    e^T M e) once these gains dominate, which they must for the bound to bind."""
    gamma = np.asarray(gamma, dtype=np.float64)
    inertia = attitude_inertia(scenario.design.areas(gamma), scenario)
    g1, g2 = scenario.design.gains(gamma)[:2]  # the attitude gains
    rate = max(g2 / inertia, math.sqrt(max(g1, 0.0) / inertia))
    steps = float(scenario.t_final) * rate / STABILITY_RADIUS[scenario.solver]
    if not steps > scenario.max_steps:
        return None
    return (
        f"the design is too stiff for the explicit solver: its attitude feedback (G1 = {g1:.3g} N m/rad, "
        f"G2 = {g2:.3g} N m s/rad on {inertia:.4g} kg m^2 about the hub centre) has a rate of {rate:.3g} 1/s, so "
        f"a solve over t_final = {float(scenario.t_final):g} s needs at least {steps:.3g} steps, more than "
        f"Scenario.max_steps = {scenario.max_steps}"
    )
