"""Optimizers for the design problem, one interface, resumable state.

All work on scaled variables z = [xi_1..xi_n, log G1..log G4]: the areas are O(1) and the
gains span four decades. The areas are kept feasible by the exact projection of a
[`csid_jax.ConstraintSet`][]; the gains are unconstrained (and positive by construction).
A [`csid_jax.Problem`][] binds J, its derivatives, the scaling and the projection; every
optimizer has the shape of [`csid_jax.AbstractOptimizer`][] (`init`, `step`,
`terminate`) and ends with a [`csid_jax.StopReason`][].

- [`csid_jax.ProjectedGaussNewton`][]: the two-metric projection with the Gauss-Newton
    matrix from forward sensitivities plus a secant correction; the sweep's default on
    CU, CC and UC.
- [`csid_jax.SpectralProjectedGradient`][]: projected gradient with Barzilai-Borwein steps
    and a non-monotone Armijo line search (Birgin, Martinez and Raydan, 2000).
- [`csid_jax.ProjectedBFGS`][]: projected quasi-Newton with an epsilon-active set.
- [`csid_jax.PaperDescent`][]: the paper's normalised gradient descent, Eq. 11.
- [`csid_jax.OptaxProjected`][]: any optax transform followed by the projection.

An optimizer's state is a dict of JSON-serialisable values, so a run can be checkpointed
and resumed to the bit. One line search (`_armijo_backtrack`) serves the first three, one
retry rule (`_retry_halving`) the last two.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import re
import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import optax

from ._constraints import ConstraintSet
from ._fea import beam_mass
from ._performance import cost_breakdown
from ._scenario import Scenario
from ._scenario_file import scenario_to_mapping
from ._sensitivity import sensitivities
from ._slew import SlewCheck, slew_check
from ._stiffness import solve_failure, start_failure


def to_scaled(gamma, n_sections: int) -> np.ndarray:
    """gamma = [xi, G] -> z = [xi, log G]."""
    gamma = np.asarray(gamma, dtype=np.float64)
    if np.any(gamma[n_sections:] <= 0):
        raise ValueError("Gains must be positive to be optimised in log variables.")
    return np.concatenate([gamma[:n_sections], np.log(gamma[n_sections:])])


def from_scaled(z, n_sections: int):
    """z = [xi, log G] -> gamma = [xi, G] (works on numpy and JAX arrays)."""
    xp = jnp if isinstance(z, jax.Array) else np
    return xp.concatenate([z[:n_sections], xp.exp(z[n_sections:])])


def _scaled_objective(z, scenario, step_budget=None):
    """`(J, num_steps)` at scaled design z; NaN J if the solve failed or ran out of budget."""
    terms = cost_breakdown(from_scaled(z, scenario.n_sections), scenario, throw=False, step_budget=step_budget)
    return terms.total, terms.num_steps


def _scaled_sensitivities(z, scenario):
    n = scenario.n_sections
    gamma = from_scaled(z, n)
    d_gamma_dz = jnp.concatenate([jnp.ones(n), gamma[n:]])
    out = sensitivities(gamma, scenario, jnp.diag(d_gamma_dz), throw=False)
    return out.value, out.gradient, out.gauss_newton, out.num_steps


_value = eqx.filter_jit(_scaled_objective)
_value_grad_hessian = eqx.filter_jit(_scaled_sensitivities)
_project = eqx.filter_jit(lambda constraint, xi: constraint.project(xi))
_value_and_grad = eqx.filter_jit(jax.value_and_grad(_scaled_objective, has_aux=True))


# Largest finite log of a float64: a gain exp(z) past it overflows to inf.
_LOG_MAX = math.log(np.finfo(np.float64).max)


def _describe(error: Exception) -> str:
    """One line naming an exception: JAX wraps a check that raised inside a compiled
    function in a runtime error whose message holds the original `Type: message` line."""
    lines = [line.strip() for line in str(error).splitlines() if line.strip()]
    inner = [line for line in lines if re.match(r"^[\w.]*(Error|Exception): ", line)]
    if not inner:
        return f"{type(error).__name__}: {lines[0] if lines else ''}"
    name, message = inner[-1].split(": ", 1)
    return f"{name.rsplit('.', 1)[-1].lstrip('_')}: {message}"


class _BudgetSpent(Exception):
    """A trial design's solve ran out of its step budget."""


class _SolveFailed(Exception):
    """A solve failed; the message says why (see `_stiffness.solve_failure`)."""


def _kind(value) -> str:
    """`type name value` for a message, the value's repr cut short."""
    text = repr(value)
    return f"{type(value).__name__} {text if len(text) <= 60 else text[:57] + '...'}"


