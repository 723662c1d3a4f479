"""Each optimizer on small problems with known minima (no simulation involved)."""

import equinox as eqx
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
        value_grad_hessian=lambda z: (*vg(z), 2 * np.diag(np.asarray(weights))),  # J's own Hessian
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
@pytest.mark.parametrize("name", ["gauss-newton", "bfgs", "spg", "paper", "adam"])
def test_optimizers_reach_the_known_minimum(label, name):
    problem = quadratic_problem(label, CENTER, WEIGHTS)
    options = {"paper": {"step_size": 0.02}, "adam": {"learning_rate": 0.05}}.get(name, {})
    optimizer = cj.OPTIMIZERS[name](**options)
    z0 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    # The paper's fixed-length normalised steps and Adam only settle near the minimum.
    exact = name in ("gauss-newton", "bfgs", "spg")
    record = cj.minimize(problem, optimizer, z0, max_iter=1500, gtol=1e-5 if exact else 2e-3)
    z = np.array(record["state"]["z"])
    expected = known_minimum(label)
    tol = 3e-5 if exact else 3e-2  # gtol / (2 min weight) for the exact methods
    np.testing.assert_allclose(z, expected, atol=tol)
    if exact:
        assert record["reason"] == "gradient tolerance"
        assert record["iteration"] < {"gauss-newton": 10, "bfgs": 30, "spg": 100}[name]
    if label == "CC":
        np.testing.assert_allclose(z[:3].sum(), 3.0, atol=1e-10)


def failing_problem(mode):
    """The quadratic of CENTER/WEIGHTS whose evaluation fails far from the minimum:
    `overflow`: the gains exp(log G) overflow for log G > 709, and J refuses them as
    `closed_loop` does; `raises`: J raises (an `eqx.error_if` check) for log G1 > 100."""
    c, w = jnp.asarray(CENTER), jnp.asarray(WEIGHTS)

    def f(z):
        if mode == "overflow":
            gains = jnp.exp(z[3:])
            z = eqx.error_if(z, ~jnp.all(jnp.isfinite(gains)), "gamma: gains must be finite.")
        else:
            z = eqx.error_if(z, z[3] > 100.0, "J: this design is refused.")
        return jnp.sum(w * (z - c) ** 2)

    return cj.Problem(
        FakeScenario(), cj.ConstraintSet("CU"), value=jax.jit(f), value_and_grad=jax.jit(jax.value_and_grad(f))
    )


# Steps long enough that the first trial moves log G1 by ~1000: past the overflow of
# exp and past the region where J raises.
RECKLESS = {
    "spg": {"first_step": 1000.0, "max_step": 1000.0},
    "bfgs": {"first_step": 1000.0, "max_step": 1000.0},
    "paper": {"step_size": 5000.0},
    "adam": {"learning_rate": 1000.0},
}


@pytest.mark.parametrize("mode", ["overflow", "raises"])
@pytest.mark.parametrize("name", ["bfgs", "spg", "paper", "adam"])
def test_a_failed_trial_is_rejected_and_the_run_goes_on(name, mode):
    problem = failing_problem(mode)
    z0 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    record = cj.minimize(problem, cj.OPTIMIZERS[name](**RECKLESS[name]), z0, max_iter=30, gtol=1e-6)
    assert record["n_failures"] > 0
    expected = "non-finite design" if mode == "overflow" else "EquinoxRuntimeError: J: this design is refused."
    assert expected in problem.last_failure, problem.last_failure
    assert all(np.isfinite(h["f"]) for h in record["history"])
    if name in ("spg", "bfgs"):
        assert record["reason"] == "gradient tolerance"
        np.testing.assert_allclose(record["state"]["z"], known_minimum("CU"), atol=1e-5)
    else:  # fixed-length steps: no convergence, but every iteration is taken
        assert record["reason"] == "iteration limit" and record["iteration"] == 30


