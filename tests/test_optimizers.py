"""Each optimizer on small problems with known minima (no simulation involved)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj


class FakeScenario:
    n_sections = 3


def quadratic_problem(label, center, weights, area_sum=3.0):
    """J(z) = sum w (z - c)^2 over z = [xi(3), log G(4)], areas in a constraint set."""
    center, weights = jnp.asarray(center), jnp.asarray(weights)

    def f(z):
        return jnp.sum(weights * (z - center) ** 2)

    vg = jax.jit(jax.value_and_grad(f))
    return cj.Problem(
        FakeScenario(),
        cj.ConstraintSet(label, area_sum=area_sum),
        value=jax.jit(f),
        value_and_grad=vg,
    )


CENTER = [1.8, 1.0, 0.2, 0.5, -1.0, 2.0, 0.0]  # areas pull outside the box [0.5, 1.5]
WEIGHTS = [1.0, 3.0, 0.5, 2.0, 1.0, 0.3, 5.0]


def known_minimum(label):
    c = np.array(CENTER)
    xi = c[:3].copy()
    if label == "CU":
        xi = np.clip(xi, 0.5, 1.5)
    elif label == "CC":
        # min sum w (xi - c)^2, sum xi = 3, 0.5 <= xi <= 1.5: xi = clip(c - lam / w).
        w = np.array(WEIGHTS[:3])
        lo, hi = -100.0, 100.0
        for _ in range(200):
            lam = 0.5 * (lo + hi)
            s = np.clip(c[:3] - lam / (2 * w), 0.5, 1.5).sum()
            lo, hi = (lam, hi) if s > 3 else (lo, lam)
        xi = np.clip(c[:3] - lam / (2 * w), 0.5, 1.5)
    return np.concatenate([xi, c[3:]])


@pytest.mark.parametrize("label", ["CU", "CC"])
@pytest.mark.parametrize("name", ["bfgs", "spg", "paper", "adam"])
def test_optimizers_reach_the_known_minimum(label, name):
    problem = quadratic_problem(label, CENTER, WEIGHTS)
    options = {"bfgs": {}, "spg": {}, "paper": {"step_size": 0.02}, "adam": {"learning_rate": 0.05}}[name]
    optimizer = cj.OPTIMIZERS[name](**options)
    z0 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    # The paper's fixed-length normalised steps and Adam only settle near the minimum.
    exact = name in ("bfgs", "spg")
    record = cj.minimize(problem, optimizer, z0, max_iter=1500, gtol=1e-5 if exact else 2e-3)
    z = np.array(record["state"]["z"])
    expected = known_minimum(label)
    tol = 3e-5 if exact else 3e-2  # gtol / (2 min weight) for the exact methods
    np.testing.assert_allclose(z, expected, atol=tol)
    if exact:
        assert record["reason"] == "gradient tolerance"
        assert record["iteration"] < (30 if name == "bfgs" else 100)
    if label == "CC":
        np.testing.assert_allclose(z[:3].sum(), 3.0, atol=1e-10)


@pytest.mark.parametrize("name", ["bfgs", "spg"])
def test_failed_simulation_rejects_the_step_and_the_run_goes_on(name):
    """J = NaN (a failed solve) for log G2 > 2.5: the long first step lands there; SPG
    must back off and still reach the minimum (log G2 = 2), not crash."""
    c, w = jnp.asarray(CENTER), jnp.asarray(WEIGHTS)

    def f(z):
        return jnp.where(z[5] > 2.5, jnp.nan, jnp.sum(w * (z - c) ** 2))

    problem = cj.Problem(
        FakeScenario(), cj.ConstraintSet("CU"), value=jax.jit(f), value_and_grad=jax.jit(jax.value_and_grad(f))
    )
    z0 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    record = cj.minimize(problem, cj.OPTIMIZERS[name](first_step=5.0), z0, max_iter=200, gtol=1e-6)
    assert record["n_failures"] > 0
    assert record["reason"] == "gradient tolerance"
    np.testing.assert_allclose(record["state"]["z"], known_minimum("CU"), atol=1e-5)


def test_scaled_variables_round_trip():
    gamma = cj.initial_design("tailored")
    z = cj.to_scaled(gamma, 10)
    np.testing.assert_allclose(cj.from_scaled(z, 10), gamma, rtol=1e-15)
    with pytest.raises(ValueError, match="positive"):
        cj.to_scaled(gamma.at[12].set(-1.0), 10)


def test_bfgs_restarts_its_metric_when_the_quasi_newton_step_fails():
    # A metric 1e-12 times too small proposes a step far past the minimum that 30
    # halvings cannot bring back: the step must restart from the projected gradient.
    problem = quadratic_problem("CU", CENTER, WEIGHTS)
    optimizer = cj.ProjectedBFGS()
    z = problem.project(np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
    f, g = problem.value_and_grad(z)
    state = optimizer.init(problem, z, f, g)
    state["hessian"] = (1e-12 * np.eye(len(z))).tolist()
    new_state, failure = optimizer.step(problem, state)
    assert failure is None and new_state["f"] < f
    assert np.min(np.linalg.eigvalsh(np.array(new_state["hessian"]))) > 1e-3


def test_bfgs_moves_areas_that_are_near_a_bound_onto_it():
    # CC, sum xi = 3: xi1 starts just inside its upper bound and xi3 on its lower bound,
    # both pushed outward, so the mass equality leaves no free direction among the areas;
    # the epsilon-active areas must still reach their bounds.
    problem = quadratic_problem("CC", CENTER, WEIGHTS)
    z0 = np.array([1.495, 1.005, 0.5, 0.0, 0.0, 0.0, 0.0])
    record = cj.minimize(problem, cj.ProjectedBFGS(), z0, max_iter=20, gtol=1e-8)
    assert record["reason"] == "gradient tolerance", record["reason"]
    np.testing.assert_allclose(record["state"]["z"], known_minimum("CC"), atol=1e-8)
