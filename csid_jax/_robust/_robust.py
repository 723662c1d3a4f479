"""Robust objectives: a statistic of J over fixed samples of an uncertain spacecraft
(the mean, mean + k standard deviations, CVaR), optionally with a chance constraint on a
physical limit, as pure JAX functions of the design and as a `Problem`'s objective."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._arguments import real
from .._performance._objective import PerformanceObjective
from .._performance._performance import cost_breakdown
from .._performance._sensitivity import sensitivities
from .._problem._objective import AbstractObjective, EvaluationFailed, exact_hessian, first_call
from .._scenario._scenario import Scenario
from .._solve._simulate import simulate
from .._solve._stiffness import solve_failure
from ._uncertainty import ScenarioSamples, check_samples, sample_text


class Mean(eqx.Module):
    """The sample mean of J."""

    min_samples = 1

    def __call__(self, values: Float[Array, " n"]) -> Float[Array, ""]:
        return jnp.mean(values)

    def identity(self) -> dict:
        return {"kind": "mean"}


def _std(values):
    """Sample standard deviation (n - 1), with a zero gradient at zero variance (sqrt's is inf there)."""
    # About the first value: equal values give exactly zero (the mean's rounding would not).
    d = values - values[0]
    var = jnp.sum((d - jnp.mean(d)) ** 2) / (values.shape[0] - 1)
    positive = var > 0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, var, 1.0)), 0.0)


class MeanStd(eqx.Module):
    """mean(J) + k std(J), the sample standard deviation (n - 1 in the denominator;
    needs at least 2 samples)."""

    k: float = eqx.field(static=True, default=2.0)
    min_samples = 2

    def __check_init__(self):
        if real(self.k) is None or not math.isfinite(self.k) or self.k < 0:
            raise ValueError(f"MeanStd.k must be a finite number >= 0, got {self.k!r}.")

    def __call__(self, values):
        return jnp.mean(values) + self.k * _std(values)

    def identity(self) -> dict:
        return {"kind": "mean_std", "k": float(self.k)}


class CVaR(eqx.Module):
    """Conditional value at risk: the mean of the worst `1 - alpha` fraction of the J's
    (the sorted samples, the boundary one weighted by its fraction). `alpha = 0` is the
    mean; alpha -> 1 the worst sample."""

    alpha: float = eqx.field(static=True, default=0.9)
    min_samples = 1

    def __check_init__(self):
        if real(self.alpha) is None or not 0 <= self.alpha < 1:
            raise ValueError(f"CVaR.alpha must lie in [0, 1), got {self.alpha!r}.")

    def __call__(self, values):
        n = values.shape[0]
        tail = (1 - self.alpha) * n
        ranked = jnp.sort(values)[::-1]
        weights = jnp.clip(tail - jnp.arange(n), 0.0, 1.0)
        return jnp.sum(weights * ranked) / tail

    def identity(self) -> dict:
        return {"kind": "cvar", "alpha": float(self.alpha)}


STATISTICS = {"mean": Mean, "mean_std": MeanStd, "cvar": CVaR}

QUANTITIES = ("tip_deflection", "torque")


class ChanceConstraint(eqx.Module):
    """P(peak > bound) <= probability, as a penalty on J's statistic.

    `quantity`: `"tip_deflection"` (the peak over time of |w(L)|, m; in 3-D of the tip's
    deflection vector) or `"torque"` (of the hub torque |T|, N m), sampled at `points`
    times over [0, t_f]. The indicator 1[peak > bound] is replaced by the logistic
    sigmoid((peak - bound) / width), `width` (default 5 % of `bound`) in the quantity's
    units: its mean over the samples, P~, is smooth in the design and differs from the
    sampled frequency by at most mean(exp(-|peak - bound| / width)). The objective adds
    `weight` max(0, P~ - probability)^2 (a quadratic penalty, J's units).
    """

    quantity: str = eqx.field(static=True)
    bound: float = eqx.field(static=True)
    probability: float = eqx.field(static=True)
    weight: float = eqx.field(static=True, default=1e4)
    width: float | None = eqx.field(static=True, default=None)
    points: int = eqx.field(static=True, default=361)

    def __check_init__(self):
        if self.quantity not in QUANTITIES:
            raise ValueError(
                f"ChanceConstraint.quantity must be one of {QUANTITIES}, got {self.quantity!r}."
            )
        for name in ("bound", "weight") + (("width",) if self.width is not None else ()):
            value = real(getattr(self, name))
            if value is None or not math.isfinite(value) or not value > 0:
                raise ValueError(
                    f"ChanceConstraint.{name} must be a finite number > 0, got {getattr(self, name)!r}."
                )
        if real(self.probability) is None or not 0 <= self.probability < 1:
            raise ValueError(
                f"ChanceConstraint.probability must lie in [0, 1), got {self.probability!r}."
            )
        if isinstance(self.points, bool) or not isinstance(self.points, int) or self.points < 2:
            raise ValueError(f"ChanceConstraint.points must be an int >= 2, got {self.points!r}.")

    @property
    def scale(self) -> float:
        return 0.05 * self.bound if self.width is None else self.width

    def estimate(self, peaks: Float[Array, " n"]) -> Float[Array, ""]:
        """P~, the smooth estimate of P(peak > bound)."""
        return jnp.mean(jax.nn.sigmoid((peaks - self.bound) / self.scale))

    def frequency(self, peaks) -> Float[Array, ""]:
        """The sampled frequency of peak > bound (not differentiable)."""
        return jnp.mean((peaks > self.bound).astype(peaks.dtype))

    def error_bound(self, peaks) -> Float[Array, ""]:
        """|P~ - frequency| <= this: mean(exp(-|peak - bound| / width))."""
        return jnp.mean(jnp.exp(-jnp.abs(peaks - self.bound) / self.scale))

    def penalty(self, peaks) -> Float[Array, ""]:
        return self.weight * jnp.maximum(self.estimate(peaks) - self.probability, 0.0) ** 2

    def identity(self) -> dict:
        names = ("quantity", "bound", "probability", "weight", "width", "points")
        return {name: getattr(self, name) for name in names}


