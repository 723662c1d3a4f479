"""Each optimizer on the catalogue's problems with known minima (tests/problems.py, no
simulation involved), parametrised optimizer x problem; then the failure handling, the
stop rule, the record and resume, and the few checks that need the simulated J."""

import json

import numpy as np
import pytest

import csid_jax as cj

from . import problems
from .problems import KNOWN_MINIMA, LAYOUT, Z0, known_minimum

OPTIONS = {"paper": {"step_size": 0.02}, "adam": {"learning_rate": 0.05}}
EXACT = ("gauss-newton", "bfgs", "spg")
# Fixed-length steps (the paper's normalised ones, Adam's) only settle near a minimum, and
# in Rosenbrock's curved valley or the study's coupled quadratic not within the test's
# 1500 iterations: they are tried on the separable quadratics alone. Adam's per-variable
# step sizes, then the Euclidean projection, stop short of the minimum where the mass
# equality couples two or more free areas (a fixed point of the pair that is not a KKT
# point): of the mass-equality sets it is tried on quadratic-CC, whose box leaves one.
SETTLING = [case for case in KNOWN_MINIMA if case.name.startswith(("quadratic", "unit-quadratic"))]
COUPLED = ("quadratic-UC", "unit-quadratic-CC")
PAIRS = (
    [(name, case) for name in EXACT for case in KNOWN_MINIMA]
    + [("paper", case) for case in SETTLING]
    + [("adam", case) for case in SETTLING if case.name not in COUPLED]
)


@pytest.mark.parametrize("name, case", PAIRS, ids=[f"{name}-{case.name}" for name, case in PAIRS])
def test_optimizers_reach_the_known_minimum(name, case):
    problem = case.make()
    optimizer = cj.OPTIMIZERS[name](**OPTIONS.get(name, {}))
    exact = name in EXACT
    record = cj.minimize(
        problem, optimizer, case.z0, max_iter=1500, gtol=case.gtol if exact else 2e-3
    )
    z = np.array(record["state"]["z"])
    np.testing.assert_allclose(z, case.minimum, atol=case.atol if exact else 3e-2)
    if exact:
        assert record["reason"] == "gradient tolerance"
        if name in case.iterations:
            assert record["iteration"] < case.iterations[name]
    if problem.constraint.mass_fixed:
        np.testing.assert_allclose(
            problem.design.areas(z).sum(), float(problem.constraint.area_sum), atol=1e-10
        )
    # Every iterate is feasible: the projection holds the areas in the set.
    for entry in record["history"]:
        z = np.array(entry["z"])
        np.testing.assert_allclose(problem.project(z), z, atol=1e-12)


def test_the_known_minima_are_kkt_points_of_their_problems():
    # The catalogue's minima, checked independently of any optimizer: the projected
    # gradient vanishes there, and nowhere near the starts.
    for case in KNOWN_MINIMA:
        problem = case.make()
        z = problem.project(case.minimum)
        np.testing.assert_allclose(z, case.minimum, atol=1e-12, err_msg=case.name)
        _, g = problem.value_and_grad(z)
        assert problem.projected_gradient_norm(z, g) < 1e-9, case.name
        z0 = problem.project(case.z0)
        assert problem.projected_gradient_norm(z0, problem.value_and_grad(z0)[1]) > 1e-2, case.name


# Steps long enough that the first trial moves log G1 by ~1000: past the overflow of
# exp and past the region where J raises.
RECKLESS = {
    "spg": {"first_step": 1000.0, "max_step": 1000.0},
    "bfgs": {"first_step": 1000.0, "max_step": 1000.0},
    "paper": {"step_size": 5000.0},
    "adam": {"learning_rate": 1000.0},
}


@pytest.mark.raises_in_jit
@pytest.mark.parametrize("mode", ["overflow", "raises"])
@pytest.mark.parametrize("name", ["bfgs", "spg", "paper", "adam"])
def test_a_failed_trial_is_rejected_and_the_run_goes_on(name, mode):
    problem = problems.failing(mode)
    record = cj.minimize(problem, cj.OPTIMIZERS[name](**RECKLESS[name]), Z0, max_iter=30, gtol=1e-6)
    assert record["n_failures"] > 0
    expected = (
        "non-finite design"
        if mode == "overflow"
        else "EquinoxRuntimeError: J: this design is refused."
    )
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
    problem = problems.failing("overflow")
    optimizer = cj.OPTIMIZERS[name](first_step=1000.0)
    record = cj.minimize(problem, optimizer, Z0, max_iter=200, gtol=1e-6)
    assert record["n_failures"] == 0 and record["reason"] == "gradient tolerance"
    # No gain (unbounded variable) moves further than the bound in one iteration.
    steps = np.diff([h["z"] for h in record["history"]], axis=0)
    assert np.max(np.abs(LAYOUT.gains(steps))) <= optimizer.max_step + 1e-12


