"""[`csid_jax.PerformanceObjective`][]: the simulated J of a [`csid_jax.Scenario`][], its
adjoint gradient, its Gauss-Newton matrix and its exact Hessian, in the scaled design z."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._arguments import kind, real
from .._model import slew_check
from .._problem._objective import (
    AbstractObjective,
    EvaluationFailed,
    exact_hessian,
    first_call,
    register_scenario_objective,
)
from .._scenario._design import DesignLayout
from .._scenario._scenario import Scenario
from .._scenario._scenario_file import scenario_to_mapping
from .._solve._stiffness import solve_failure, start_failure
from .._structure._fea import beam_mass
from ._performance import cost_breakdown
from ._sensitivity import sensitivities


def _scaled_objective(z, scenario, step_budget=None):
    """`(J, num_steps)` at scaled design z; NaN J if the solve failed or ran out of budget."""
    terms = cost_breakdown(
        scenario.design.from_scaled(z), scenario, throw=False, step_budget=step_budget
    )
    return terms.total, terms.num_steps


def _scaled_sensitivities(z, scenario):
    layout = scenario.design
    gamma = layout.from_scaled(z)
    out = sensitivities(gamma, scenario, jnp.diag(layout.scale_jacobian(gamma)), throw=False)
    return out.value, out.gradient, out.gauss_newton, out.num_steps


def _scaled_exact_hessian(z, scenario):
    """`(J, dJ/dz, d^2J/dz^2, num_steps)` ([`exact_hessian`][] of the simulated J)."""
    return exact_hessian(lambda x: _scaled_objective(x, scenario), z)


_value = eqx.filter_jit(_scaled_objective)
_value_grad_exact_hessian = eqx.filter_jit(_scaled_exact_hessian)
_value_grad_hessian = eqx.filter_jit(_scaled_sensitivities)
_value_and_grad = eqx.filter_jit(jax.value_and_grad(_scaled_objective, has_aux=True))
_slew_check = eqx.filter_jit(slew_check)

# |log G| beyond this is a gain of 5e21 or 2e-22: surely not a scaled start of the simulation.
LOG_GAIN_LIMIT = 50.0


class PerformanceObjective(AbstractObjective):
    """The performance index J of the simulated manoeuvre of `scenario`
    ([`csid_jax.cost_breakdown`][]), its adjoint gradient and its Gauss-Newton matrix
    ([`csid_jax.sensitivities`][]), in the scaled design z.

    **Arguments:**

    - `scenario`: the [`csid_jax.Scenario`][] J is evaluated on.
    - `trial_step_factor`: J-only evaluations (the line searches' trial designs) get a
        step budget of this many times the steps of the last design whose gradient was
        evaluated (the last accepted one), capped by `Scenario.max_steps`: a trial that
        would need more is a failure, so it costs at most about that many solves instead
        of running to `max_steps`. `None`: no budget below `max_steps`. The budget is
        traced: it never recompiles.
    """

    def __init__(self, scenario: Scenario, *, trial_step_factor: float | None = 2.0):
        if not isinstance(scenario, Scenario):
            raise TypeError(
                "PerformanceObjective: scenario must be a csid_jax.Scenario (cj.Scenario(...), or "
                f"cj.load_scenario(path) for a TOML file), got {kind(scenario)}."
            )
        factor = None if trial_step_factor is None else real(trial_step_factor)
        if trial_step_factor is not None and not (
            factor is not None and factor >= 1 and math.isfinite(factor)
        ):
            raise ValueError(
                f"PerformanceObjective.trial_step_factor must be a finite number >= 1 or None, got {trial_step_factor!r}."
            )
        self.scenario = scenario
        self.trial_step_factor = trial_step_factor
        self.reference_steps: int | None = None  # steps of the last gradient evaluation

    @property
    def design(self) -> DesignLayout:
        return self.scenario.design

    def step_budget(self) -> int:
        """The step budget of the next J-only evaluation (see `trial_step_factor`)."""
        limit = self.scenario.max_steps
        if self.trial_step_factor is None or self.reference_steps is None:
            return limit
        return min(limit, math.ceil(self.trial_step_factor * self.reference_steps))

    def _check_solved(self, z, f, steps, limit: int) -> None:
        """Raise `EvaluationFailed` saying why, if the solve of `z` failed (J not finite)."""
        if not math.isfinite(float(f)):
            gamma = self.design.from_scaled(np.asarray(z, dtype=np.float64))
            raise EvaluationFailed(solve_failure(gamma, self.scenario, int(steps), limit))

    def _call(self, what: str, function, *args):
        return first_call(self.progress, what, self.scenario, function, *args)

    def value(self, z):
        budget = self.step_budget()
        f, steps = self._call(
            "J", _value, jnp.asarray(z), self.scenario, jnp.asarray(budget, dtype=jnp.int32)
        )
        if not math.isfinite(float(f)) and int(steps) >= budget:
            if budget < self.scenario.max_steps:
                raise EvaluationFailed(
                    f"step budget: the solve needed more than {budget} steps "
                    f"({self.trial_step_factor:g} x the {self.reference_steps} of the last accepted design)"
                )
        self._check_solved(z, f, steps, budget)
        return f

    def value_and_grad(self, z) -> tuple:
        (f, steps), g = self._call(
            "the gradient of J", _value_and_grad, jnp.asarray(z), self.scenario
        )
        self._check_solved(z, f, steps, self.scenario.max_steps)
        self.reference_steps = int(steps)
        return f, g

    def value_grad_hessian(self, z) -> tuple:
        """`(J, dJ/dz, Gauss-Newton matrix in z)` from one forward-sensitivity solve."""
        f, g, h, steps = self._call(
            "the sensitivities of J", _value_grad_hessian, jnp.asarray(z), self.scenario
        )
        self._check_solved(z, f, steps, self.scenario.max_steps)
        self.reference_steps = int(steps)
        return f, g, h

    def value_grad_exact_hessian(self, z) -> tuple:
        """`(J, dJ/dz, d^2J/dz^2)`, the exact Hessian in z of the discrete solution."""
        f, g, h, steps = self._call(
            "the Hessian of J", _value_grad_exact_hessian, jnp.asarray(z), self.scenario
        )
        self._check_solved(z, f, steps, self.scenario.max_steps)
        self.reference_steps = int(steps)
        return f, g, h

    def beam_mass(self, xi) -> float:
        """M_B of areas `xi`, kg ([`csid_jax.beam_mass`][])."""
        return float(beam_mass(jnp.asarray(xi), self.scenario))

    def identity(self) -> dict:
        """`{"scenario": every field of the scenario}`."""
        return {"scenario": scenario_to_mapping(self.scenario)}

    def start_failure(self, z) -> str | None:
        """Log-gains beyond +-50 (physical gains passed as log-gains, say), or a design
        whose solve is surely too stiff to finish (see `_stiffness.start_failure`)."""
        log_gains = self.design.gains(np.asarray(z, dtype=np.float64))
        if np.any(np.abs(log_gains) > LOG_GAIN_LIMIT):
            return (
                f"its log-gains log G must lie within +-{LOG_GAIN_LIMIT:g} (gains e^+-{LOG_GAIN_LIMIT:g}), "
                f"got {log_gains}"
            )
        return start_failure(
            self.design.from_scaled(np.asarray(z, dtype=np.float64)), self.scenario
        )

    def slew(self, gamma) -> dict | None:
        """[`csid_jax.slew_check`][] of `gamma` as a dict; None if the check fails."""
        try:
            return _slew_check(jnp.asarray(gamma), self.scenario).to_dict()
        except Exception:  # a design J could evaluate but the check cannot: say nothing wrong
            return None


register_scenario_objective(PerformanceObjective)