@pytest.mark.parametrize("name", ["bfgs", "spg"])
def test_bounded_steps_propose_no_failing_design(name):
    # The same reckless first step, with the default bound on the scaled step.
    problem = failing_problem("overflow")
    optimizer = cj.OPTIMIZERS[name](first_step=1000.0)
    z0 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    record = cj.minimize(problem, optimizer, z0, max_iter=200, gtol=1e-6)
    assert record["n_failures"] == 0 and record["reason"] == "gradient tolerance"
    # No gain (unbounded variable) moves further than the bound in one iteration.
    steps = np.diff([h["z"] for h in record["history"]], axis=0)
    assert np.max(np.abs(steps[:, 3:])) <= optimizer.max_step + 1e-12


def test_a_failed_initial_design_raises_with_the_reason():
    problem = failing_problem("raises")
    with pytest.raises(RuntimeError, match="initial design failed: EquinoxRuntimeError: J: this design is refused"):
        cj.minimize(problem, cj.SpectralProjectedGradient(), np.array([1.0, 1.0, 1.0, 200.0, 0.0, 0.0, 0.0]))


def test_scaled_variables_round_trip():
    gamma = cj.initial_design("tailored")
    z = cj.to_scaled(gamma, 10)
    np.testing.assert_allclose(cj.from_scaled(z, 10), gamma, rtol=1e-15)
    with pytest.raises(ValueError, match="positive"):
        cj.to_scaled(gamma.at[12].set(-1.0), 10)


def test_bfgs_restarts_its_metric_when_the_quasi_newton_step_fails():
    # A metric gone indefinite proposes an ascent direction: the step must restart
    # from the projected gradient with a positive definite metric.
    problem = quadratic_problem("CU", CENTER, WEIGHTS)
    optimizer = cj.ProjectedBFGS()
    z = problem.project(np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0]))
    f, g = problem.value_and_grad(z)
    state = optimizer.init(problem, z, f, g)
    state["hessian"] = (-np.eye(len(z))).tolist()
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


def test_the_real_problem_turns_a_refused_design_into_a_failed_trial():
    # Sweep case 8's crash: exp(log G) overflowed and closed_loop's check raised out of
    # the optimizer. Both a non-finite design and a raising check are now failed trials.
    problem = cj.Problem(cj.Scenario(), cj.ConstraintSet("UU"))
    z = cj.to_scaled(cj.initial_design("uniform"), 10)
    overflow = z.copy()
    overflow[12] = 800.0
    assert problem.value(overflow) == np.inf and "non-finite design" in problem.last_failure
    negative = z.copy()
    negative[0] = -1.0  # not projected: closed_loop refuses it with an eqx.error_if
    f, g = problem.value_and_grad(negative)
    assert f == np.inf and np.all(np.isnan(g))
    assert "area ratio xi must be positive" in problem.last_failure
    assert problem.n_failures == 2


def test_mass_ray_stop_ends_a_run_without_finite_minimizer_and_only_that():
    # J = 1/(1 + sum xi) + gains term: falls forever as the areas grow (no minimizer).
    c = jnp.asarray(CENTER)

    def falling(z):
        return 1.0 / (1.0 + jnp.sum(z[:3])) + jnp.sum((z[3:] - c[3:]) ** 2)

    problem = cj.Problem(
        FakeScenario(), cj.ConstraintSet("UU"), value=jax.jit(falling), value_and_grad=jax.jit(jax.value_and_grad(falling))
    )
    z0 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    stop = cj.MassRayStop(problem, every=10)
    record = cj.minimize(problem, cj.ProjectedBFGS(), z0, max_iter=500, gtol=1e-9, stop=stop)
    assert record["reason"] == "no finite minimizer: J falls along the mass ray"
    assert record["iteration"] == 10
    probe = record["history"][-1]["mass_ray"]
    assert probe["factor"] == 4.0 and probe["f"] < record["history"][-1]["f"]
    # With a minimizer (the quadratic), the same check never fires.
    bounded = quadratic_problem("UU", CENTER, WEIGHTS)
    record = cj.minimize(bounded, cj.ProjectedBFGS(), z0, max_iter=200, gtol=1e-6, stop=cj.MassRayStop(bounded, every=2))
    assert record["reason"] == "gradient tolerance"


