"""Robust design: uncertain scenario fields (`cj.Uncertainty`, its samples, the scenario
file's `[uncertain]` table) and the statistics of J over the samples (`cj.robust_index`,
`cj.RobustObjective`), against their definitions, a Python loop over the samples'
scenarios, central differences and closed forms.

Every simulation here flies one cheap spacecraft (two modes, a 40 s horizon): its floats,
the tolerances among them, are traced, so the module-level jitted functions compile once
per statistic and are shared by the tests."""

from __future__ import annotations

import dataclasses
import math
import re

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

import csid_jax as cj

from .helpers import J, central_difference

# rtol = atol = 1e-10: tight enough that the noise in J from the adaptive steps (a change
# of a step count moves J by ~1e-11 relative) stays far below the finite-difference check's
# 1e-6, and that a batched (vmap) solve rounds like a single one to 1e-12. (At 1e-7 the
# batched and the single J of one sample differ by up to 1e-10 relative: rounding in the
# batched kernels, amplified by the step-size control; still far within the tolerance.)
TIGHT = cj.Scenario(n_modes=2, t_final=40.0, slew_time=30.0, rtol=1e-10, atol=1e-10)
# The same static configuration, looser: the same compiled programs, fewer steps.
LOOSE = cj.Scenario(n_modes=2, t_final=40.0, slew_time=30.0, rtol=1e-7, atol=1e-7)
GAMMA = cj.initial_design("tailored")
N = 3  # samples: enough for a standard deviation and a fractional CVaR tail
PEAK_POINTS = 41  # the chance constraint's trajectory times (1 s apart)

# One jitted program each, shared by the tests (a statistic or chance constraint is
# static: each one compiles its own, so the fast tests use only Mean() here).
robust_value_and_grad = eqx.filter_jit(jax.value_and_grad(cj.robust_index))
robust_index = eqx.filter_jit(cj.robust_index)
sampled_costs = eqx.filter_jit(cj.sampled_costs)
sampled_peaks = eqx.filter_jit(cj.sampled_peaks)
j_and_grad = eqx.filter_jit(jax.value_and_grad(cj.performance_index))


def _paper_with(**spreads) -> cj.Uncertainty:
    """The paper's uncertainty (`cj.paper_uncertainty`: E, density, hub inertia, orbit
    radius, slew time) with some spreads replaced: the same fields in the same order, so
    samples of it reuse the compiled programs."""
    fields = dict(cj.paper_uncertainty().fields)
    for name, spread in spreads.items():
        fields[name] = dataclasses.replace(fields[name], spread=spread)
    return cj.Uncertainty(fields)


def _zero_samples() -> cj.ScenarioSamples:
    """Every spread 0: N copies of the nominal spacecraft."""
    return _paper_with(**{name: 0.0 for name in cj.paper_uncertainty().names}).sample(
        TIGHT, N, seed=3
    )


@pytest.fixture(scope="module")
def samples():
    return cj.paper_uncertainty().sample(TIGHT, N, method="sobol", seed=3)


@pytest.fixture(scope="module")
def per_sample(samples):
    """J and its gradient on each sample's scenario: a Python loop of single solves."""
    out = [j_and_grad(GAMMA, samples.scenario(TIGHT, row)) for row in samples.values]
    return np.array([float(j) for j, _ in out]), np.stack([np.asarray(g) for _, g in out])


@pytest.fixture(scope="module")
def nominal():
    """J and its gradient of the nominal spacecraft (TIGHT itself)."""
    j, g = j_and_grad(GAMMA, TIGHT)
    return float(j), np.asarray(g)


# --- the statistics on plain arrays (no simulation) ------------------------------------


def test_cvar_is_the_mean_of_the_worst_tail():
    values = jnp.arange(1.0, 11.0)
    shuffled = jnp.asarray(np.random.default_rng(0).permutation(np.arange(1.0, 11.0)))
    for v in (values, shuffled):
        assert float(cj.CVaR(0.8)(v)) == pytest.approx(9.5, rel=1e-15)  # (10 + 9) / 2
        assert float(cj.CVaR(0.0)(v)) == pytest.approx(5.5, rel=1e-15)  # the mean
        # A tail of 2.5 samples: 10, 9 and half of 8.
        assert float(cj.CVaR(0.75)(v)) == pytest.approx((10 + 9 + 0.5 * 8) / 2.5, rel=1e-15)
        assert float(cj.CVaR(0.95)(v)) == pytest.approx(10.0, rel=1e-15)  # half a sample: the worst


@pytest.mark.parametrize("alpha", [0.0, 0.3, 0.75, 0.9])
def test_cvar_equals_the_rockafellar_uryasev_minimum(alpha):
    """CVaR_alpha(X) = min_t t + E[(X - t)+] / (1 - alpha) (Rockafellar and Uryasev 2000):
    for the empirical distribution the minimand is piecewise linear in t, with its
    minimum at one of the samples."""
    x = np.random.default_rng(1).lognormal(size=13)
    rockafellar = min(t + np.mean(np.maximum(x - t, 0.0)) / (1 - alpha) for t in x)
    assert float(cj.CVaR(alpha)(jnp.asarray(x))) == pytest.approx(rockafellar, rel=1e-13)