class Problem:
    """min J(z) over the scaled design z with the areas in a constraint set.

    Counts evaluations (`n_values`, `n_gradients`). Any failure of an evaluation (a
    non-finite design, a check that raises, a failed simulation) is a value of +inf,
    counted in `n_failures`, described in `last_failure` and listed in `failures`, never
    an exception: the optimizers treat it as a rejected trial.

    **Arguments:**

    - `scenario`: the [`csid_jax.Scenario`][] J is evaluated on.
    - `constraint`: the feasible set of the areas, a [`csid_jax.ConstraintSet`][] (or any
        object with its `project`, `bounds` and `mass_fixed`; see the docs' "Extending").
    - `trial_step_factor`: J-only evaluations (the line searches' trial designs) get a
        step budget of this many times the steps of the last design whose gradient was
        evaluated (the last accepted one), capped by `Scenario.max_steps`: a trial that
        would need more is a failure, so it costs at most about that many solves instead
        of running to `max_steps`. `None`: no budget below `max_steps`. The budget is
        traced: it never recompiles.
    - `value`, `value_and_grad`, `value_grad_hessian`: replace J and its derivatives in
        z (for tests and custom models): `value(z) -> J`, `value_and_grad(z) -> (J, g)`,
        `value_grad_hessian(z) -> (J, g, H)`.
    """

    def __init__(
        self,
        scenario: Scenario,
        constraint: ConstraintSet,
        value: Callable | None = None,
        value_and_grad: Callable | None = None,
        value_grad_hessian: Callable | None = None,
        *,
        trial_step_factor: float | None = 2.0,
    ):
        custom = [f for f in (value, value_and_grad, value_grad_hessian) if f is not None]
        if not isinstance(scenario, Scenario):
            n = getattr(scenario, "n_sections", None)
            if not custom or isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
                raise TypeError(
                    "Problem: scenario must be a csid_jax.Scenario (cj.Scenario(...), or cj.load_scenario(path) "
                    f"for a TOML file), got {_kind(scenario)}"
                    + (". A stand-in for custom value functions needs an int n_sections >= 1." if custom else ".")
                )
        if isinstance(constraint, str) or not callable(getattr(constraint, "project", None)):
            hint = f"cj.ConstraintSet({constraint!r})" if isinstance(constraint, str) else "cj.ConstraintSet('CU')"
            raise TypeError(
                f"Problem: constraint must be a csid_jax.ConstraintSet (e.g. {hint}) or an object with "
                f"project(xi), bounds() and mass_fixed; got {_kind(constraint)}."
            )
        for name, f in (("value", value), ("value_and_grad", value_and_grad), ("value_grad_hessian", value_grad_hessian)):
            if f is not None and not callable(f):
                raise TypeError(f"Problem: {name} must be a function of z or None, got {_kind(f)}.")
        factor = None if trial_step_factor is None else _real(trial_step_factor)
        if trial_step_factor is not None and not (factor is not None and factor >= 1 and math.isfinite(factor)):
            raise ValueError(f"Problem.trial_step_factor must be a finite number >= 1 or None, got {trial_step_factor!r}.")
        self.scenario = scenario
        self.constraint = constraint
        self.n_sections = int(scenario.n_sections)
        self.simulated = not custom  # J and its derivatives from the simulation of `scenario`
        self.trial_step_factor = trial_step_factor
        self.reference_steps: int | None = None  # steps of the last gradient evaluation
        self._value = value or self._simulated_value
        self._value_and_grad = value_and_grad or self._simulated_value_and_grad
        self._value_grad_hessian = value_grad_hessian or self._simulated_value_grad_hessian
        self.n_values = 0
        self.n_gradients = 0
        self.n_failures = 0
        self.last_failure: str | None = None
        self.failures: list[str] = []

    def beam_mass(self, xi) -> float | None:
        """M_B of areas `xi`, kg ([`csid_jax.beam_mass`][]; None for a stand-in scenario
        that is not a [`csid_jax.Scenario`][])."""
        if not isinstance(self.scenario, Scenario):
            return None
        return float(beam_mass(jnp.asarray(xi), self.scenario))

    def step_budget(self) -> int:
        """The step budget of the next J-only evaluation (see `trial_step_factor`)."""
        limit = self.scenario.max_steps
        if self.trial_step_factor is None or self.reference_steps is None:
            return limit
        return min(limit, math.ceil(self.trial_step_factor * self.reference_steps))

    def _simulated_value(self, z):
        budget = self.step_budget()
        f, steps = _value(jnp.asarray(z), self.scenario, jnp.asarray(budget, dtype=jnp.int32))
        if not math.isfinite(float(f)) and int(steps) >= budget:
            if budget < self.scenario.max_steps:
                raise _BudgetSpent(
                    f"step budget: the solve needed more than {budget} steps "
                    f"({self.trial_step_factor:g} x the {self.reference_steps} of the last accepted design)"
                )
        self._check_solved(z, f, steps, budget)
        return f

    def _check_solved(self, z, f, steps, limit: int) -> None:
        """Raise `_SolveFailed` saying why, if the solve of `z` failed (J not finite)."""
        if not math.isfinite(float(f)):
            gamma = from_scaled(np.asarray(z, dtype=np.float64), self.n_sections)
            raise _SolveFailed(solve_failure(gamma, self.scenario, int(steps), limit))

    def _simulated_value_and_grad(self, z):
        (f, steps), g = _value_and_grad(jnp.asarray(z), self.scenario)
        self._check_solved(z, f, steps, self.scenario.max_steps)
        self.reference_steps = int(steps)
        return f, g

    def _simulated_value_grad_hessian(self, z):
        f, g, h, steps = _value_grad_hessian(jnp.asarray(z), self.scenario)
        self._check_solved(z, f, steps, self.scenario.max_steps)
        self.reference_steps = int(steps)
        return f, g, h

    def project(self, z) -> np.ndarray:
        """`z` with its areas projected onto `constraint` (the nearest feasible point), the
        log-gains unchanged."""
        z = np.asarray(z, dtype=np.float64)
        xi = np.asarray(_project(self.constraint, jnp.asarray(z[: self.n_sections])))
        return np.concatenate([xi, z[self.n_sections :]])

    def _fail(self, why: str) -> None:
        self.n_failures += 1
        self.last_failure = why
        self.failures.append(why)

    def _evaluate(self, function, z):
        """`function(z)`, or None (a counted failure) if z or the evaluation is not usable."""
        z = np.asarray(z, dtype=np.float64)
        areas, log_gains = z[: self.n_sections], z[self.n_sections :]
        if not np.all(np.isfinite(areas)):
            self._fail("non-finite design: an area ratio xi is NaN or inf")
            return None
        if not np.all(np.isfinite(log_gains)):
            self._fail("non-finite design: a log-gain log G is NaN or inf")
            return None
        if np.any(log_gains >= _LOG_MAX):
            self._fail("non-finite design (a gain exp(log G) overflows)")
            return None
        try:
            return function(z)
        except (_BudgetSpent, _SolveFailed) as error:
            self._fail(str(error))
            return None
        except Exception as error:  # an eqx.error_if check, an XLA runtime error, ...
            self._fail(_describe(error))
            return None

    def value(self, z) -> float:
        """J at `z`, counted in `n_values`; `inf` if the evaluation failed."""
        self.n_values += 1
        out = self._evaluate(self._value, z)
        if out is None:
            return math.inf
        f = float(out)
        if not math.isfinite(f):
            self._fail("non-finite J (failed simulation)")
            return math.inf
        return f

    def value_and_grad(self, z):
        """`(J, dJ/dz)`, counted in `n_gradients`; `(inf, NaN array)` if the evaluation failed."""
        self.n_gradients += 1
        out = self._evaluate(self._value_and_grad, z)
        if out is None:
            return math.inf, np.full(np.shape(z), np.nan)
        f, g = float(out[0]), np.asarray(out[1], dtype=np.float64)
        if not (math.isfinite(f) and np.all(np.isfinite(g))):
            self._fail("non-finite J or gradient (failed simulation)")
            return math.inf, np.full_like(g, np.nan)
        return f, g

    def value_grad_hessian(self, z):
        """`(J, dJ/dz, Gauss-Newton matrix in z)` from one forward-sensitivity solve
        ([`csid_jax.sensitivities`][]); counted as a gradient evaluation."""
        self.n_gradients += 1
        out = self._evaluate(self._value_grad_hessian, z)
        n = np.size(z)
        if out is None:
            return math.inf, np.full(n, np.nan), np.full((n, n), np.nan)
        f, g, h = float(out[0]), np.asarray(out[1], dtype=np.float64), np.asarray(out[2], dtype=np.float64)
        if not (math.isfinite(f) and np.all(np.isfinite(g)) and np.all(np.isfinite(h))):
            self._fail("non-finite J, gradient or Gauss-Newton matrix (failed simulation)")
            return math.inf, np.full(n, np.nan), np.full((n, n), np.nan)
        return f, g, h

    def projected_gradient_norm(self, z, g) -> float:
        """|P(z - g) - z|_inf: zero exactly at a KKT point of the constrained problem."""
        return float(np.max(np.abs(self.project(np.asarray(z) - g) - z)))