def test_new_options_refuse_bad_values():
    with pytest.raises(ValueError, match="SpectralProjectedGradient.max_step must be a finite number > 0"):
        cj.SpectralProjectedGradient(max_step=0.0)
    with pytest.raises(ValueError, match="ProjectedBFGS.max_step must be a finite number > 0"):
        cj.ProjectedBFGS(max_step=-1.0)
    problem = quadratic_problem("UU", CENTER, WEIGHTS)
    with pytest.raises(ValueError, match="MassRayStop.every must be an int >= 1"):
        cj.MassRayStop(problem, every=0)
    with pytest.raises(ValueError, match="MassRayStop.factor must be > 1"):
        cj.MassRayStop(problem, factor=1.0)


def rosenbrock_problem(label="CU"):
    """J = 1/2 |r|^2 with Rosenbrock residuals r = (10 (z1 - z0^2), 1 - z0) on the first
    two areas, plus quadratic residuals for the rest: Gauss-Newton's matrix Dr^T Dr."""

    def residuals(z):
        return jnp.concatenate([jnp.stack([10 * (z[1] - z[0] ** 2), 1 - z[0]]), z[2:] - 0.3])

    def value(z):
        r = residuals(z)
        return 0.5 * r @ r

    def value_grad_hessian(z):
        jac = jax.jacfwd(residuals)(z)
        return value(z), jac.T @ residuals(z), jac.T @ jac

    return cj.Problem(
        FakeScenario(),
        cj.ConstraintSet(label, area_sum=3.0),
        value=jax.jit(value),
        value_and_grad=jax.jit(jax.value_and_grad(value)),
        value_grad_hessian=jax.jit(value_grad_hessian),
    )


@pytest.mark.parametrize("secant", [True, False])
def test_gauss_newton_solves_rosenbrock_in_few_iterations(secant):
    # A zero-residual problem: Gauss-Newton converges fast where BFGS needs many steps.
    z0 = np.array([0.6, 1.4, 1.0, 0.0, 0.0, 0.0, 0.0])
    problem = rosenbrock_problem("UU")
    gn = cj.minimize(problem, cj.ProjectedGaussNewton(secant=secant), z0, max_iter=100, gtol=1e-8)
    assert gn["reason"] == "gradient tolerance"
    np.testing.assert_allclose(gn["history"][-1]["z"][:2], [1.0, 1.0], atol=1e-6)
    bfgs = cj.minimize(rosenbrock_problem("UU"), cj.ProjectedBFGS(), z0, max_iter=500, gtol=1e-8)
    # Exact Gauss-Newton steps converge in a handful of iterations (6 measured); the secant
    # correction, which learns curvature a zero-residual problem does not have, costs some
    # of that but stays ahead of BFGS (19 and 31 measured).
    assert gn["iteration"] < (bfgs["iteration"] if secant else 10)


def test_gauss_newton_respects_the_box():
    # With the box [0.5, 1.5], sum-free (CU): the minimum (1, 1) is inside; start at a bound.
    problem = rosenbrock_problem("CU")
    record = cj.minimize(problem, cj.ProjectedGaussNewton(), [1.5, 0.5, 0.5, 0, 0, 0, 0], max_iter=100, gtol=1e-8)
    z = np.array(record["history"][-1]["z"])
    assert record["reason"] == "gradient tolerance"
    np.testing.assert_allclose(z[:2], [1.0, 1.0], atol=1e-6)
    assert z[2] == 0.5  # its optimum 0.3 lies below the bound
    with pytest.raises(ValueError, match="damping"):
        cj.ProjectedGaussNewton(damping=-1.0)