@pytest.mark.raises_in_jit
def test_a_failed_initial_design_raises_with_the_reason():
    problem = problems.failing("raises")
    start = LAYOUT.join(LAYOUT.areas(Z0), [200.0, 0.0, 0.0, 0.0])
    with pytest.raises(
        RuntimeError, match="initial design failed: EquinoxRuntimeError: J: this design is refused"
    ):
        cj.minimize(problem, cj.SpectralProjectedGradient(), start)


def test_scaled_variables_round_trip():
    gamma = cj.initial_design("tailored")
    layout = cj.Scenario().design
    z = cj.to_scaled(gamma, layout.n_sections)
    np.testing.assert_array_equal(cj.to_scaled(gamma, layout), z)
    np.testing.assert_allclose(cj.from_scaled(z, layout.n_sections), gamma, rtol=1e-15)
    np.testing.assert_array_equal(cj.from_scaled(z, layout), cj.from_scaled(z, layout.n_sections))
    with pytest.raises(ValueError, match="positive"):
        cj.to_scaled(gamma.at[layout.names.index("G3")].set(-1.0), layout.n_sections)


def test_the_protocols_are_abstract():
    # An optimizer must say what it evaluates; an objective must give all it is asked.
    class Incomplete(cj.AbstractOptimizer):
        name = "incomplete"

        def init(self, problem, z, f, g):
            return {"z": list(z), "f": f, "g": list(g)}

        def step(self, problem, state):
            return state, None

    with pytest.raises(TypeError, match="abstract.*evaluate"):
        Incomplete()
    with pytest.raises(TypeError, match="abstract"):
        cj.AbstractObjective()


def test_bfgs_restarts_its_metric_when_the_quasi_newton_step_fails():
    # A metric gone indefinite proposes an ascent direction: the step must restart
    # from the projected gradient with a positive definite metric.
    problem = problems.quadratic("CU")
    optimizer = cj.ProjectedBFGS()
    z = problem.project(Z0)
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
    problem = problems.quadratic("CC")
    z0 = np.array([1.495, 1.005, 0.5, 0.0, 0.0, 0.0, 0.0])
    record = cj.minimize(problem, cj.ProjectedBFGS(), z0, max_iter=20, gtol=1e-8)
    assert record["reason"] == "gradient tolerance", record["reason"]
    np.testing.assert_allclose(record["state"]["z"], known_minimum("CC"), atol=1e-8)


def test_mass_ray_stop_ends_a_run_without_finite_minimizer_and_only_that():
    problem = problems.falling()
    stop = cj.MassRayStop(problem, every=10)
    record = cj.minimize(problem, cj.ProjectedBFGS(), Z0, max_iter=500, gtol=1e-9, stop=stop)
    assert record["reason"] == "no finite minimizer: J falls along the mass ray"
    assert record["iteration"] == 10
    probe = record["history"][-1]["mass_ray"]
    assert probe["factor"] == 4.0 and probe["f"] < record["history"][-1]["f"]
    # The probe is J at the areas times 4, the gains as they were.
    z = np.array(record["history"][-1]["z"])
    heavier = LAYOUT.join(4.0 * LAYOUT.areas(z), LAYOUT.gains(z))
    assert probe["f"] == pytest.approx(float(problem.objective.value(heavier)), rel=1e-15)
    # With a minimizer (the quadratic), the same check never fires.
    bounded = problems.quadratic("UU")
    record = cj.minimize(
        bounded,
        cj.ProjectedBFGS(),
        Z0,
        max_iter=200,
        gtol=1e-6,
        stop=cj.MassRayStop(bounded, every=2),
    )
    assert record["reason"] == "gradient tolerance"


def test_new_options_refuse_bad_values():
    with pytest.raises(
        ValueError, match="SpectralProjectedGradient.max_step must be a finite number > 0"
    ):
        cj.SpectralProjectedGradient(max_step=0.0)
    with pytest.raises(ValueError, match="ProjectedBFGS.max_step must be a finite number > 0"):
        cj.ProjectedBFGS(max_step=-1.0)
    problem = problems.quadratic("UU")
    with pytest.raises(ValueError, match="MassRayStop.every must be an int >= 1"):
        cj.MassRayStop(problem, every=0)
    with pytest.raises(ValueError, match="MassRayStop.factor must be > 1"):
        cj.MassRayStop(problem, factor=1.0)