def test_mean_std_against_numpy_and_its_gradient():
    x = np.random.default_rng(2).normal(3.0, 0.5, size=7)
    for k in (0.0, 1.0, 2.0):
        expected = np.mean(x) + k * np.std(x, ddof=1)
        assert float(cj.MeanStd(k)(jnp.asarray(x))) == pytest.approx(expected, rel=1e-14)
        # d/dx_i [mean + k std] = 1/n + k (x_i - mean) / ((n - 1) std)
        grad = np.asarray(jax.grad(cj.MeanStd(k))(jnp.asarray(x)))
        closed = 1 / x.size + k * (x - x.mean()) / ((x.size - 1) * np.std(x, ddof=1))
        np.testing.assert_allclose(grad, closed, rtol=1e-12)
    assert float(cj.Mean()(jnp.asarray(x))) == pytest.approx(np.mean(x), rel=1e-15)
    # Equal values: the standard deviation is 0, its gradient finite (sqrt's is not at 0).
    equal = jnp.full(4, 2.5)
    assert float(cj.MeanStd(2.0)(equal)) == 2.5
    np.testing.assert_array_equal(jax.grad(cj.MeanStd(2.0))(equal), np.full(4, 0.25))


def test_chance_estimate_is_a_mean_of_logistic_functions_within_its_bound():
    peaks = jnp.asarray(np.random.default_rng(4).uniform(0.5, 1.5, size=9))
    chance = cj.ChanceConstraint(
        "tip_deflection", bound=1.0, probability=0.2, weight=50.0, width=0.1
    )
    x = (np.asarray(peaks) - 1.0) / 0.1
    estimate = float(chance.estimate(peaks))
    assert estimate == pytest.approx(np.mean(1 / (1 + np.exp(-x))), rel=1e-14)
    frequency = np.mean(np.asarray(peaks) > 1.0)  # 6 of 9
    assert float(chance.frequency(peaks)) == pytest.approx(
        frequency, rel=1e-7
    )  # float32: see below
    assert abs(estimate - frequency) <= float(chance.error_bound(peaks))
    assert float(chance.error_bound(peaks)) == pytest.approx(np.mean(np.exp(-np.abs(x))), rel=1e-14)
    # The penalty: weight max(0, P~ - probability)^2, zero when the estimate is below it.
    assert float(chance.penalty(peaks)) == pytest.approx(
        50.0 * max(estimate - 0.2, 0.0) ** 2, rel=1e-14
    )
    assert float(cj.ChanceConstraint("torque", bound=10.0, probability=0.2).penalty(peaks)) == 0.0
    assert cj.ChanceConstraint("torque", bound=10.0, probability=0.2).scale == pytest.approx(
        0.5
    )  # 5 %


def test_chance_frequency_is_float64():
    peaks = jnp.asarray([0.5, 1.5, 2.5])
    frequency = cj.ChanceConstraint("torque", bound=1.0, probability=0.1).frequency(peaks)
    assert frequency.dtype == jnp.float64
    assert float(frequency) == 2 / 3


# --- sampling ---------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["sobol", "lhs", "random"])
def test_samples_lie_within_the_declared_support(method):
    uncertainty = cj.Uncertainty(
        {
            "hub_inertia": cj.Uncertain("uniform", 0.1, relative=True),  # 130 +- 13 kg m^2
            "orbit_radius": cj.Uncertain("uniform", 50e3),  # R0 +- 50 km
            "slew_time": cj.Uncertain("normal", 2.0, truncate=1.5),  # 60 +- 3 s
            "youngs_modulus": cj.Uncertain("lognormal", 0.05, relative=True),
        }
    )
    scenario = cj.Scenario()
    s = uncertainty.sample(scenario, 1024, method=method, seed=11)
    assert s.names == uncertainty.names and s.values.shape == (1024, 4)
    inertia, radius, slew, modulus = np.asarray(s.values).T
    for x, center, half in (
        (inertia, 130.0, 13.0),
        (radius, float(scenario.orbit_radius), 50e3),
        (slew, 60.0, 3.0),
    ):
        assert np.all(np.abs(x - center) <= half * (1 + 1e-12)), method
        # ... and fill it: the extremes of 1024 draws lie within 2 % of the ends.
        assert x.min() < center - 0.96 * half and x.max() > center + 0.96 * half, method
    assert np.all(modulus > 0)
    # The marginals themselves (Kolmogorov-Smirnov): a clipped normal, or a uniform, fails.
    for x, law in (
        (inertia, stats.uniform(117.0, 26.0)),
        (slew, stats.truncnorm(-1.5, 1.5, loc=60.0, scale=2.0)),
        (np.log(modulus / 70e9), stats.norm(0.0, 0.05)),
    ):
        assert stats.kstest(x, law.cdf).pvalue > 1e-3, method