_RECORD_KEYS = ("optimizer", "iteration", "state", "history", "n_values", "n_gradients", "n_failures", "reason")


def _problem_identity(problem: Problem) -> dict:
    """What the problem is, as plain JSON: `n_sections`, the constraint set (its kind and
    values) and the scenario's fields (None for a stand-in scenario)."""
    constraint = problem.constraint
    if isinstance(constraint, ConstraintSet):
        values = {k: float(getattr(constraint, k)) for k in ("xi_min", "xi_max", "xi_floor", "area_sum")}
        described = {"type": "ConstraintSet", "label": constraint.label, **values}
    else:
        numbers = (int, float, np.ndarray, np.generic, jax.Array)
        leaves = [np.asarray(x).tolist() for x in jax.tree_util.tree_leaves(constraint) if isinstance(x, numbers)]
        described = {"type": type(constraint).__qualname__, "values": leaves}
    scenario = scenario_to_mapping(problem.scenario) if isinstance(problem.scenario, Scenario) else None
    return {"n_sections": problem.n_sections, "constraint": described, "scenario": scenario}


def _problem_differences(saved: dict, now: dict) -> list[str]:
    """`what: saved -> now` for each part of two problem identities that differs; a
    scenario field recorded on one side only (a field added since) is not compared."""
    out = []
    for key in ("n_sections", "constraint"):
        if saved.get(key) != now[key]:
            out.append(f"{key}: {saved.get(key)} -> {now[key]}")
    before, after = saved.get("scenario"), now["scenario"]
    if (before is None) != (after is None):
        out.append(f"scenario: {'a stand-in' if before is None else 'a Scenario'} -> {'a stand-in' if after is None else 'a Scenario'}")
    elif before is not None:
        out += [f"scenario.{k}: {before[k]!r} -> {after[k]!r}" for k in after if k in before and before[k] != after[k]]
    return out


def _check_run(problem, optimizer, z0, state, max_iter, gtol, callback, stop):
    """`(z0 as an array or None, max_iter as an int)`, or a clear error for what is wrong
    with `minimize`'s arguments, before anything is computed."""
    if not isinstance(problem, Problem):
        raise TypeError(
            f"minimize: problem must be a csid_jax.Problem, e.g. cj.Problem(scenario, cj.ConstraintSet('CU')); "
            f"got {_kind(problem)}."
        )
    if isinstance(optimizer, type | str):
        by_class = {cls: name for name, cls in OPTIMIZERS.items()}
        name = optimizer if isinstance(optimizer, str) else by_class.get(optimizer)
        what = f"the name {optimizer!r}" if isinstance(optimizer, str) else f"the class {optimizer.__name__}"
        make = f"cj.OPTIMIZERS[{name!r}]()" if name in OPTIMIZERS else "an instance, e.g. cj.ProjectedGaussNewton()"
        raise TypeError(
            f"minimize: optimizer must be an optimizer instance, got {what}; pass {make} (settings as its "
            f"arguments). cj.OPTIMIZERS maps the names {', '.join(map(repr, OPTIMIZERS))} to their classes."
        )
    missing = [m for m in ("name", "evaluate", "init", "step", "terminate") if not hasattr(optimizer, m)]
    if missing:
        raise TypeError(
            f"minimize: optimizer must be a csid_jax optimizer (see cj.AbstractOptimizer and cj.OPTIMIZERS), "
            f"got {_kind(optimizer)}, which has no {', '.join(missing)}."
        )
    max_iter = _count(max_iter, "minimize: max_iter", 0)
    tolerance = _real(gtol)
    if tolerance is None or not (math.isfinite(tolerance) and tolerance >= 0):
        raise ValueError(f"minimize: gtol must be a finite number >= 0, got {gtol!r}.")
    for name, f in (("callback", callback), ("stop", stop)):
        if f is not None and not callable(f):
            raise TypeError(f"minimize: {name} must be a function of the record or None, got {_kind(f)}.")
    if state is not None:
        _check_resume(problem, optimizer, state)
        return None, max_iter
    n = problem.n_sections
    scaled = f"cj.to_scaled(gamma, {n})"
    if z0 is None:
        raise ValueError(
            f"minimize needs z0, the scaled start [xi, log G] ({scaled} of a design gamma), or state, a record to resume."
        )
    try:
        z = np.asarray(z0, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"minimize: z0 must be an array of {n + 4} numbers, got {_kind(z0)}.") from None
    # A stand-in J (custom value functions) may have other variables after the areas.
    if z.ndim != 1 or (z.size != n + 4 if problem.simulated else z.size < n):
        raise ValueError(
            f"minimize: z0 must have shape ({n + 4},) = n_sections areas + 4 log-gains, got {z.shape}; "
            f"{scaled} scales a design gamma."
        )
    if not np.all(np.isfinite(z)):
        raise ValueError(f"minimize: z0 must be finite, got {z}.")
    if problem.simulated and np.any(np.abs(z[n:]) > _LOG_GAIN_LIMIT):  # a stand-in J may mean z otherwise
        raise ValueError(
            f"minimize: z0's last four entries are log-gains log G, which must lie within +-{_LOG_GAIN_LIMIT:g} "
            f"(gains e^+-{_LOG_GAIN_LIMIT:g}); got {z[n:]}. For a design gamma in physical units pass {scaled}."
        )
    return z, max_iter


# |log G| beyond this is a gain of 5e21 or 2e-22: surely not a scaled start of the simulation.
_LOG_GAIN_LIMIT = 50.0


def _check_start(problem: Problem, z) -> None:
    """Refuse a projected start whose solve surely cannot finish (see `_stiffness`)."""
    if not (problem.simulated and isinstance(problem.scenario, Scenario)):
        return
    why = start_failure(from_scaled(z, problem.n_sections), problem.scenario)
    if why is not None:
        raise ValueError(
            f"minimize: z0 is a design that cannot be solved: {why}. z0 is the scaled design [xi, log G], "
            f"gains exp(z0[{problem.n_sections}:]): for a design gamma in physical units pass "
            f"cj.to_scaled(gamma, {problem.n_sections})."
        )


