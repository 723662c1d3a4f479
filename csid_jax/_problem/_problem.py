"""The optimization problem: min J(z) over the scaled design z = [xi, log G] with the
areas in a constraint set, and the scaling itself.

The areas are O(1) and the gains span four decades, so the optimizers work in z: the
areas as they are, the gains as logarithms (positive by construction). The areas are
kept feasible by the exact projection of a [`csid_jax.ConstraintSet`][]; the gains are
unconstrained.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .._arguments import describe_error, kind
from .._scenario._design import DesignLayout
from .._scenario._scenario import Scenario
from ._constraints import Constraint, ConstraintSet
from ._objective import AbstractObjective, EvaluationFailed, scenario_objective


def _layout(design: int | DesignLayout) -> DesignLayout:
    return design if isinstance(design, DesignLayout) else DesignLayout(design)


def to_scaled(gamma, design: int | DesignLayout) -> np.ndarray:
    """gamma = [xi, G] -> z = [xi, log G] ([`csid_jax.DesignLayout.to_scaled`][]);
    `design` is the layout, or `n_sections` for the planar model's four gains."""
    return _layout(design).to_scaled(gamma)


def from_scaled(z, design: int | DesignLayout):
    """z = [xi, log G] -> gamma = [xi, G] (numpy and JAX arrays;
    [`csid_jax.DesignLayout.from_scaled`][]); `design` as for [`csid_jax.to_scaled`][]."""
    return _layout(design).from_scaled(z)


def _check_mass_equality(scenario: Scenario, constraint) -> None:
    """Refuse a mass equality sum(xi) = const where the areas carry unequal masses (several
    appendages of different beams): there sum(xi) is not the structural mass."""
    masses = getattr(scenario, "section_masses", None)
    if masses is None or not getattr(constraint, "mass_fixed", False):
        return
    if getattr(constraint, "weights", None) is not None or hasattr(constraint, "blocks"):
        return  # a weighted equality, or one per block: the user's mass targets
    masses = np.asarray(masses(), dtype=np.float64)
    if not np.allclose(masses, masses[0], rtol=1e-12, atol=0):
        raise ValueError(
            "Problem: the mass-equality constraint fixes sum(xi), but this scenario's areas carry "
            f"unequal masses ({', '.join(f'{m:.4g}' for m in np.unique(masses))} kg per unit xi: "
            "appendages of different beams), so sum(xi) is not the structural mass. Give the mass target in kg, "
            "cj.ConstraintSet.mass_target(scenario, mass), or use a box set (CU, UU)."
        )


_project = eqx.filter_jit(lambda constraint, xi: constraint.project(xi))

# Largest finite log of a float64: a gain exp(z) past it overflows to inf.
_LOG_MAX = math.log(np.finfo(np.float64).max)