def test_the_same_seed_gives_the_same_samples():
    uncertainty = cj.paper_uncertainty()
    for method in ("sobol", "lhs", "random"):
        a = uncertainty.sample(TIGHT, 16, method=method, seed=5)
        b = uncertainty.sample(TIGHT, 16, method=method, seed=5)
        c = uncertainty.sample(TIGHT, 16, method=method, seed=6)
        np.testing.assert_array_equal(a.values, b.values)
        assert not np.any(np.asarray(a.values) == np.asarray(c.values)), method
        assert a.identity() == {
            "names": list(uncertainty.names),
            "n": 16,
            "method": method,
            "seed": 5,
        }


@pytest.mark.parametrize("method", ["sobol", "random"])
def test_correlation_is_imposed_and_the_marginals_kept(method):
    """Two normals with correlation 0.8 through the Gaussian copula: for normal marginals
    the copula's correlation is the Pearson correlation itself."""
    uncertainty = cj.Uncertainty(
        {"theta0": cj.Uncertain("normal", 0.1), "theta_rate0": cj.Uncertain("normal", 1e-3)},
        correlation=[[1.0, 0.8], [0.8, 1.0]],
    )
    theta, rate = np.asarray(uncertainty.sample(TIGHT, 4096, method=method, seed=2).values).T
    assert abs(np.corrcoef(theta, rate)[0, 1] - 0.8) < 0.03
    assert np.mean(theta) == pytest.approx(math.pi / 4, abs=0.01) and np.mean(
        rate
    ) == pytest.approx(0.0, abs=1e-4)
    assert np.std(theta) == pytest.approx(0.1, rel=0.05) and np.std(rate) == pytest.approx(
        1e-3, rel=0.05
    )
    independent = (
        cj.Uncertainty(dict(uncertainty.fields)).sample(TIGHT, 4096, method=method, seed=2).values
    )
    assert abs(np.corrcoef(np.asarray(independent).T)[0, 1]) < 0.05


def test_lognormal_median_is_the_center():
    """ln(value) ~ N(ln center, spread^2): the median is the center, the mean
    center exp(spread^2 / 2) (13 % above it for spread 0.5)."""
    uncertainty = cj.Uncertainty({"youngs_modulus": cj.Uncertain("lognormal", 0.5, relative=True)})
    (x,) = np.asarray(uncertainty.sample(TIGHT, 4096, method="random", seed=8).values).T
    assert np.median(x) == pytest.approx(70e9, rel=0.03)
    assert np.mean(x) == pytest.approx(70e9 * math.exp(0.125), rel=0.03)
    assert np.std(np.log(x)) == pytest.approx(0.5, rel=0.05)
    centered = cj.Uncertainty(
        {"youngs_modulus": cj.Uncertain("lognormal", 0.5, center=60e9, relative=True)}
    )
    assert np.median(centered.sample(TIGHT, 4096, method="random", seed=8).values) == pytest.approx(
        60e9, rel=0.03
    )


# --- bad input --------------------------------------------------------------------------


def test_bad_uncertainties_are_refused_naming_the_field():
    with pytest.raises(ValueError, match="'youngs_modulu' is not a scalar float of Scenario"):
        cj.Uncertainty({"youngs_modulu": cj.Uncertain("uniform", 1e9)}).sample(TIGHT, 4)
    with pytest.raises(ValueError, match=r"youngs_modulus\.spread .* must be >= 0"):
        cj.Uncertainty({"youngs_modulus": cj.Uncertain("uniform", -1e9)})
    with pytest.raises(ValueError, match="density ~ normal.*without truncation"):
        cj.Uncertainty({"density": cj.Uncertain("normal", 100.0)}).sample(TIGHT, 4)
    # Truncated where it stays positive, it is accepted; truncated below zero, refused.
    cj.Uncertainty({"density": cj.Uncertain("normal", 100.0, truncate=3.0)}).sample(TIGHT, 4)
    with pytest.raises(ValueError, match="density ~ normal"):
        cj.Uncertainty({"density": cj.Uncertain("normal", 1000.0, truncate=3.0)}).sample(TIGHT, 4)
    with pytest.raises(ValueError, match="youngs_modulus is lognormal.*relative=True"):
        cj.Uncertainty({"youngs_modulus": cj.Uncertain("lognormal", 0.05)})
    with pytest.raises(ValueError, match=r"hub_inertia\.distribution must be one of"):
        cj.Uncertainty({"hub_inertia": cj.Uncertain("gaussian", 1.0)})
    with pytest.raises(ValueError, match=r"hub_inertia\.truncate applies to a normal"):
        cj.Uncertainty({"hub_inertia": cj.Uncertain("uniform", 1.0, truncate=2.0)})
    with pytest.raises(
        ValueError,
        match=r"Uncertainty\.sample: samples\[\d+\] \(slew_time = [\d.]+ s\) .*t_final = .* must be at least slew_time",
    ):
        cj.Uncertainty({"slew_time": cj.Uncertain("uniform", 15.0)}).sample(TIGHT, 8)
    # A bound Scenario checks beyond the lower one: the Poisson ratio's 0.5, per sample.
    with pytest.raises(
        ValueError,
        match=r"samples\[\d+\] \(poisson_ratio = [\d.]+\) .*poisson_ratio must be in \(-1, 0.5\]",
    ):
        cj.Uncertainty({"poisson_ratio": cj.Uncertain("uniform", 0.3)}).sample(
            cj.SpatialScenario(), 8
        )
    with pytest.raises(ValueError, match="density.relative must be True or False"):
        cj.Uncertainty({"density": cj.Uncertain("uniform", 0.1, relative="no")})
    with pytest.raises(ValueError, match="theta_rate0 has a relative spread about a center of 0"):
        cj.Uncertainty({"theta_rate0": cj.Uncertain("uniform", 0.1, relative=True)}).sample(
            TIGHT, 4
        )
    with pytest.raises(ValueError, match="non-empty"):
        cj.Uncertainty({})