# Each public function taking samples runs `check_samples` once, before it traces
# anything (shapes always; values where concrete, naming the sample); the private ones
# behind them do not repeat it.


def sampled_costs(gamma, scenario: Scenario, samples: ScenarioSamples, *, step_budget=None):
    """`(J, num_steps)`, each `(n,)`: the performance index of design `gamma` on every
    sample of `samples` (`jax.vmap`: one compile, every sample the same code). A failed
    solve is a NaN J, never an exception.

    **Raises** `TypeError`/`ValueError` before any solve for samples that do not fit
    `scenario` (their names, the shape of their values) and, for concrete samples and
    scenario, naming the first sample that is not a valid scenario. Traced ones (under your
    `jit`) meet only the solve's runtime checks, which cannot name the sample:
    `samples.check(scenario)` first."""
    check_samples(samples, scenario, "sampled_costs")
    return _sampled_costs(gamma, scenario, samples, step_budget)


def _sampled_costs(gamma, scenario, samples, step_budget=None):
    def one(row):
        terms = cost_breakdown(
            gamma, samples.scenario(scenario, row), throw=False, step_budget=step_budget
        )
        return terms.total, terms.num_steps

    return jax.vmap(one)(samples.values)


def sampled_peaks(
    gamma, scenario: Scenario, samples: ScenarioSamples, quantity: str, points: int = 361
):
    """The peak over time of |`quantity`| (`"tip_deflection"` m, `"torque"` N m) on every
    sample, `(n,)`, from trajectories at `points` times (NaN where a solve failed).
    **Raises** as [`csid_jax.sampled_costs`][], before any solve."""
    if quantity not in QUANTITIES:
        raise ValueError(f"quantity must be one of {QUANTITIES}, got {quantity!r}.")
    check_samples(samples, scenario, "sampled_peaks")
    return _sampled_peaks(gamma, scenario, samples, quantity, points)


def _sampled_peaks(gamma, scenario, samples, quantity, points):
    def one(row):
        s = samples.scenario(scenario, row)
        tr = simulate(gamma, s, jnp.linspace(0.0, 1.0, points) * s.t_final, throw=False)
        x = getattr(tr, quantity).reshape(points, -1)
        peak = jnp.max(jnp.sqrt(jnp.sum(x**2, axis=1)))
        return peak * jnp.where(tr.succeeded, 1.0, jnp.nan)

    return jax.vmap(one)(samples.values)


def robust_index(
    gamma,
    scenario: Scenario,
    samples: ScenarioSamples,
    statistic=None,
    chance: ChanceConstraint | None = None,
):
    """The robust performance index: `statistic` (default [`csid_jax.Mean`][]) of J over
    `samples`, plus `chance`'s penalty if given. A pure JAX function of `gamma`
    `(n_design,)`: `jax.grad` of it is the mean of the samples' adjoint gradients,
    weighted by the statistic. NaN if any sample's solve failed. **Raises** as
    [`csid_jax.sampled_costs`][], before any solve, and for too few samples for the
    statistic."""
    check_samples(samples, scenario, "robust_index")
    statistic = Mean() if statistic is None else statistic
    _check_sample_count(statistic, samples.n, "robust_index")
    return _robust_value(gamma, scenario, samples, statistic, chance)[0]