def test_callback_fires_once_per_iteration_and_the_record_is_in_physical_units():
    problem = quadratic_problem("CU", CENTER, WEIGHTS)
    seen = []
    z0 = np.array([1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    record = cj.minimize(
        problem, cj.ProjectedGaussNewton(), z0, callback=lambda r: seen.append((r["iteration"], r["reason"]))
    )
    # Once at the start, then once per iteration; only the last call carries the reason.
    assert [i for i, _ in seen] == list(range(record.iterations + 1))
    assert all(reason is None for _, reason in seen[:-1]) and seen[-1][1] == record.reason
    assert isinstance(record, cj.OptimizationRecord) and record.reason == cj.StopReason.GRADIENT_TOLERANCE
    np.testing.assert_allclose(record.gamma, cj.from_scaled(np.array(record["history"][-1]["z"]), 3))
    np.testing.assert_allclose(record.gains, np.exp(known_minimum("CU")[3:]), rtol=1e-6)
    assert record.J == record["history"][-1]["f"] and record["n_failures"] == 0 and record["failures"] == []
    text = str(record)
    assert "gradient tolerance" in text and "G1 = " in text and "N m/rad" in text


def test_failed_trials_are_listed_with_their_iteration():
    # J is +inf (a failed simulation) wherever the first area exceeds 1.2: the first
    # Gauss-Newton trials toward the centre (1.8) fail and are rejected.
    center, weights = jnp.asarray(CENTER), jnp.asarray(WEIGHTS)

    def f(z):
        return jnp.where(z[0] > 1.2, jnp.inf, jnp.sum(weights * (z - center) ** 2))

    vg = jax.jit(jax.value_and_grad(f))
    problem = cj.Problem(
        FakeScenario(),
        cj.ConstraintSet("CU"),
        value=jax.jit(f),
        value_and_grad=vg,
        value_grad_hessian=lambda z: (*vg(z), 2 * np.diag(np.asarray(weights))),
    )
    printed = []
    record = cj.minimize(problem, cj.ProjectedGaussNewton(), np.array([1.0, 1.0, 1.0, 0, 0, 0, 0]), callback=printed.append)
    assert record["n_failures"] == len(record["failures"]) > 0
    assert all(f["iteration"] >= 1 and "non-finite J" in f["why"] for f in record["failures"])
    assert record.xi[0] <= 1.2 + 1e-12


def test_step_budget_ends_a_solve_early_and_changes_nothing_when_not_reached():
    scenario = cj.Scenario(t_final=30.0, slew_time=20.0)
    gamma = cj.initial_design("uniform")
    full = cj.cost_breakdown(gamma, scenario)
    ample = cj.cost_breakdown(gamma, scenario, step_budget=int(full.num_steps) + 1)
    assert float(ample.total) == float(full.total) and int(ample.num_steps) == int(full.num_steps)
    short = cj.cost_breakdown(gamma, scenario, throw=False, step_budget=40)
    assert int(short.num_steps) == 40 and not bool(short.succeeded) and np.isnan(float(short.total))
    with pytest.raises(Exception, match="max_steps"):
        cj.performance_index(gamma, scenario, step_budget=40)
    with pytest.raises(ValueError, match="step_budget must be an int >= 1"):
        cj.performance_index(gamma, scenario, step_budget=0)
    # A Problem gives J-only trials twice the steps of the last gradient evaluation.
    problem = cj.Problem(scenario, cj.ConstraintSet("CU"))
    z = cj.to_scaled(gamma, 10)
    f, _ = problem.value_and_grad(z)
    assert problem.reference_steps == int(full.num_steps) and problem.step_budget() == 2 * int(full.num_steps)
    assert problem.value(z) == pytest.approx(f, rel=1e-12)  # another compiled program: round-off
    stiff = z.copy()
    stiff[13] += np.log(1e3)  # G4 x 1000: a stiff tip damper, ~10x the explicit steps
    assert problem.value(stiff) == np.inf
    assert problem.last_failure.startswith(f"step budget: the solve needed more than {2 * int(full.num_steps)} steps")
    assert problem.failures[-1] == problem.last_failure and problem.n_failures == 1