def test_absurd_spreads_are_refused_with_the_fraction_meant():
    """A percentage given as a fraction (50 for 50 %): a lognormal spread above 2 (the std
    of ln(value)) or a relative normal/uniform spread above 1 is refused at once, with
    the 1st and 99th percentiles of the lognormal's factor and the fraction meant."""
    low, high = stats.lognorm(s=50.0).ppf([0.01, 0.99])  # the factor exp(50 Z)
    with pytest.raises(
        ValueError,
        match=rf"density ~ lognormal with spread 50 .* by {re.escape(f'{low:.2g}')} at the 1st percentile and by "
        rf"{re.escape(f'{high:.2g}')} at the 99th.*If 50 % was meant, give spread=0\.5\.",
    ):
        cj.Uncertainty({"density": cj.Uncertain("lognormal", 50.0, relative=True)})
    cj.Uncertainty({"density": cj.Uncertain("lognormal", 2.0, relative=True)})  # the widest taken
    with pytest.raises(ValueError, match="density ~ lognormal with spread 2.01"):
        cj.Uncertainty({"density": cj.Uncertain("lognormal", 2.01, relative=True)})
    # No fraction to suggest where 1 % of the spread is still too wide; an exp that would overflow.
    with pytest.raises(ValueError, match=r"by e\^-1163 at the 1st percentile .*no tolerance\.$"):
        cj.Uncertainty({"density": cj.Uncertain("lognormal", 500.0, relative=True)})
    # theta0 may cross zero, so the support check would take 1000 % of it: refused as relative.
    with pytest.raises(
        ValueError, match=r"theta0 has a relative spread of 10, 1000 % .*give spread=0\.1\."
    ):
        cj.Uncertainty({"theta0": cj.Uncertain("uniform", 10.0, relative=True)})
    with pytest.raises(ValueError, match=r"slew_time has a relative spread of 2"):
        cj.Uncertainty({"slew_time": cj.Uncertain("normal", 2.0, relative=True, truncate=3.0)})
    cj.Uncertainty({"theta0": cj.Uncertain("uniform", 1.0, relative=True)}).sample(
        TIGHT, 4
    )  # 100 %
    cj.Uncertainty({"theta0": cj.Uncertain("uniform", 10 * math.pi / 4)}).sample(
        TIGHT, 4
    )  # in SI units
    # A relative half-width of 100 % takes a positive field to 0: refused by the support check.
    with pytest.raises(
        ValueError, match=r"density ~ uniform\(center 2800, spread 2800\) can give density = 0"
    ):
        cj.Uncertainty({"density": cj.Uncertain("uniform", 1.0, relative=True)}).sample(TIGHT, 4)


# Every public function taking samples, on input it must refuse before any solve.
ENTRIES = {
    "robust_index": lambda s: cj.robust_index(GAMMA, TIGHT, s),
    "sampled_costs": lambda s: cj.sampled_costs(GAMMA, TIGHT, s),
    "sampled_peaks": lambda s: cj.sampled_peaks(GAMMA, TIGHT, s, "torque", PEAK_POINTS),
    "RobustObjective": lambda s: cj.RobustObjective(TIGHT, s),
    "ScenarioSamples.check": lambda s: s.check(TIGHT),
}


@pytest.mark.parametrize("who", ENTRIES)
def test_every_entry_refuses_samples_that_do_not_fit_their_names(who):
    """Three columns for one name: the extra ones are refused, not dropped (the first
    column's J), naming the argument and the shapes."""
    call = ENTRIES[who]
    for values in (jnp.ones((2, 3)), jnp.ones(2), jnp.ones((0, 1))):
        shape = re.escape(str(values.shape))
        with pytest.raises(
            ValueError,
            match=rf"^{re.escape(who)}: samples\.values must have shape \(n, 1\).*got {shape}",
        ):
            call(cj.ScenarioSamples(values=values, names=("density",)))
    with pytest.raises(ValueError, match=rf"^{re.escape(who)}: samples\.names repeats a field"):
        call(cj.ScenarioSamples(values=jnp.ones((2, 2)), names=("density", "density")))
    if who != "ScenarioSamples.check":  # a method of the samples themselves
        with pytest.raises(
            TypeError, match=rf"^{re.escape(who)}: samples must be cj\.ScenarioSamples"
        ):
            call(jnp.ones((2, 1)))