def _check_resume(problem: Problem, optimizer, state) -> None:
    """Refuse a `state` that is not a record, is another optimizer's, or was saved under
    another problem (its `problem` entry; records without one resume as before)."""
    if not isinstance(state, dict):
        raise TypeError(f"minimize: state must be a record that minimize returned (or passed to its callback), got {_kind(state)}.")
    missing = [k for k in _RECORD_KEYS if k not in state]
    if missing:
        raise ValueError(
            f"minimize: state must be a record that minimize returned (or passed to its callback); it has no {', '.join(missing)}."
        )
    if state["optimizer"] != optimizer.name:
        raise ValueError(
            f"minimize: state is a record of the {state['optimizer']!r} optimizer, not of {optimizer.name!r}; resume it "
            f"with the optimizer that made it (cj.OPTIMIZERS[{state['optimizer']!r}]() for a built-in one)."
        )
    saved = state.get("problem")
    if saved is not None:
        differences = _problem_differences(saved, _problem_identity(problem))
        if differences:
            raise ValueError(
                "minimize: state was saved under another problem; resuming it here would mix two problems in one "
                "history. What differs (saved -> now): " + "; ".join(differences) + "."
            )


class StopReason(enum.StrEnum):
    """Why [`csid_jax.minimize`][] ended a run. A `str`: it equals, prints and saves as
    its value (case files hold the plain string)."""

    GRADIENT_TOLERANCE = "gradient tolerance"
    ITERATION_LIMIT = "iteration limit"
    LINE_SEARCH_FAILED = "line search failed"
    ACCEPTED_POINT_FAILED = "simulation failed at the accepted point"
    SIMULATION_FAILED = "simulation failed"
    NO_FINITE_MINIMIZER = "no finite minimizer: J falls along the mass ray"


class AbstractOptimizer:
    """The shape every optimizer has (as in optimistix): `init`, `step`, `terminate`
    over a state that is a JSON-serialisable dict holding at least the iterate `z`, its
    J `f` and gradient `g`, so a run can be checkpointed and resumed to the bit. J,
    its gradient and the projection come from the [`csid_jax.Problem`][] passed in;
    nothing here knows the scaling or the simulation.
    """

    name: str

    def evaluate(self, problem: Problem, z) -> tuple:
        """What the optimizer needs at an iterate: `(J, gradient, ...)`; by default
        `problem.value_and_grad(z)`. [`csid_jax.minimize`][] passes it to `init`."""
        return problem.value_and_grad(z)

    def init(self, problem: Problem, z, f, g) -> dict:
        """The state at the start, from the projected start `z` and `evaluate(z)`."""
        raise NotImplementedError

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        """One iteration: `(new state, None)`, or `(state, reason)` if no step was made."""
        raise NotImplementedError

    def terminate(self, problem: Problem, state: dict, gtol: float) -> StopReason | None:
        """Converged when the projected-gradient norm |P(z - g) - z|_inf <= `gtol`."""
        z, g = np.asarray(state["z"]), np.asarray(state["g"])
        return StopReason.GRADIENT_TOLERANCE if problem.projected_gradient_norm(z, g) <= gtol else None


def _floats(x):
    return [float(v) for v in np.asarray(x).ravel()]


def _real(value) -> float | None:
    """`float(value)` of a real number (Python, numpy or a JAX scalar); None for anything else."""
    if isinstance(value, bool | str):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def _check_positive(optimizer, *names: str, zero: bool = False) -> None:
    """Each setting `names` of `optimizer` a finite number > 0 (>= 0 with `zero`)."""
    for name in names:
        value = _real(getattr(optimizer, name))
        if value is None or not math.isfinite(value) or not (value >= 0 if zero else value > 0):
            raise ValueError(
                f"{type(optimizer).__name__}.{name} must be a finite number {'>= 0' if zero else '> 0'}, "
                f"got {getattr(optimizer, name)!r}."
            )


def _count(value, what: str, minimum: int = 1) -> int:
    """`value` as an int >= `minimum` (a numpy integer too, not a bool); **raises**
    `ValueError` naming `what`."""
    if isinstance(value, np.integer):
        value = int(value)
    if not isinstance(value, int) or isinstance(value, bool) or value < minimum:
        raise ValueError(f"{what} must be an int >= {minimum}, got {value!r}.")
    return value


def _check_count(optimizer, name: str, minimum: int = 1) -> None:
    """The setting `name` an int >= `minimum` (a numpy integer becomes an int)."""
    setattr(optimizer, name, _count(getattr(optimizer, name), f"{type(optimizer).__name__}.{name}", minimum))


def _check_armijo(optimizer) -> None:
    value = _real(optimizer.armijo)
    if value is None or not 0 < value < 1:
        raise ValueError(f"{type(optimizer).__name__}.armijo must lie in (0, 1), got {optimizer.armijo!r}.")


def _bounded(d, max_step: float):
    """`d` scaled down so no scaled variable changes by more than `max_step` (gains by more
    than a factor e^max_step): a long Barzilai-Borwein or quasi-Newton step cannot
    propose an overflowing design."""
    size = float(np.max(np.abs(d))) if np.size(d) else 0.0
    return d * (max_step / size) if size > max_step else d


def _armijo_backtrack(
    problem: Problem, z, g, reference: float, path, armijo: float, max_backtracks: int, evaluate=None
):
    """Halve t from 1 until J(path(t)) <= reference + armijo g.(path(t) - z).

    A failed simulation (inf) counts as a rejected trial. **Returns:** `(z_new, J, grad,
    ...)` at the accepted point (`evaluate(z_new)`, default `problem.value_and_grad`), or
    the [`csid_jax.StopReason`][] why no point was accepted.
    """
    t = 1.0
    for _ in range(max_backtracks):
        trial = path(t)
        if problem.value(trial) <= reference + armijo * float(g @ (trial - z)):
            break
        t *= 0.5
    else:
        return StopReason.LINE_SEARCH_FAILED
    evaluated = (evaluate or problem.value_and_grad)(trial)
    if not math.isfinite(evaluated[0]):
        return StopReason.ACCEPTED_POINT_FAILED
    return (trial, *evaluated)


def _retry_halving(problem: Problem, propose, scale: float, tries: int = 30):
    """Accept `P(propose(scale))` unconditionally unless its simulation fails, then halve
    `scale` and retry (the paper's and optax's convention: no line search).
    **Returns:** `(z_new, J, grad, scale)` or `StopReason.SIMULATION_FAILED`."""
    for _ in range(tries):
        trial = problem.project(propose(scale))
        f_new, g_new = problem.value_and_grad(trial)
        if math.isfinite(f_new):
            return trial, f_new, g_new, scale
        scale *= 0.5
    return StopReason.SIMULATION_FAILED