class Problem:
    """min J(z) over the scaled design z with the areas in a constraint set.

    Counts evaluations (`n_values`, `n_gradients`). Any failure of an evaluation (a
    non-finite design, a check that raises, a failed simulation) is a value of +inf,
    counted in `n_failures`, described in `last_failure` and listed in `failures`, never
    an exception: the optimizers treat it as a rejected trial.

    **Arguments:**

    - `objective`: a [`csid_jax.Scenario`][], whose simulated J is minimized (a
        [`csid_jax.PerformanceObjective`][]), or any [`csid_jax.AbstractObjective`][].
    - `constraint`: the feasible set of the areas, a [`csid_jax.ConstraintSet`][] (or any
        object with its `project`, `bounds` and `mass_fixed`; see the docs' "Extending").
    - `trial_step_factor`: with a Scenario, the step budget of the line searches' trial
        designs (see [`csid_jax.PerformanceObjective`][]); an objective carries its own.
    """

    def __init__(self, objective, constraint: Constraint, *, trial_step_factor: float | None = 2.0):
        if not isinstance(objective, Scenario | AbstractObjective):
            raise TypeError(
                "Problem: objective must be a csid_jax.Scenario (cj.Scenario(...), or cj.load_scenario(path) "
                f"for a TOML file) or a csid_jax.AbstractObjective, got {kind(objective)}."
            )
        if isinstance(constraint, str) or not callable(getattr(constraint, "project", None)):
            hint = (
                f"cj.ConstraintSet({constraint!r})"
                if isinstance(constraint, str)
                else "cj.ConstraintSet('CU')"
            )
            raise TypeError(
                f"Problem: constraint must be a csid_jax.ConstraintSet (e.g. {hint}) or an object with "
                f"project(xi), bounds() and mass_fixed; got {kind(constraint)}."
            )
        if isinstance(objective, Scenario):
            _check_mass_equality(objective, constraint)
            objective = scenario_objective(objective, trial_step_factor=trial_step_factor)
        elif trial_step_factor != 2.0:
            raise TypeError(
                "Problem: trial_step_factor is the simulated J's setting; give it to "
                "cj.PerformanceObjective(scenario, trial_step_factor=...), not with an objective."
            )
        self.objective = objective
        self.constraint = constraint
        self.design: DesignLayout = objective.design
        self.n_sections = self.design.n_sections
        self.n_values = 0
        self.n_gradients = 0
        self.n_failures = 0
        self.last_failure: str | None = None
        self.failures: list[str] = []

    def beam_mass(self, xi) -> float:
        """M_B of areas `xi`, kg (the objective's)."""
        return self.objective.beam_mass(xi)

    def identity(self) -> dict:
        """What the problem is, as plain JSON: `n_sections`, the constraint set (its kind
        and values), then the objective's entries (a Scenario's fields)."""
        constraint = self.constraint
        if isinstance(constraint, ConstraintSet):
            values = {
                k: float(getattr(constraint, k))
                for k in ("xi_min", "xi_max", "xi_floor", "area_sum")
            }
            if constraint.weights is not None:
                values["weights"] = [float(w) for w in np.asarray(constraint.weights)]
            described = {"type": "ConstraintSet", "label": constraint.label, **values}
        else:
            numbers = (int, float, np.ndarray, np.generic, jax.Array)
            leaves = [
                np.asarray(x).tolist()
                for x in jax.tree_util.tree_leaves(constraint)
                if isinstance(x, numbers)
            ]
            described = {"type": type(constraint).__qualname__, "values": leaves}
        return {"n_sections": self.n_sections, "constraint": described, **self.objective.identity()}

    def project(self, z) -> np.ndarray:
        """`z` with its areas projected onto `constraint` (the nearest feasible point) and
        its positions onto their box, the log-gains unchanged."""
        z = np.asarray(z, dtype=np.float64)
        xi = np.asarray(_project(self.constraint, jnp.asarray(self.design.areas(z))))
        return self.design.clip_positions(self.design.with_areas(z, xi))

    def _fail(self, why: str) -> None:
        self.n_failures += 1
        self.last_failure = why
        self.failures.append(why)

    def _evaluate(self, function, z):
        """`function(z)`, or None (a counted failure) if z or the evaluation is not usable."""
        z = np.asarray(z, dtype=np.float64)
        areas, log_gains = self.design.areas(z), self.design.gains(z)
        if not np.all(np.isfinite(areas)):
            self._fail("non-finite design: an area ratio xi is NaN or inf")
            return None
        if not np.all(np.isfinite(log_gains)):
            self._fail("non-finite design: a log-gain log G is NaN or inf")
            return None
        if np.any(log_gains >= _LOG_MAX):
            self._fail("non-finite design (a gain exp(log G) overflows)")
            return None
        if not np.all(np.isfinite(self.design.positions(z))):
            self._fail("non-finite design: a position s is NaN or inf")
            return None
        try:
            return function(z)
        except EvaluationFailed as error:
            self._fail(str(error))
            return None
        except Exception as error:  # an eqx.error_if check, an XLA runtime error, ...
            self._fail(describe_error(error))
            return None

    def value(self, z) -> float:
        """J at `z`, counted in `n_values`; `inf` if the evaluation failed."""
        self.n_values += 1
        out = self._evaluate(self.objective.value, z)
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
        out = self._evaluate(self.objective.value_and_grad, z)
        if out is None:
            return math.inf, np.full(np.shape(z), np.nan)
        f, g = float(out[0]), np.asarray(out[1], dtype=np.float64)
        if not (math.isfinite(f) and np.all(np.isfinite(g))):
            self._fail("non-finite J or gradient (failed simulation)")
            return math.inf, np.full_like(g, np.nan)
        return f, g

    def value_grad_hessian(self, z):
        """`(J, dJ/dz, Gauss-Newton matrix in z)` (for the simulated J from one
        forward-sensitivity solve, [`csid_jax.sensitivities`][]); counted as a gradient
        evaluation."""
        return self._value_grad_matrix(self.objective.value_grad_hessian, z, "Gauss-Newton matrix")

    def value_grad_exact_hessian(self, z):
        """`(J, dJ/dz, d^2J/dz^2)`, the exact Hessian in z; counted as a gradient evaluation."""
        return self._value_grad_matrix(self.objective.value_grad_exact_hessian, z, "Hessian")

    def _value_grad_matrix(self, evaluate, z, what: str):
        self.n_gradients += 1
        out = self._evaluate(evaluate, z)
        n = np.size(z)
        if out is None:
            return math.inf, np.full(n, np.nan), np.full((n, n), np.nan)
        f, g, h = (
            float(out[0]),
            np.asarray(out[1], dtype=np.float64),
            np.asarray(out[2], dtype=np.float64),
        )
        if not (math.isfinite(f) and np.all(np.isfinite(g)) and np.all(np.isfinite(h))):
            self._fail(f"non-finite J, gradient or {what} (failed simulation)")
            return math.inf, np.full(n, np.nan), np.full((n, n), np.nan)
        return f, g, h

    def projected_gradient_norm(self, z, g) -> float:
        """|P(z - g) - z|_inf: zero exactly at a KKT point of the constrained problem."""
        return float(np.max(np.abs(self.project(np.asarray(z) - g) - z)))