def test_the_shape_is_checked_under_jit_too():
    """Traced samples (the caller's jit) keep their shapes: the same refusal, at trace time."""
    extra = cj.ScenarioSamples(values=jnp.ones((2, 3)), names=("density",))
    for jitted in (robust_index, sampled_costs):
        with pytest.raises(
            ValueError, match=r"samples\.values must have shape \(n, 1\).*got \(2, 3\)"
        ):
            jitted(GAMMA, TIGHT, extra)


@pytest.mark.parametrize("who", ENTRIES)
def test_every_entry_names_the_invalid_sample(who):
    """An invalid sample is refused eagerly, naming its index, its fields and values in
    SI units and Scenario's reason, instead of a runtime check inside the batched solve
    that cannot say which sample failed."""
    values = np.tile([2800.0, 70e9], (5, 1))
    values[3, 0] = -5.0
    with pytest.raises(
        ValueError,
        match=rf"^{re.escape(who)}: samples\[3\] \(density = -5 kg/m\^3, youngs_modulus = 7e\+10 Pa\) is not a "
        r"valid scenario: Scenario\.density must be positive, got -5\.0\.$",
    ):
        ENTRIES[who](
            cj.ScenarioSamples(values=jnp.asarray(values), names=("density", "youngs_modulus"))
        )
    # Fields checked together: a sample whose slew ends after t_final (40 s).
    late = cj.ScenarioSamples(values=jnp.asarray([[30.0], [45.0]]), names=("slew_time",))
    with pytest.raises(
        ValueError,
        match=r"samples\[1\] \(slew_time = 45 s\) .*t_final = 40 s must be at least slew_time",
    ):
        ENTRIES[who](late)


def test_an_uncertainty_prints_each_field():
    text = repr(cj.paper_uncertainty())
    assert str(cj.paper_uncertainty()) == text and "object at 0x" not in text
    assert text.splitlines() == [
        "Uncertainty: 5 fields, independent",
        "  youngs_modulus: lognormal, median the scenario's value, std of ln 0.05 (about 5 %)",
        "  density: lognormal, median the scenario's value, std of ln 0.03 (about 3 %)",
        "  hub_inertia: lognormal, median the scenario's value, std of ln 0.1 (about 10 %)",
        "  orbit_radius: uniform, midpoint the scenario's value, half-width 50000 m",
        "  slew_time: normal, mean the scenario's value, std 2 % of the center, truncated at +-3 std",
    ]
    correlated = cj.Uncertainty(
        {
            "density": cj.Uncertain("normal", 100.0, center=2700.0, truncate=3.0),
            "theta_rate0": cj.Uncertain("normal", 1e-3),
        },
        correlation=[[1.0, 0.8], [0.8, 1.0]],
    )
    assert repr(correlated).splitlines() == [
        "Uncertainty: 2 fields, correlated (Gaussian copula)",
        "  density: normal, mean 2700 kg/m^3, std 100 kg/m^3, truncated at +-3 std",
        "  theta_rate0: normal, mean the scenario's value, std 0.001 rad/s",
        "  correlation: density-theta_rate0 0.8",
    ]
    # One Uncertain knows no field, so no unit; its repr stays the dataclass's.
    assert (
        str(cj.Uncertain("uniform", 0.1, center=130.0, relative=True))
        == "uniform, midpoint 130, half-width 10 % of the center"
    )
    assert repr(cj.Uncertain("uniform", 0.1)).startswith(
        "Uncertain(distribution='uniform', spread=0.1"
    )