@dataclasses.dataclass
class SpectralProjectedGradient(AbstractOptimizer):
    """Spectral projected gradient (SPG2 of Birgin, Martinez and Raydan, 2000).

    Direction d = P(z - alpha g) - z with the Barzilai-Borwein step alpha; a
    non-monotone Armijo backtracking over the last `memory` values accepts
    J(z + t d) <= max(recent J) + `armijo` t g.d. d is shortened so that no scaled
    variable moves by more than `max_step`. A failed evaluation (inf) is a rejected
    trial: the step shrinks, the run goes on.
    """

    alpha_min: float = 1e-8
    alpha_max: float = 1e3
    first_step: float = 0.05  # largest change of any scaled variable in the first trial
    memory: int = 5
    armijo: float = 1e-4
    max_backtracks: int = 30
    max_step: float = 2.0  # largest change of any scaled variable in one trial
    name: str = "spg"

    def __post_init__(self):
        _check_positive(self, "max_step", "alpha_min", "alpha_max", "first_step")
        if not self.alpha_min < self.alpha_max:
            raise ValueError(f"SpectralProjectedGradient needs alpha_min < alpha_max, got {self.alpha_min!r} and {self.alpha_max!r}.")
        _check_armijo(self)
        _check_count(self, "memory")
        _check_count(self, "max_backtracks")

    def init(self, problem: Problem, z, f, g) -> dict:
        alpha = self.first_step / max(float(np.max(np.abs(g))), 1e-300)
        return {"z": _floats(z), "f": f, "g": _floats(g), "alpha": alpha, "recent": [f]}

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        z, g = np.array(state["z"]), np.array(state["g"])
        alpha = min(max(state["alpha"], self.alpha_min), self.alpha_max)
        # Shrinking d keeps z + t d feasible: it stays on the segment to P(z - alpha g).
        d = _bounded(problem.project(z - alpha * g) - z, self.max_step)
        accepted = _armijo_backtrack(
            problem, z, g, max(state["recent"]), lambda t: z + t * d, self.armijo, self.max_backtracks
        )
        if not isinstance(accepted, tuple):
            return state, accepted
        trial, f_new, g_new = accepted
        s, y = trial - z, g_new - g
        sy = float(s @ y)
        alpha = float(s @ s) / sy if sy > 0 else self.alpha_max
        recent = (state["recent"] + [f_new])[-self.memory :]
        return {"z": _floats(trial), "f": f_new, "g": _floats(g_new), "alpha": alpha, "recent": recent}, None


@dataclasses.dataclass
class ProjectedBFGS(AbstractOptimizer):
    """Projected quasi-Newton (Bertsekas' two-metric projection with a BFGS metric).

    Areas within epsilon of a bound whose gradient pushes outward take a diagonally scaled
    gradient step (the projection then puts them on the bound); on the remaining free
    subspace (intersected with the tangent space of the mass equality, when the set has
    one) the step is d = -N (N^T H N)^-1 N^T g with H a BFGS approximation of the Hessian.
    The trial points z(t) = P(z + t d) are accepted by an Armijo test along the projection
    arc; if d is not a descent direction or its line search fails, the metric restarts
    from a scaled identity with a projected-gradient step. d is shortened so that no
    scaled variable moves by more than `max_step`; a failed evaluation (inf) is a
    rejected trial.
    """

    first_step: float = 0.05
    armijo: float = 1e-4
    max_backtracks: int = 30
    active_tol: float = 1e-2
    max_step: float = 2.0  # largest change of any scaled variable in one trial
    # Under the mass equality, judge "pushed towards a bound" by the gradient less its
    # multiplier estimate. Measured: it helps Gauss-Newton (case 6: 20 iterations, not
    # 64) but slows BFGS on case 5 (> 4 min, not 53 s), so BFGS keeps the raw gradient.
    multiplier_active_set: bool = False
    name: str = "bfgs"

    def __post_init__(self):
        _check_positive(self, "max_step", "first_step")
        _check_positive(self, "active_tol", zero=True)
        _check_armijo(self)
        _check_count(self, "max_backtracks")

    def _identity_scale(self, g) -> float:
        # So that a step -g / scale changes no scaled variable by more than first_step.
        return max(float(np.max(np.abs(g))), 1e-300) / self.first_step

    def _identity_metric(self, g, n: int) -> np.ndarray:
        return self._identity_scale(g) * np.eye(n)

    def init(self, problem: Problem, z, f, g) -> dict:
        return {"z": _floats(z), "f": f, "g": _floats(g), "hessian": self._identity_metric(g, len(z)).tolist()}

    def _free_basis(self, problem: Problem, z, g):
        n, m = problem.n_sections, len(z)
        lower, upper = (float(b) for b in problem.constraint.bounds())
        xi, gx = z[:n], g[:n]
        # Bertsekas' epsilon-active set: near a bound and pushed towards it.
        eps = min(self.active_tol, problem.projected_gradient_norm(z, g))
        if problem.constraint.mass_fixed and self.multiplier_active_set:
            # Pushed along the equality: the gradient less its multiplier estimate (the mean
            # over the areas away from the bounds); the raw gradient would mark areas
            # active that the equality holds off their bound, and the step would fail.
            interior = (xi > lower + eps) & (xi < upper - eps)
            if interior.any():
                gx = gx - gx[interior].mean()
        active = ((xi <= lower + eps) & (gx > 0)) | ((xi >= upper - eps) & (gx < 0))
        free = np.concatenate([~active, np.ones(m - n, dtype=bool)])
        basis = np.eye(m)[:, free]
        if problem.constraint.mass_fixed:
            # Remove the direction that changes sum(xi) over the free areas.
            normal = np.concatenate([~active, np.zeros(m - n, dtype=bool)]).astype(float)
            if normal.sum() > 0:
                normal /= np.linalg.norm(normal)
                basis = basis - np.outer(normal, normal @ basis)
                u, sv, _ = np.linalg.svd(basis, full_matrices=False)
                basis = u[:, sv > 1e-10]
        return basis, active, gx

    def _search(self, problem: Problem, z, g, f, metric):
        """The two-metric step with `metric` and its line search, falling back to a
        projected-gradient step. **Returns:** `(accepted, restarted)`, `accepted` as
        from `_armijo_backtrack` with this optimizer's `evaluate`."""

        def evaluate(trial):
            return self.evaluate(problem, trial)

        basis, active, pushed = self._free_basis(problem, z, g)
        reduced = basis.T @ metric @ basis
        d = -basis @ np.linalg.solve(reduced, basis.T @ g) if basis.size else np.zeros_like(z)
        d = _bounded(d, self.max_step)
        # Epsilon-active areas take a diagonally scaled gradient step, so the projection
        # puts them on their bound (Bertsekas' two-metric method); held still they stall.
        # (Unbounded: the projection stops them at the bound.)
        n = problem.n_sections
        diagonal = np.maximum(np.diag(metric)[:n], 1e-12 * np.max(np.abs(np.diag(metric))))
        d[:n] = np.where(active, -pushed / diagonal, d[:n])
        accepted = None
        if float(g @ d) < 0:
            accepted = _armijo_backtrack(
                problem, z, g, f, lambda t: problem.project(z + t * d), self.armijo, self.max_backtracks, evaluate
            )
        if isinstance(accepted, tuple):
            return accepted, False
        # The metric has gone bad (or the active set changed under it): a projected-
        # gradient step with a scaled identity.
        d = _bounded(problem.project(z - g / self._identity_scale(g)) - z, self.max_step)
        accepted = _armijo_backtrack(problem, z, g, f, lambda t: z + t * d, self.armijo, self.max_backtracks, evaluate)
        return accepted, True

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        z, g, f = np.array(state["z"]), np.array(state["g"]), state["f"]
        hessian = np.array(state["hessian"])
        accepted, restarted = self._search(problem, z, g, f, hessian)
        if not isinstance(accepted, tuple):
            return state, accepted
        if restarted:
            hessian = self._identity_metric(g, len(z))
        trial, f_new, g_new = accepted
        s, y = trial - z, g_new - g
        sy = float(s @ y)
        if sy > 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)):
            hs = hessian @ s
            hessian = hessian - np.outer(hs, hs) / float(s @ hs) + np.outer(y, y) / sy
        return {"z": _floats(trial), "f": f_new, "g": _floats(g_new), "hessian": hessian.tolist()}, None