def _check_sample_count(statistic, n: int, who: str) -> None:
    if n < statistic.min_samples:
        raise ValueError(
            f"{who}: {type(statistic).__name__} needs at least {statistic.min_samples} samples "
            f"(a standard deviation of one sample is undefined), got {n}."
        )


def _robust_value(gamma, scenario, samples, statistic, chance, step_budget=None):
    """`(statistic of J + chance penalty, steps (n,), J (n,))` of design `gamma`."""
    values, steps = _sampled_costs(gamma, scenario, samples, step_budget)
    total = statistic(values)
    if chance is not None:
        total = total + chance.penalty(
            _sampled_peaks(gamma, scenario, samples, chance.quantity, chance.points)
        )
    return total, steps, values


def _scaled_robust(z, scenario, samples, statistic, chance, step_budget=None):
    total, steps, values = _robust_value(
        scenario.design.from_scaled(z), scenario, samples, statistic, chance, step_budget
    )
    return total, (jnp.max(steps), values)


def _psd(matrix):
    """The nearest positive semi-definite matrix (negative eigenvalues clipped)."""
    w, v = jnp.linalg.eigh(0.5 * (matrix + matrix.T))
    return (v * jnp.maximum(w, 0.0)) @ v.T


def _scaled_robust_gauss_newton(z, scenario, samples, statistic, chance):
    """`(f, dF/dz, metric, max steps, J per sample)`: every sample's J, gradient and
    Gauss-Newton matrix H_i from its forward-sensitivity solve (`lax.map`: batching 14
    tangents over samples is slower than one after the other), combined by the chain
    rule as sum_i max(w_i, 0) H_i + G^T psd(d^2 stat/dJ^2) G, w = d stat/dJ, G the
    samples' gradients `(n, n_z)`: the curvature term with negative weights dropped."""
    layout = scenario.design
    gamma = layout.from_scaled(z)
    d_gamma_dz = jnp.diag(layout.scale_jacobian(gamma))

    def one(row):
        out = sensitivities(gamma, samples.scenario(scenario, row), d_gamma_dz, throw=False)
        return out.value, out.gradient, out.gauss_newton, out.num_steps

    values, grads, metrics, steps = jax.lax.map(one, samples.values)
    weights = jax.grad(statistic)(values)
    curvature = _psd(jax.hessian(statistic)(values))
    f = statistic(values)
    g = weights @ grads
    h = jnp.einsum("i,ijk->jk", jnp.maximum(weights, 0.0), metrics) + grads.T @ curvature @ grads
    if chance is not None:

        def estimate(zz):
            peaks = _sampled_peaks(
                layout.from_scaled(zz), scenario, samples, chance.quantity, chance.points
            )
            return chance.estimate(peaks)

        p, dp = jax.value_and_grad(estimate)(z)
        excess = jnp.maximum(p - chance.probability, 0.0)
        f = f + chance.weight * excess**2
        g = g + 2 * chance.weight * excess * dp
        h = h + 2 * chance.weight * jnp.where(excess > 0, 1.0, 0.0) * jnp.outer(dp, dp)
    return f, g, h, jnp.max(steps), values


_value = eqx.filter_jit(_scaled_robust)
_value_and_grad = eqx.filter_jit(jax.value_and_grad(_scaled_robust, has_aux=True))
_value_grad_hessian = eqx.filter_jit(_scaled_robust_gauss_newton)
_value_grad_exact_hessian = eqx.filter_jit(
    lambda z, *args: exact_hessian(lambda x: _scaled_robust(x, *args), z)
)