def test_bad_correlations_are_refused():
    fields = {"theta0": cj.Uncertain("normal", 0.1), "theta_rate0": cj.Uncertain("normal", 1e-3)}
    with pytest.raises(ValueError, match="correlation must be positive definite"):
        cj.Uncertainty(fields, correlation=[[1.0, 1.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match=r"correlation must be a finite \(2, 2\) matrix"):
        cj.Uncertainty(fields, correlation=np.eye(3))
    with pytest.raises(ValueError, match="correlation must be symmetric"):
        cj.Uncertainty(fields, correlation=[[1.0, 0.5], [0.4, 1.0]])
    fields3 = {**fields, "slew_angle": cj.Uncertain("normal", 0.01)}
    not_definite = [[1.0, 0.9, -0.9], [0.9, 1.0, 0.9], [-0.9, 0.9, 1.0]]  # eigenvalue -0.8
    with pytest.raises(ValueError, match="correlation must be positive definite"):
        cj.Uncertainty(fields3, correlation=not_definite)


def test_a_robust_objective_refuses_too_few_samples(samples):
    one = cj.ScenarioSamples(values=samples.values[:1], names=samples.names)
    with pytest.raises(ValueError, match="MeanStd needs at least 2 samples"):
        cj.RobustObjective(TIGHT, one, cj.MeanStd(2.0))
    cj.RobustObjective(TIGHT, one, cj.Mean())  # the mean of one sample is defined
    with pytest.raises(ValueError, match="CVaR.alpha"):
        cj.CVaR(1.0)
    with pytest.raises(ValueError, match="MeanStd.k"):
        cj.MeanStd(-1.0)
    with pytest.raises(ValueError, match="ChanceConstraint.bound"):
        cj.ChanceConstraint("torque", bound=0.0, probability=0.1)
    with pytest.raises(ValueError, match="ChanceConstraint.quantity"):
        cj.ChanceConstraint("deflection", bound=1.0, probability=0.1)
    spatial_only = cj.ScenarioSamples(values=jnp.ones((2, 1)), names=("roll0",))
    with pytest.raises(ValueError, match="roll0"):
        cj.RobustObjective(TIGHT, spatial_only)


# --- the scenario file ------------------------------------------------------------------

SCENARIO_FILE = """\
hub_mass = 150.0
n_modes = 2
calibrate_weights = false

[uncertain.youngs_modulus]
distribution = "lognormal"   # normal, uniform or lognormal
spread = 0.05                # std of ln E: 5 %
relative = true
[uncertain.slew_time]
distribution = "normal"
spread = 0.6                 # s
truncate = 3.0
[uncertain]
correlation = [[1.0, 0.3], [0.3, 1.0]]
"""


def test_a_scenario_file_declares_its_uncertain_fields(tmp_path):
    path = tmp_path / "craft.toml"
    path.write_text(SCENARIO_FILE)
    plain = tmp_path / "plain.toml"
    plain.write_text(SCENARIO_FILE.split("\n[uncertain")[0] + "\n")
    scenario = cj.load_scenario(path)
    assert float(scenario.hub_mass) == 150.0 and scenario.n_modes == 2
    assert cj.scenario_to_mapping(scenario) == cj.scenario_to_mapping(cj.load_scenario(plain))

    uncertainty = cj.load_uncertainty(path)
    assert uncertainty.fields == {
        "youngs_modulus": cj.Uncertain("lognormal", 0.05, relative=True),
        "slew_time": cj.Uncertain("normal", 0.6, truncate=3.0),
    }
    np.testing.assert_array_equal(uncertainty.correlation, [[1.0, 0.3], [0.3, 1.0]])
    mapping = uncertainty.to_mapping()
    again = cj.uncertainty_from_mapping(mapping)
    assert again.fields == uncertainty.fields and again.to_mapping() == mapping
    np.testing.assert_array_equal(again.correlation, uncertainty.correlation)
    # The same declaration gives the same samples, whichever way it was read.
    np.testing.assert_array_equal(
        again.sample(scenario, 8, seed=1).values, uncertainty.sample(scenario, 8, seed=1).values
    )
    # Independent fields write no correlation, and read back as independent.
    independent = cj.Uncertainty(dict(uncertainty.fields))
    assert "correlation" not in independent.to_mapping()
    np.testing.assert_array_equal(
        cj.uncertainty_from_mapping(independent.to_mapping()).correlation, np.eye(2)
    )


def test_a_bad_uncertain_table_is_refused_naming_the_file_and_the_key(tmp_path):
    path = tmp_path / "craft.toml"
    path.write_text(SCENARIO_FILE.replace("truncate = 3.0", "truncate = 3.0\nsigma = 2.0"))
    with pytest.raises(ValueError, match=r"craft\.toml.*slew_time.*unknown: \['sigma'\]"):
        cj.load_uncertainty(path)
    path.write_text(SCENARIO_FILE.replace("spread = 0.6                 # s\n", ""))
    with pytest.raises(ValueError, match=r"craft\.toml.*slew_time needs distribution and spread"):
        cj.load_uncertainty(path)
    path.write_text(SCENARIO_FILE.replace("relative = true", "relative = 1"))
    with pytest.raises(ValueError, match=r"youngs_modulus\.relative must be true or false"):
        cj.load_uncertainty(path)
    path.write_text(
        SCENARIO_FILE.replace("[[1.0, 0.3], [0.3, 1.0]]", "[[1.0, 0.3], [0.3, 1.0], [0.0, 0.0]]")
    )
    with pytest.raises(
        ValueError, match=r"craft\.toml.*correlation must be a finite \(2, 2\) matrix"
    ):
        cj.load_uncertainty(path)
    path.write_text(SCENARIO_FILE.replace("[uncertain]\n", "[uncertain]\nseed = 3\n"))
    with pytest.raises(ValueError, match=r"craft\.toml.*seed must be a table"):
        cj.load_uncertainty(path)
    path.write_text(SCENARIO_FILE.split("\n[uncertain")[0] + "\n")
    with pytest.raises(ValueError, match=r"craft\.toml has no \[uncertain\] table"):
        cj.load_uncertainty(path)
    # A misspelt field is refused on loading, naming the file and the field.
    path.write_text(SCENARIO_FILE.replace("uncertain.youngs_modulus", "uncertain.youngs_modulu"))
    with pytest.raises(
        ValueError, match=r"craft\.toml.*'youngs_modulu' is not a scalar float of Scenario"
    ):
        cj.load_uncertainty(path)


# --- the robust objectives on simulations -----------------------------------------------


def test_vmap_over_samples_equals_a_loop_over_their_scenarios(samples, per_sample):
    costs, steps = sampled_costs(GAMMA, TIGHT, samples)
    loop, _ = per_sample
    np.testing.assert_allclose(np.asarray(costs), loop, rtol=1e-12)
    assert np.all(np.asarray(steps) > 0)
    # The samples do differ: J spreads over them by far more than the tolerance.
    assert np.ptp(loop) > 1e-4 * np.mean(loop)


def test_mean_gradient_against_central_differences_and_the_samples(samples, per_sample):
    """The samples are fixed, so d mean(J) / d gamma is the mean of the samples' own
    gradients; it is also the derivative of the sampled objective (central differences)."""
    f, g = robust_value_and_grad(GAMMA, TIGHT, samples)
    loop, grads = per_sample
    assert float(f) == pytest.approx(np.mean(loop), rel=1e-12)
    np.testing.assert_allclose(
        np.asarray(g), grads.mean(axis=0), rtol=1e-10, atol=1e-12 * np.abs(grads).max()
    )

    def sampled_mean(gamma):
        return float(jnp.mean(sampled_costs(gamma, TIGHT, samples)[0]))

    # Step 1e-4 relative: J moves by ~1e-11 relative where a perturbation changes a step
    # count (noise / 2h ~ 1e-7 of the gradient), the truncation error is ~1e-8.
    for name in ("xi_1", "xi_7", "G2"):
        i = TIGHT.design.names.index(name)
        fd = central_difference(sampled_mean, GAMMA, i, rel_step=1e-4)
        assert abs(float(g[i]) - fd) <= 1e-6 * abs(fd), (name, float(g[i]), fd)


def test_zero_variance_gives_the_nominal_objective(nominal):
    """With every spread 0 each sample is the nominal spacecraft: each statistic of the
    samples' J is J, a chance constraint far beyond the peak adds nothing."""
    zero = _zero_samples()
    np.testing.assert_array_equal(zero.values, np.tile(zero.values[:1], (N, 1)))
    j, grad = nominal
    f, g = robust_value_and_grad(GAMMA, TIGHT, zero)
    assert float(f) == pytest.approx(j, rel=1e-12)
    np.testing.assert_allclose(np.asarray(g), grad, rtol=1e-10, atol=1e-12 * np.abs(grad).max())
    costs = sampled_costs(GAMMA, TIGHT, zero)[0]
    for statistic in (cj.Mean(), cj.MeanStd(2.0), cj.CVaR(0.9), cj.CVaR(0.0)):
        assert float(statistic(costs)) == pytest.approx(j, rel=1e-12), statistic


@pytest.mark.slow
def test_zero_variance_through_each_robust_objective(nominal):
    """The same through `cj.robust_index` with each statistic and a chance constraint
    (each compiles its own program), and MeanStd's gradient: finite, J's own (the standard deviation's gradient
    is 0 at zero variance, where sqrt's is infinite)."""
    zero = _zero_samples()
    j, grad = nominal
    f, g = robust_value_and_grad(GAMMA, TIGHT, zero, cj.MeanStd(2.0))
    assert float(f) == pytest.approx(j, rel=1e-12)
    assert np.all(np.isfinite(np.asarray(g)))
    np.testing.assert_allclose(np.asarray(g), grad, rtol=1e-10, atol=1e-12 * np.abs(grad).max())
    assert float(robust_index(GAMMA, TIGHT, zero, cj.CVaR(0.9))) == pytest.approx(j, rel=1e-12)
    # 100 m at the tip of a 20 m beam: the logistic is ~exp(-20), below the probability.
    far = cj.ChanceConstraint("tip_deflection", bound=100.0, probability=0.1, points=PEAK_POINTS)
    assert float(robust_index(GAMMA, TIGHT, zero, cj.Mean(), far)) == pytest.approx(j, rel=1e-12)


@pytest.mark.slow
def test_the_chance_estimate_against_the_sampled_frequency(samples):
    """The logistic estimate P~ of P(peak > bound) against the sampled frequency on the
    samples' simulated tip-deflection peaks, for bounds at, between and beyond them."""
    peaks = np.asarray(sampled_peaks(GAMMA, LOOSE, samples, "tip_deflection", PEAK_POINTS))
    assert np.all(np.isfinite(peaks)) and np.all(peaks > 0) and np.ptp(peaks) > 0
    low, middle, high = np.sort(peaks)
    for bound in (middle, 0.5 * (low + middle), 0.9 * low, high):
        chance = cj.ChanceConstraint("tip_deflection", bound=float(bound), probability=0.1)
        estimate, frequency = float(chance.estimate(peaks)), np.mean(peaks > bound)
        assert float(chance.frequency(peaks)) == pytest.approx(frequency, rel=1e-7)
        assert abs(estimate - frequency) <= float(chance.error_bound(peaks))
        logistic = 1 / (1 + np.exp(-(peaks - bound) / (0.05 * bound)))  # width: 5 % of the bound
        assert estimate == pytest.approx(np.mean(logistic), rel=1e-14)
    # A narrow logistic is the indicator: the estimate is the frequency (a bound between samples).
    bound = 0.5 * (low + middle)
    sharp = cj.ChanceConstraint(
        "tip_deflection",
        bound=float(bound),
        probability=0.1,
        width=float(np.min(np.abs(peaks - bound)) / 50),
    )
    assert float(sharp.estimate(peaks)) == pytest.approx(2 / 3, abs=1e-15)  # two of three above
    assert float(sharp.error_bound(peaks)) < 1e-20


def test_a_larger_spread_changes_mean_std():
    """Only E uncertain: to first order J - J0 = (dJ/d ln E) spread z, so std(J) grows
    in proportion to the spread (twice the spread, about twice the standard deviation),
    and with it MeanStd = mean + 2 std."""
    zeros = {name: 0.0 for name in cj.paper_uncertainty().names}
    values, stds = [], []
    for spread in (0.02, 0.04):
        s = _paper_with(**{**zeros, "youngs_modulus": spread}).sample(LOOSE, N, seed=3)
        costs = np.asarray(sampled_costs(GAMMA, LOOSE, s)[0])
        values.append(float(cj.MeanStd(2.0)(jnp.asarray(costs))))
        stds.append(np.std(costs, ddof=1))
    assert stds[0] > 1e-3 * values[0] and stds[1] / stds[0] == pytest.approx(2.0, rel=0.1), stds
    assert values[1] > 1.01 * values[0], values  # (647 -> 675 here)


@pytest.mark.slow
def test_gauss_newton_metric_is_symmetric_positive_semidefinite(samples):
    objective = cj.RobustObjective(LOOSE, samples, cj.MeanStd(1.0))
    z = jnp.asarray(LOOSE.design.to_scaled(GAMMA))
    f, g = objective.value_and_grad(z)
    f2, g2, h = objective.value_grad_hessian(z)
    assert float(f2) == pytest.approx(float(f), rel=1e-10)
    np.testing.assert_allclose(
        np.asarray(g2), np.asarray(g), rtol=1e-8, atol=1e-10 * float(jnp.abs(g).max())
    )
    h = np.asarray(h)
    np.testing.assert_allclose(h, h.T, rtol=0, atol=1e-12 * np.abs(h).max())
    assert np.linalg.eigvalsh(h).min() >= -1e-10 * np.abs(h).max()
    assert objective.last_values.shape == (N,)


@pytest.mark.slow
def test_the_robust_mean_on_the_3d_model():
    spatial = cj.SpatialScenario(
        n_modes=2, n_modes_out=1, t_final=40.0, slew_time=30.0, rtol=1e-10, atol=1e-10
    )
    s = cj.paper_uncertainty().sample(spatial, N, seed=3)
    f, g = robust_value_and_grad(GAMMA, spatial, s)
    loop = [float(J(GAMMA, s.scenario(spatial, row))) for row in s.values]
    assert float(f) == pytest.approx(np.mean(loop), rel=1e-12)
    assert np.all(np.isfinite(np.asarray(g))) and np.any(np.asarray(g) != 0)


def test_mean_std_of_equal_values_has_zero_variance_and_curvature():
    """Equal J's: std exactly 0 (not the mean's rounding, ~1e-17), so the Gauss-Newton
    metric's curvature term psd(d^2 stat / dJ^2) is zero, not ~1e13; the gradient is the mean's."""
    values = jnp.full(16, 0.1)
    statistic = cj.MeanStd(2.0)
    assert float(statistic(values)) == pytest.approx(0.1, rel=1e-15)
    np.testing.assert_array_equal(np.asarray(jax.grad(statistic)(values)), np.full(16, 1 / 16))
    assert float(jnp.max(jnp.abs(jax.hessian(statistic)(values)))) == 0.0


def test_a_run_refuses_a_bad_robust_table_where_it_is_made():
    from experiments.engine.tasks import Run

    table = {
        "uncertainty": cj.paper_uncertainty().to_mapping(),
        "n_samples": 4,
        "statistic": {"kind": "mean"},
    }
    base = dict(key="r", scenario={}, constraints="CU", gamma0=tuple(range(14)))
    Run(**base, robust=table)  # a good one is taken
    with pytest.raises(ValueError, match="statistic table"):
        Run(**base, robust={**table, "statistic": "mean"})
    with pytest.raises(ValueError, match="unexpected keyword argument 'alpha'"):
        Run(**base, robust={**table, "statistic": {"kind": "mean_std", "alpha": 0.9}})
    with pytest.raises(ValueError, match="MeanStd needs at least 2 samples"):
        Run(**base, robust={**table, "n_samples": 1, "statistic": {"kind": "mean_std", "k": 2.0}})
    with pytest.raises(ValueError, match="n_samples must be an int"):
        Run(**base, robust={**table, "n_samples": 4.7})
    with pytest.raises(ValueError, match="ChanceConstraint.quantity"):
        Run(
            **base,
            robust={**table, "chance": {"quantity": "tip", "bound": 0.1, "probability": 0.05}},
        )