@dataclasses.dataclass
class ProjectedGaussNewton(ProjectedBFGS):
    """Projected structured quasi-Newton: the two-metric projection of
    [`csid_jax.ProjectedBFGS`][] with the metric G + A, G the Gauss-Newton matrix of J
    ([`csid_jax.sensitivities`][], one forward-sensitivity solve per accepted point,
    exact at every iterate) and A a secant correction for the curvature G leaves out (the
    residuals' second derivatives; J's residuals are not small where J is far above its
    minimum).

    After each step s with gradient change y, A is sized down to the curvature the step
    saw beyond G, min(1, |s.(y - G_new s)| / s.A s) (as NL2SOL does), then set so that
    G_new + A_new is the BFGS update of G_new + A_old through (s, y): the exact part is
    refreshed and only the remainder is learned. `secant=False` keeps A = 0 (plain Gauss-Newton). A resets to 0
    if G_new + A_old is not positive definite. `damping` mu adds mu diag(G)
    (Levenberg-Marquardt): mu falls by 3 when the model predicted the decrease well
    (ratio > 0.75) and doubles when it did not (< 0.25).
    """

    damping: float = 1e-3  # initial mu
    secant: bool = True
    multiplier_active_set: bool = True
    name: str = "gauss-newton"

    def __post_init__(self):
        super().__post_init__()
        _check_positive(self, "damping", zero=True)

    def evaluate(self, problem: Problem, z) -> tuple:
        return problem.value_grad_hessian(z)

    def init(self, problem: Problem, z, f, g, hessian=None) -> dict:
        if hessian is None:  # started from J and its gradient alone
            f, g, hessian = self.evaluate(problem, z)
            if not math.isfinite(f):
                raise RuntimeError(f"The Gauss-Newton evaluation of the initial design failed: {problem.last_failure}")
        return {
            "z": _floats(z),
            "f": f,
            "g": _floats(g),
            "hessian": hessian.tolist(),
            "correction": np.zeros_like(hessian).tolist(),
            "damping": self.damping,
        }

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        z, g, f = np.array(state["z"]), np.array(state["g"]), state["f"]
        gauss_newton, correction = np.array(state["hessian"]), np.array(state["correction"])
        mu = state["damping"]
        model = gauss_newton + correction
        diagonal = np.abs(np.diag(gauss_newton))
        # A floor for directions G knows nothing of (all of them when J has no integral
        # term, as in case 9): the identity metric's scale, 1e-8 times smaller.
        floor = max(1e-12 * float(np.max(diagonal)), 1e-8 * self._identity_scale(g))
        metric = model + np.diag(mu * diagonal + floor)
        accepted, restarted = self._search(problem, z, g, f, metric)
        if not isinstance(accepted, tuple):
            return state, accepted
        trial, f_new, g_new, gauss_newton_new = accepted
        s, y = trial - z, g_new - g
        predicted = -float(g @ s) - 0.5 * float(s @ model @ s)
        ratio = (f - f_new) / predicted if predicted > 0 else 0.0
        mu = mu / 3 if ratio > 0.75 else (max(2 * mu, 1e-6) if ratio < 0.25 else mu)
        correction = np.zeros_like(correction) if restarted else correction
        if self.secant:
            correction = self._secant_correction(gauss_newton_new, correction, s, y)
        return {
            "z": _floats(trial),
            "f": f_new,
            "g": _floats(g_new),
            "hessian": gauss_newton_new.tolist(),
            "correction": correction.tolist(),
            "damping": mu,
        }, None

    @staticmethod
    def _secant_correction(gauss_newton, correction, s, y):
        # Size A first (Dennis, Gay and Welsch's NL2SOL): shrink it to what this step saw
        # of the missing curvature, s.(y - G s), so it fades where the residuals vanish.
        sas = float(s @ correction @ s)
        if sas > 0:
            correction = correction * min(1.0, abs(float(s @ (y - gauss_newton @ s))) / sas)
        model = gauss_newton + correction
        try:
            np.linalg.cholesky(model + 1e-12 * np.max(np.abs(np.diag(model))) * np.eye(len(s)))
        except np.linalg.LinAlgError:
            model, correction = gauss_newton, np.zeros_like(correction)
        sy, ms = float(s @ y), model @ s
        if sy <= 1e-12 * float(np.linalg.norm(s) * np.linalg.norm(y)) or float(s @ ms) <= 0:
            return correction
        updated = model - np.outer(ms, ms) / float(s @ ms) + np.outer(y, y) / sy
        return updated - gauss_newton


@dataclasses.dataclass
class PaperDescent(AbstractOptimizer):
    """The paper's update, Eq. 11: gamma_i <- gamma_i - step * (dJ/dgamma_i / sum_j
    |dJ/dgamma_j|) * sigma_i, in the scaled variables, then the projection.

    `step` is the paper's Delta gamma (here one value for all scaled variables); the
    paper's sigma_i ("scaling so the constraints hold") is realised exactly by the
    projection, so sigma_i = 1. Every step is accepted, as in the paper, unless the
    simulation fails, which halves the step.
    """

    step_size: float = 0.05
    name: str = "paper"

    def __post_init__(self):
        _check_positive(self, "step_size")

    def init(self, problem: Problem, z, f, g) -> dict:
        return {"z": _floats(z), "f": f, "g": _floats(g), "scale": 1.0}

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        z, g = np.array(state["z"]), np.array(state["g"])
        retried = _retry_halving(problem, lambda scale: z - self.step_size * scale * g / np.sum(np.abs(g)), state["scale"])
        if not isinstance(retried, tuple):
            return state, retried
        trial, f_new, g_new, scale = retried
        return {"z": _floats(trial), "f": f_new, "g": _floats(g_new), "scale": scale}, None