class RobustObjective(AbstractObjective):
    """A statistic of J over fixed samples of an uncertain spacecraft, in the scaled
    design z, for [`csid_jax.Problem`][] and every optimizer (the Gauss-Newton matrix
    by the chain rule over the samples', the exact Hessian by forward over reverse).

    **Arguments:**

    - `scenario`: the nominal [`csid_jax.Scenario`][] (a [`csid_jax.SpatialScenario`][]
        too); each sample replaces its uncertain fields.
    - `samples`: [`csid_jax.ScenarioSamples`][] (`Uncertainty.sample`), fixed for the
        whole optimization (common random numbers), so J is deterministic.
    - `statistic`: [`csid_jax.Mean`][] (default), [`csid_jax.MeanStd`][] or
        [`csid_jax.CVaR`][].
    - `chance`: an optional [`csid_jax.ChanceConstraint`][], added as its penalty.
    - `trial_step_factor`: as for [`csid_jax.PerformanceObjective`][], on the slowest
        sample's steps (under `vmap` every sample takes as many steps as the slowest).
    """

    def __init__(
        self,
        scenario: Scenario,
        samples: ScenarioSamples,
        statistic=None,
        *,
        chance=None,
        trial_step_factor=2.0,
    ):
        self.nominal = PerformanceObjective(scenario, trial_step_factor=trial_step_factor)
        check_samples(samples, scenario, "RobustObjective")
        statistic = Mean() if statistic is None else statistic
        if not isinstance(statistic, tuple(STATISTICS.values())):
            raise TypeError(
                f"RobustObjective: statistic must be cj.Mean(), cj.MeanStd(k) or cj.CVaR(alpha), got {statistic!r}."
            )
        _check_sample_count(statistic, samples.n, "RobustObjective")
        if chance is not None and not isinstance(chance, ChanceConstraint):
            raise TypeError(
                f"RobustObjective: chance must be a cj.ChanceConstraint, got {type(chance).__name__}."
            )
        self.scenario, self.samples, self.statistic, self.chance = (
            scenario,
            samples,
            statistic,
            chance,
        )
        self.last_values: np.ndarray | None = None  # J per sample of the last evaluation

    @property
    def design(self):
        return self.scenario.design

    @property
    def reference_steps(self):
        return self.nominal.reference_steps

    def _args(self):
        return self.scenario, self.samples, self.statistic, self.chance

    def _call(self, what: str, function, *args):
        return first_call(self.progress, what, self._args(), function, *args)

    def _check(self, z, f, values, steps, limit):
        values = np.asarray(values)
        self.last_values = values
        if math.isfinite(float(f)):
            return
        bad = np.flatnonzero(~np.isfinite(values))
        if bad.size == 0:
            raise EvaluationFailed("the chance constraint's peaks: a trajectory solve failed")
        i = int(bad[0])
        row = np.asarray(self.samples.values[i])
        gamma = self.design.from_scaled(np.asarray(z, dtype=np.float64))
        why = solve_failure(gamma, self.samples.scenario(self.scenario, row), int(steps), limit)
        raise EvaluationFailed(
            f"{bad.size} of {self.samples.n} samples failed; samples[{i}] ({sample_text(self.samples.names, row)}): {why}"
        )

    def value(self, z):
        budget = self.nominal.step_budget()
        f, (steps, values) = self._call(
            "the robust J",
            _value,
            jnp.asarray(z),
            *self._args(),
            jnp.asarray(budget, dtype=jnp.int32),
        )
        if (
            not math.isfinite(float(f))
            and int(steps) >= budget
            and budget < self.scenario.max_steps
        ):
            raise EvaluationFailed(
                f"step budget: a sample's solve needed more than {budget} steps "
                f"({self.nominal.trial_step_factor:g} x the {self.reference_steps} of the last accepted design)"
            )
        self._check(z, f, values, steps, budget)
        return f

    def value_and_grad(self, z):
        (f, (steps, values)), g = self._call(
            "the robust gradient", _value_and_grad, jnp.asarray(z), *self._args()
        )
        self._check(z, f, values, steps, self.scenario.max_steps)
        self.nominal.reference_steps = int(steps)
        return f, g

    def value_grad_hessian(self, z):
        f, g, h, steps, values = self._call(
            "the robust sensitivities", _value_grad_hessian, jnp.asarray(z), *self._args()
        )
        self._check(z, f, values, steps, self.scenario.max_steps)
        self.nominal.reference_steps = int(steps)
        return f, g, h

    def value_grad_exact_hessian(self, z):
        f, g, h, (steps, values) = self._call(
            "the robust Hessian", _value_grad_exact_hessian, jnp.asarray(z), *self._args()
        )
        self._check(z, f, values, steps, self.scenario.max_steps)
        self.nominal.reference_steps = int(steps)
        return f, g, h

    def beam_mass(self, xi) -> float:
        """M_B of the nominal scenario, kg."""
        return self.nominal.beam_mass(xi)

    def identity(self) -> dict:
        """The nominal scenario's fields, and `robust`: the statistic, the samples (their
        values too) and the chance constraint."""
        robust = {
            "statistic": self.statistic.identity(),
            "samples": {
                **self.samples.identity(),
                "values": np.asarray(self.samples.values).tolist(),
            },
            "chance": None if self.chance is None else self.chance.identity(),
        }
        return {**self.nominal.identity(), "robust": robust}

    def start_failure(self, z):
        return self.nominal.start_failure(z)

    def slew(self, gamma):
        """The nominal spacecraft's slew check."""
        return self.nominal.slew(gamma)