@pytest.mark.parametrize("secant", [True, False])
def test_gauss_newton_solves_rosenbrock_in_few_iterations(secant):
    # A zero-residual problem: Gauss-Newton converges fast where BFGS needs many steps.
    z0 = np.array([0.6, 1.4, 1.0, 0.0, 0.0, 0.0, 0.0])
    gn = cj.minimize(
        problems.rosenbrock("UU"),
        cj.ProjectedGaussNewton(secant=secant),
        z0,
        max_iter=100,
        gtol=1e-8,
    )
    assert gn["reason"] == "gradient tolerance"
    np.testing.assert_allclose(gn["history"][-1]["z"][:2], [1.0, 1.0], atol=1e-6)
    bfgs = cj.minimize(problems.rosenbrock("UU"), cj.ProjectedBFGS(), z0, max_iter=500, gtol=1e-8)
    # Exact Gauss-Newton steps converge in a handful of iterations; the secant
    # correction, which learns curvature a zero-residual problem does not have, costs some
    # of that but stays ahead of BFGS.
    assert gn["iteration"] < (bfgs["iteration"] if secant else 10)


def test_a_gain_that_j_no_longer_feels_does_not_stall_the_other_variables():
    # The Gauss-Newton step along log G_1 is -(1 + G_1) / G_1: scaled down as a whole to
    # max_step, it shrank the areas' exact Newton step by about 2 G_1 each iteration,
    # and the areas crept. The Levenberg step (More 1983) caps that direction alone: its
    # lam ~ G_1 / max_step falls with G_1, so the areas converge as Newton's method does,
    # and log G_1 falls by max_step per iteration until its gradient G_1 (1 + G_1) is below
    # gtol: about log(2 / gtol) / max_step = 10 iterations. (Scaled as a whole, the
    # default `step_limit="scale"`, the areas are still at 0.586 after four iterations,
    # held until G_1 ~ 1e-8.)
    z0 = np.array([1.0, 1.0, 1.0, -1.0, 0.0, 0.0, 0.0])
    optimizer = cj.ProjectedGaussNewton(secant=False, damping=0.0, step_limit="levenberg")
    record = cj.minimize(problems.vanishing_gain(), optimizer, z0, max_iter=50, gtol=1e-8)
    assert record["reason"] == "gradient tolerance"
    assert record["iteration"] <= 12
    fourth = np.array(record["history"][4]["z"])
    np.testing.assert_allclose(fourth[:3], 0.3, atol=1e-5)
    np.testing.assert_allclose(fourth[4:], 0.2, atol=1e-5)
    scaled = cj.minimize(
        problems.vanishing_gain(),
        cj.ProjectedGaussNewton(secant=False, damping=0.0),
        z0,
        max_iter=4,
    )
    assert np.min(scaled["history"][4]["z"][:3]) > 0.5
    steps = np.diff([h["z"][3] for h in record["history"]])
    np.testing.assert_allclose(steps[:-1], -optimizer.max_step, rtol=1e-9)
    z = np.array(record["history"][-1]["z"])
    np.testing.assert_allclose(z[:3], 0.3, atol=1e-9)
    np.testing.assert_allclose(z[4:], 0.2, atol=1e-9)


def test_an_area_pushed_onto_its_bound_against_its_raw_gradient_keeps_the_newton_step():
    # At the areas' constrained minimum (1.5, 0.75, 0.75) the active area's step, its
    # diagonal step along d J / d xi_1 - multiplier = -7.4 (projected away), has the raw
    # slope 0.1 x 7.4 > 0, more than the gains' Newton step's -0.16: the raw test g.d < 0
    # failed, and the fallback identity step moved the gains by 0.2 / 150 an iteration
    # (its scale is max|g| / first_step = 7.5 / 0.05). Judged by the gradient less the
    # multiplier, the exact Newton step of the quadratic ends at the minimum at once (to
    # the metric's floor, 1e-8 x 150, a relative 1.5e-6).
    z0 = np.array([1.5, 0.75, 0.75, 0.0, 0.0, 0.0, 0.0])
    settings = dict(secant=False, damping=0.0)
    judged = cj.ProjectedGaussNewton(**settings, multiplier_descent=True)
    record = cj.minimize(problems.pushed_against_its_gradient(), judged, z0, max_iter=1, gtol=1e-12)
    np.testing.assert_allclose(
        record["history"][1]["z"], [1.5, 0.75, 0.75, 0.2, 0.2, 0.2, 0.2], rtol=2e-6
    )
    raw = cj.ProjectedGaussNewton(**settings)
    record = cj.minimize(problems.pushed_against_its_gradient(), raw, z0, max_iter=1, gtol=1e-12)
    np.testing.assert_allclose(record["history"][1]["z"][3:], 0.2 / 150, rtol=1e-9)