@dataclasses.dataclass
class OptaxProjected(AbstractOptimizer):
    """An optax gradient transform (default Adam) followed by the projection.

    Steps are accepted unconditionally (optax's convention); a failed simulation
    rejects the step and halves all later updates.
    """

    learning_rate: float = 0.02
    transform: str = "adam"
    name: str = "adam"

    def __post_init__(self):
        _check_positive(self, "learning_rate")
        if not (isinstance(self.transform, str) and callable(getattr(optax, self.transform, None))):
            raise ValueError(
                f"OptaxProjected.transform must name an optax optimizer taking a learning rate, such as "
                f"'adam' or 'sgd', got {self.transform!r}."
            )

    def _optimizer(self):
        return getattr(optax, self.transform)(self.learning_rate)

    def init(self, problem: Problem, z, f, g) -> dict:
        opt_state = self._optimizer().init(jnp.asarray(z))
        leaves = jax.tree_util.tree_leaves(opt_state)
        return {
            "z": _floats(z),
            "f": f,
            "g": _floats(g),
            "scale": 1.0,
            "opt_state": [np.asarray(x).tolist() for x in leaves],
        }

    def step(self, problem: Problem, state: dict) -> tuple[dict, StopReason | None]:
        opt = self._optimizer()
        z, g = np.array(state["z"]), np.array(state["g"])
        treedef = jax.tree_util.tree_structure(opt.init(jnp.asarray(z)))
        template = jax.tree_util.tree_leaves(opt.init(jnp.asarray(z)))
        leaves = [jnp.asarray(v, dtype=t.dtype) for v, t in zip(state["opt_state"], template)]
        opt_state = jax.tree_util.tree_unflatten(treedef, leaves)
        updates, opt_state = opt.update(jnp.asarray(g), opt_state, jnp.asarray(z))
        retried = _retry_halving(problem, lambda scale: z + scale * np.asarray(updates), state["scale"])
        if not isinstance(retried, tuple):
            return state, retried
        trial, f_new, g_new, scale = retried
        return {
            "z": _floats(trial),
            "f": f_new,
            "g": _floats(g_new),
            "scale": scale,
            "opt_state": [np.asarray(x).tolist() for x in jax.tree_util.tree_leaves(opt_state)],
        }, None


@dataclasses.dataclass
class MassRayStop:
    """Stop a run whose problem has no finite minimizer in the direction of more mass.

    Every `every` iterations, J is evaluated at the current design with all its areas
    scaled by `factor` (gains unchanged). If that design, `factor` times heavier, has a
    lower J than the current one, J is still falling along the mass ray: the optimizer
    would go on adding mass, so the run stops with the reason "no finite minimizer: J
    falls along the mass ray". Meant for unbounded area sets (UU) without a mass term,
    where J need not be bounded below by any increasing function of the mass.
    """

    problem: Problem
    every: int = 20
    factor: float = 4.0
    name = StopReason.NO_FINITE_MINIMIZER

    def __post_init__(self):
        _check_count(self, "every")
        if not self.factor > 1:
            raise ValueError(f"MassRayStop.factor must be > 1 (a heavier design), got {self.factor!r}.")

    def __call__(self, record: dict) -> StopReason | None:
        if record["iteration"] % self.every:
            return None
        last = record["history"][-1]
        z = np.array(last["z"])
        heavier = z.copy()
        heavier[: self.problem.n_sections] *= self.factor
        probe = self.problem.value(heavier)
        last["mass_ray"] = {"factor": self.factor, "f": probe}
        return self.name if probe < last["f"] else None


OPTIMIZERS = {
    "gauss-newton": ProjectedGaussNewton,
    "bfgs": ProjectedBFGS,
    "spg": SpectralProjectedGradient,
    "paper": PaperDescent,
    "adam": OptaxProjected,
}
"""Each optimizer's class by name (the sweep's `--optimizer`)."""


class OptimizationRecord(dict):
    """What [`csid_jax.minimize`][] returns and passes to its callback: a dict (JSON-
    serialisable, resumable: pass it back as `minimize(..., state=record)`) with readable
    accessors and a summary (`print(record)`).

    Keys: `optimizer`; `problem` (what the run solves: `n_sections`, the constraint set
    and the scenario's fields; `minimize` refuses to resume a record under another
    problem); `iteration` (completed iterations); `state` (the optimizer's);
    `history` (per iteration `f` = J, `pg_norm`, scaled `z` = [xi, log G], elapsed `time`
    s); `gamma` (the current design in physical units: xi_1..xi_n, then G1 N m/rad,
    G2 N m s/rad, G3 N/m, G4 N s/m); `J`; `beam_mass` kg; `elapsed` s; the counts
    `n_values` (J-only evaluations), `n_gradients` (J + gradient), `n_failures`;
    `failures` (each failed trial: `iteration` during which it happened, `why`);
    `reason` (a [`csid_jax.StopReason`][], None while running).
    """

    @property
    def gamma(self) -> np.ndarray:
        """The final (current) design, physical units, shape `(n_sections + 4,)`."""
        return np.asarray(self["gamma"])

    @property
    def xi(self) -> np.ndarray:
        """Area ratios xi_1 (root) .. xi_n (tip) of `gamma`."""
        return self.gamma[:-4]

    @property
    def gains(self) -> np.ndarray:
        """G1 (N m/rad), G2 (N m s/rad), G3 (N/m), G4 (N s/m) of `gamma`."""
        return self.gamma[-4:]

    @property
    def J(self) -> float:
        """J at `gamma`."""
        return self["J"]

    @property
    def reason(self) -> StopReason | None:
        """Why the run ended; None while it runs."""
        return self["reason"]

    @property
    def iterations(self) -> int:
        """Completed iterations."""
        return self["iteration"]

    @property
    def slew(self) -> SlewCheck | None:
        """Where the final design's rigid reference ends against the commanded attitude
        ([`csid_jax.slew_check`][]), set when the run stops; None before, or for a
        stand-in scenario."""
        values = self.get("slew")
        return None if values is None else SlewCheck.from_dict(values)

    def summary(self) -> str:
        """A few lines: iterations and stop reason, J, the design in physical units, counts."""
        first, last = self["history"][0], self["history"][-1]
        reason = "running" if self["reason"] is None else f"stopped: {self['reason']}"
        g1, g2, g3, g4 = self.gains
        return "\n".join(
            [
                f"{self['optimizer']}: {self['iteration']} iterations, {reason}",
                f"  J = {first['f']:.6g} -> {self['J']:.6g} (projected-gradient norm {last['pg_norm']:.2e})",
                "  areas xi, root to tip: " + " ".join(f"{x:.4g}" for x in self.xi)
                + ("" if self.get("beam_mass") is None else f" (beam mass {self['beam_mass']:.4g} kg)"),
                f"  gains: G1 = {g1:.4g} N m/rad, G2 = {g2:.4g} N m s/rad, G3 = {g3:.4g} N/m, G4 = {g4:.4g} N s/m",
                f"  evaluations: {self['n_values']} J, {self['n_gradients']} J + gradient, "
                f"{self['n_failures']} failed trials; {self['elapsed']:.3g} s",
            ]
            + ([] if self.slew is None else [f"  slew: {self.slew}"])
        )

    def __repr__(self) -> str:
        return f"OptimizationRecord({self.summary()})"

    __str__ = summary