def test_the_limited_newton_step_is_newtons_when_short_and_levenbergs_when_capped():
    from csid_jax._optimizers._line_search import limited_newton

    rng = np.random.default_rng(0)
    a = rng.normal(size=(5, 5))
    matrix, basis = a @ a.T + 0.1 * np.eye(5), np.linalg.qr(rng.normal(size=(7, 5)))[0]
    g = rng.normal(size=5)
    newton = -basis @ np.linalg.solve(matrix, g)
    cap = float(np.max(np.abs(newton)))
    np.testing.assert_array_equal(limited_newton(matrix, g, basis, 1.01 * cap), newton)
    step = limited_newton(matrix, g, basis, 0.1 * cap)
    np.testing.assert_allclose(np.max(np.abs(step)), 0.1 * cap, rtol=1e-9)
    # It is -(M + lam I)^-1 g for one lam > 0: M s + g = -lam s, in the basis' coordinates.
    s = basis.T @ step
    lam = -(matrix @ s + g) / s
    np.testing.assert_allclose(lam, lam[0], rtol=1e-5)
    assert lam[0] > 0 and float(g @ s) < 0


def test_gauss_newton_respects_the_box():
    # With the box [0.5, 1.5], sum-free (CU): the minimum (1, 1) is inside; start at a bound.
    problem = problems.rosenbrock("CU")
    record = cj.minimize(
        problem, cj.ProjectedGaussNewton(), [1.5, 0.5, 0.5, 0, 0, 0, 0], max_iter=100, gtol=1e-8
    )
    z = np.array(record["history"][-1]["z"])
    assert record["reason"] == "gradient tolerance"
    np.testing.assert_allclose(z[:2], [1.0, 1.0], atol=1e-6)
    assert z[2] == 0.5  # its optimum 0.3 lies below the bound
    with pytest.raises(ValueError, match="damping"):
        cj.ProjectedGaussNewton(damping=-1.0)


@pytest.mark.parametrize("name", list(cj.OPTIMIZERS))
def test_a_resumed_run_is_the_uninterrupted_run_to_the_bit(name):
    # Three iterations, saved as JSON as a checkpoint holds them, then resumed with a
    # budget of six: every iterate, J and count as in the uninterrupted run.
    optimizer = cj.OPTIMIZERS[name](**OPTIONS.get(name, {}))
    whole = cj.minimize(problems.quadratic("CC"), optimizer, Z0, max_iter=6, gtol=0.0)
    partial = cj.minimize(problems.quadratic("CC"), optimizer, Z0, max_iter=3, gtol=0.0)
    saved = json.loads(json.dumps(partial))
    resumed = cj.minimize(problems.quadratic("CC"), optimizer, state=saved, max_iter=6, gtol=0.0)
    assert resumed.iterations == whole.iterations > partial.iterations == 3
    for key in (
        "state",
        "gamma",
        "J",
        "beam_mass",
        "n_values",
        "n_gradients",
        "n_failures",
        "reason",
        "problem",
    ):
        assert resumed[key] == whole[key], key
    assert [h["z"] for h in resumed["history"]] == [h["z"] for h in whole["history"]]
    assert [h["f"] for h in resumed["history"]] == [h["f"] for h in whole["history"]]


def test_a_gauss_newton_state_saved_with_its_old_key_resumes_to_the_bit():
    # The Gauss-Newton matrix was saved as "hessian" before it was named "gauss_newton".
    optimizer = cj.ProjectedGaussNewton()
    whole = cj.minimize(problems.rosenbrock("UU"), optimizer, Z0, max_iter=4, gtol=0.0)
    partial = json.loads(
        json.dumps(cj.minimize(problems.rosenbrock("UU"), optimizer, Z0, max_iter=2, gtol=0.0))
    )
    assert "gauss_newton" in partial["state"] and "hessian" not in partial["state"]
    partial["state"]["hessian"] = partial["state"].pop("gauss_newton")
    resumed = cj.minimize(problems.rosenbrock("UU"), optimizer, state=partial, max_iter=4, gtol=0.0)
    assert resumed["state"] == whole["state"] and resumed.iterations == 4


def test_callback_fires_once_per_iteration_and_the_record_is_in_physical_units():
    problem = problems.quadratic("CU")
    seen = []
    record = cj.minimize(
        problem,
        cj.ProjectedGaussNewton(),
        Z0,
        callback=lambda r: seen.append((r["iteration"], r["reason"])),
    )
    # Once at the start, then once per iteration; only the last call carries the reason.
    assert [i for i, _ in seen] == list(range(record.iterations + 1))
    assert all(reason is None for _, reason in seen[:-1]) and seen[-1][1] == record.reason
    assert (
        isinstance(record, cj.OptimizationRecord)
        and record.reason == cj.StopReason.GRADIENT_TOLERANCE
    )
    np.testing.assert_allclose(
        record.gamma, cj.from_scaled(np.array(record["history"][-1]["z"]), LAYOUT)
    )
    np.testing.assert_allclose(record.gains, np.exp(LAYOUT.gains(known_minimum("CU"))), rtol=1e-6)
    np.testing.assert_array_equal(record.xi, LAYOUT.areas(record.gamma))
    assert (
        record.J == record["history"][-1]["f"]
        and record["n_failures"] == 0
        and record["failures"] == []
    )
    assert record["beam_mass"] == pytest.approx(
        float(np.sum(record.xi)), rel=1e-15
    )  # the objective's
    text = str(record)
    assert "gradient tolerance" in text and "G1 = " in text and "N m/rad" in text


def test_failed_trials_are_listed_with_their_iteration():
    # J is +inf (a failed simulation) wherever the first area exceeds 1.2: the first
    # Gauss-Newton trials toward the centre (1.8) fail and are rejected.
    problem = problems.failing("inf")
    printed = []
    record = cj.minimize(problem, cj.ProjectedGaussNewton(), Z0, callback=printed.append)
    assert record["n_failures"] == len(record["failures"]) > 0
    assert all(f["iteration"] >= 1 and "non-finite J" in f["why"] for f in record["failures"])
    assert record.xi[0] <= 1.2 + 1e-12


@pytest.mark.raises_in_jit
def test_the_real_problem_turns_a_refused_design_into_a_failed_trial():
    # Sweep case 8's crash: exp(log G) overflowed and closed_loop's check raised out of
    # the optimizer. Both a non-finite design and a raising check are now failed trials.
    scenario = cj.Scenario()
    layout = scenario.design
    problem = cj.Problem(scenario, cj.ConstraintSet("UU"))
    z = cj.to_scaled(cj.initial_design("uniform"), layout)
    overflow = z.copy()
    overflow[layout.names.index("G3")] = 800.0
    assert problem.value(overflow) == np.inf and "non-finite design" in problem.last_failure
    negative = z.copy()
    negative[0] = -1.0  # not projected: closed_loop refuses it with an eqx.error_if
    f, g = problem.value_and_grad(negative)
    assert f == np.inf and np.all(np.isnan(g))
    assert "area ratio xi must be positive" in problem.last_failure
    assert problem.n_failures == 2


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
    objective = problem.objective
    assert isinstance(objective, cj.PerformanceObjective) and objective.trial_step_factor == 2.0
    z = cj.to_scaled(gamma, scenario.design)
    f, _ = problem.value_and_grad(z)
    # The steps of the compiled gradient's solve: those of the eager solve above up to the
    # round-off of another compiled program, which can move the adaptive steps a little.
    steps = objective.reference_steps
    assert (
        abs(steps - int(full.num_steps)) <= 0.02 * int(full.num_steps)
        and objective.step_budget() == 2 * steps
    )
    # Another compiled program: its round-off can move the adaptive steps, and J with them
    # by a fraction of its error at rtol 1e-8 (5e-11 against rtol 1e-12; 1-ulp gains moved
    # 4 of 527 steps and J by 5e-12), so 1e-10, not 1e-12.
    assert problem.value(z) == pytest.approx(f, rel=1e-10)
    stiff = z.copy()
    stiff[scenario.design.names.index("G4")] += np.log(
        1e3
    )  # a stiff tip damper, ~10x the explicit steps
    assert problem.value(stiff) == np.inf
    assert problem.last_failure.startswith(
        f"step budget: the solve needed more than {2 * steps} steps (2 x the {steps}"
    )
    assert problem.failures[-1] == problem.last_failure and problem.n_failures == 1