def _print_progress(record: OptimizationRecord, failures: list[dict]) -> None:
    if record["iteration"] == 0 and len(record["history"]) == 1:
        print(f"{'iter':>5} {'J':>14} {'pg norm':>9} {'J calls':>8} {'grads':>6} {'failed':>6} {'time s':>8}")
    for failure in failures:
        print(f"      failed trial (iteration {failure['iteration']}): {failure['why']}")
    last = record["history"][-1]
    print(
        f"{record['iteration']:5d} {last['f']:14.8g} {last['pg_norm']:9.2e} {record['n_values']:8d} "
        f"{record['n_gradients']:6d} {record['n_failures']:6d} {record['elapsed']:8.2f}"
    )
    if record["reason"] is not None:
        print(f"stopped: {record['reason']}")
        if record.slew is not None:
            print(f"slew: {record.slew}")


_slew_check = eqx.filter_jit(slew_check)


def _slew_entry(problem: Problem, gamma) -> dict | None:
    """`slew_check(gamma).to_dict()`, None for a stand-in scenario or a failed check."""
    if not isinstance(problem.scenario, Scenario):
        return None
    try:
        return _slew_check(jnp.asarray(gamma), problem.scenario).to_dict()
    except Exception:  # a design J could evaluate but the check cannot: say nothing wrong
        return None


def minimize(
    problem: Problem,
    optimizer,
    z0=None,
    *,
    max_iter: int = 200,
    gtol: float = 1e-3,
    state: dict | None = None,
    callback: Callable[[OptimizationRecord], None] | None = None,
    stop: Callable[[dict], str | None] | None = None,
    verbose: bool = False,
) -> OptimizationRecord:
    """Run `optimizer` on `problem` from scaled design `z0` (or from a saved `state`).

    Stops when the projected-gradient norm |P(z - g) - z|_inf <= `gtol` (reason
    "gradient tolerance"), after `max_iter` iterations ("iteration limit"), or when the
    optimizer cannot make progress. `callback(record)` runs once at the start and once
    after every iteration, with the full resumable [`csid_jax.OptimizationRecord`][]
    (`reason` is set in the last call). `stop(record)`, if given, runs after every
    iteration too; a string it returns ends the run with that reason (see
    [`csid_jax.MassRayStop`][]). `verbose` prints a line per iteration and one per failed
    trial.

    **Returns:** the final [`csid_jax.OptimizationRecord`][]: `record.gamma` (physical
    units), `record.J`, `record.reason`, the counts; `print(record)` summarises it.

    **Raises:** `TypeError` or `ValueError` naming the argument, before anything is
    computed, for a `problem` that is not a Problem, an optimizer class or name instead of
    an instance, a `max_iter` that is not an int >= 0, a `gtol` that is not finite and
    >= 0, no `z0` without `state`, a `z0` of the wrong shape, not finite, or with log-gains
    beyond +-50, or whose projected design is surely too stiff to solve (physical gains
    passed as log-gains; use `to_scaled`); a `state` that is not a record, is another
    optimizer's, or was saved under another problem (`record["problem"]`).
    """
    z0, max_iter = _check_run(problem, optimizer, z0, state, max_iter, gtol, callback, stop)
    seen = len(problem.failures)  # failures of earlier runs on this problem are not ours

    def finish_check(record):
        if record["reason"] is None:
            converged = optimizer.terminate(problem, record["state"], gtol)
            if converged is not None:
                record["reason"] = converged
            elif record["iteration"] >= max_iter:
                record["reason"] = StopReason.ITERATION_LIMIT

    def emit(record, during: int):
        nonlocal seen
        new = [{"iteration": during, "why": why} for why in problem.failures[seen:]]
        seen = len(problem.failures)
        record["failures"].extend(new)
        record["n_values"] = problem.n_values
        record["n_gradients"] = problem.n_gradients
        record["n_failures"] = problem.n_failures
        z = np.asarray(record["state"]["z"])
        gamma = from_scaled(z, problem.n_sections)
        record["gamma"] = _floats(gamma)
        record["J"] = record["state"]["f"]
        record["beam_mass"] = problem.beam_mass(gamma[: problem.n_sections])
        if record["reason"] is not None:
            record["slew"] = _slew_entry(problem, gamma)
        if verbose:
            _print_progress(record, new)
        if callback:
            callback(record)

    if state is None:
        start = time.perf_counter()
        z = problem.project(z0)
        _check_start(problem, z)
        first = optimizer.evaluate(problem, z)
        f, g = first[0], first[1]
        if not math.isfinite(f):
            raise RuntimeError(f"The evaluation of the initial design failed: {problem.last_failure}")
        opt_state = optimizer.init(problem, z, *first)
        record = OptimizationRecord(
            optimizer=optimizer.name,
            problem=_problem_identity(problem),
            iteration=0,
            state=opt_state,
            history=[{"f": f, "pg_norm": problem.projected_gradient_norm(z, g), "z": _floats(z), "time": 0.0}],
            elapsed=time.perf_counter() - start,
            failures=[],
            reason=None,
        )
        finish_check(record)
        emit(record, 0)
    else:
        record = OptimizationRecord(state)
        record.setdefault("failures", [])
        record.setdefault("problem", _problem_identity(problem))
        if record["reason"] == StopReason.ITERATION_LIMIT and record["iteration"] < max_iter:
            record["reason"] = None  # resumed with a larger iteration budget
        problem.n_values = record["n_values"]
        problem.n_gradients = record["n_gradients"]
        problem.n_failures = record["n_failures"]
        if record["reason"] is None:
            finish_check(record)
            if record["reason"] is not None:
                emit(record, record["iteration"])
    while record["reason"] is None:
        start = time.perf_counter()
        new_state, failure = optimizer.step(problem, record["state"])
        record["elapsed"] += time.perf_counter() - start
        during = record["iteration"] + 1
        if failure is not None:
            record["reason"] = failure
        else:
            record["iteration"] += 1
            record["state"] = new_state
            z, g = np.array(new_state["z"]), np.array(new_state["g"])
            record["history"].append(
                {
                    "f": new_state["f"],
                    "pg_norm": problem.projected_gradient_norm(z, g),
                    "z": new_state["z"],
                    "time": record["elapsed"],
                }
            )
            if stop is not None:
                record["reason"] = stop(record)
            finish_check(record)
        emit(record, during)
    if "slew" not in record:  # a finished record saved before the check existed
        record["slew"] = _slew_entry(problem, from_scaled(np.asarray(record["state"]["z"]), problem.n_sections))
    return record
