"""Bad inputs to the library get one clear error naming the argument or field, at once
where the value is concrete (issue 19, "Bad input and faults")."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

from .problems import quadratic as weighted_quadratic
from .problems import unit_quadratic as quadratic


def set_field(scenario, name, value):
    return eqx.tree_at(lambda s: getattr(s, name), scenario, jnp.asarray(value))


@pytest.mark.parametrize("bad", [-1.0, 0.0, np.nan, np.inf])
def test_fea_helpers_refuse_bad_areas(nominal, bad):
    xi = jnp.ones(nominal.n_sections).at[3].set(bad)
    for helper in (cj.beam_modes, cj.beam_model, cj.beam_mass):
        with pytest.raises(ValueError, match="xi: every area ratio"):
            helper(xi, nominal)


def test_beam_mass_of_negative_areas_is_refused_not_negative(nominal):
    with pytest.raises(ValueError, match="finite and positive"):
        cj.beam_mass(-jnp.ones(nominal.n_sections), nominal)
    assert float(cj.beam_mass(jnp.ones(nominal.n_sections), nominal)) == pytest.approx(
        2800 * 7.143e-5 * 20
    )


def test_fea_helpers_check_fields_set_by_tree_at(nominal):
    for name in ("youngs_modulus", "density"):
        bad = set_field(nominal, name, -1.0)
        for helper in (cj.beam_modes, cj.beam_model, cj.beam_mass):
            with pytest.raises(ValueError, match=f"Scenario.{name} must be positive"):
                helper(jnp.ones(nominal.n_sections), bad)


@pytest.mark.raises_in_jit
def test_traced_bad_areas_raise_at_run_time(nominal):
    modes = jax.jit(lambda xi: cj.beam_modes(xi, nominal)[0])
    assert np.all(np.isfinite(np.asarray(modes(jnp.ones(nominal.n_sections)))))
    with pytest.raises(Exception, match="xi: every area ratio must be finite and positive"):
        modes(-jnp.ones(nominal.n_sections))


def test_starting_gains_checks_the_scenario(nominal):
    with pytest.raises(ValueError, match="Scenario.hub_inertia must be positive"):
        cj.starting_gains(set_field(nominal, "hub_inertia", -130.0))
    with pytest.raises(ValueError, match="Scenario.beam_length must be positive"):
        cj.starting_gains(nominal, reference=set_field(nominal, "beam_length", 0.0))


def test_at_altitude_refuses_an_orbit_inside_the_earth():
    with pytest.raises(ValueError, match="altitude must be > 0 m"):
        cj.Scenario.at_altitude(-1e6)
    with pytest.raises(ValueError, match="altitude must be > 0 m"):
        cj.Scenario.at_altitude(0.0)
    assert float(cj.Scenario.at_altitude(400e3).orbit_radius) == 6_778_137.0
    # No orbit (mu = 0): the altitude only places the hub; it must stay outside the centre.
    assert float(cj.Scenario.at_altitude(-1e6, mu=0.0).altitude) == pytest.approx(-1e6)
    with pytest.raises(ValueError, match="altitude must be > -EARTH_RADIUS"):
        cj.Scenario.at_altitude(-cj.EARTH_RADIUS, mu=0.0)


def test_numpy_integers_are_ints():
    s = cj.Scenario(max_steps=np.int64(5000), n_modes=np.int32(2), n_sections=np.int64(10))
    assert (s.max_steps, s.n_modes) == (5000, 2) and type(s.max_steps) is int
    with pytest.raises(ValueError, match="Scenario.n_modes must be an int >= 1"):
        cj.Scenario(n_modes=2.0)
    with pytest.raises(ValueError, match="Scenario.max_steps must be an int >= 1"):
        cj.Scenario(max_steps=True)


@pytest.mark.parametrize("target", [0.0, -5.0, np.nan, np.inf])
def test_calibrate_weights_refuses_a_target_that_is_not_positive(nominal, target):
    with pytest.raises(ValueError, match="calibrate_weights: target must be a finite J > 0"):
        cj.calibrate_weights(nominal, target=target)


def test_calibrate_weights_refuses_a_scenario_with_nothing_to_calibrate_on(short):
    still = cj.Scenario(slew_angle=0.0, t_final=40.0, slew_time=30.0)
    with pytest.raises(ValueError, match="slew_angle is 0 and the spacecraft starts at rest"):
        cj.calibrate_weights(still)
    # An initial motion is something to calibrate on, slew or not.
    shaken = cj.Scenario(
        slew_angle=0.0, theta_rate0=1e-3, eta_rate0=[1e-3, 0.0, 0.0], t_final=40.0, slew_time=30.0
    )
    calibrated = cj.calibrate_weights(shaken)
    terms = cj.cost_breakdown(cj.initial_design("uniform"), calibrated)
    np.testing.assert_allclose([terms.q, terms.r, terms.s], 111.73 / 3, rtol=1e-6)


# Optimizers, minimize and Problem: on the catalogue's quadratic objective (no
# simulation; tests/problems.py) unless a test is about the simulation.


@pytest.mark.parametrize(
    "make, message",
    [
        (
            lambda: cj.PaperDescent(step_size=-0.05),
            "PaperDescent.step_size must be a finite number > 0",
        ),
        (lambda: cj.PaperDescent(step_size=np.nan), "PaperDescent.step_size"),
        (
            lambda: cj.OptaxProjected(learning_rate=-0.02),
            "OptaxProjected.learning_rate must be a finite number > 0",
        ),
        (
            lambda: cj.OptaxProjected(transform="adma"),
            "OptaxProjected.transform must name an optax optimizer",
        ),
        (
            lambda: cj.SpectralProjectedGradient(memory=0),
            "SpectralProjectedGradient.memory must be an int >= 1",
        ),
        (
            lambda: cj.SpectralProjectedGradient(max_backtracks=2.5),
            "max_backtracks must be an int >= 1",
        ),
        (
            lambda: cj.SpectralProjectedGradient(first_step=np.inf),
            "first_step must be a finite number > 0",
        ),
        (
            lambda: cj.SpectralProjectedGradient(alpha_min=1.0, alpha_max=0.5),
            "alpha_min < alpha_max",
        ),
        (lambda: cj.ProjectedBFGS(armijo=1.5), "ProjectedBFGS.armijo must lie in \\(0, 1\\)"),
        (
            lambda: cj.ProjectedBFGS(max_step=np.inf),
            "ProjectedBFGS.max_step must be a finite number > 0",
        ),
        (lambda: cj.ProjectedBFGS(active_tol=-1e-2), "active_tol must be a finite number >= 0"),
        (lambda: cj.ProjectedGaussNewton(damping=np.nan), "ProjectedGaussNewton.damping"),
        (lambda: cj.ProjectedGaussNewton(first_step="0.05"), "ProjectedGaussNewton.first_step"),
        (
            lambda: cj.ProjectedGaussNewton(step_limit="trust"),
            "ProjectedGaussNewton.step_limit must be one of \\('scale', 'levenberg'\\)",
        ),
        (
            lambda: cj.ProjectedBFGS(multiplier_descent=1),
            "ProjectedBFGS.multiplier_descent must be True or False",
        ),
    ],
)
def test_optimizer_settings_are_checked(make, message):
    with pytest.raises(ValueError, match=message):
        make()


def test_optimizer_settings_accept_numpy_numbers():
    spg = cj.SpectralProjectedGradient(
        memory=np.int64(3), max_backtracks=np.int32(10), first_step=np.float64(0.1)
    )
    assert type(spg.memory) is int and spg.memory == 3 and type(spg.max_backtracks) is int


@pytest.mark.parametrize("max_iter", [-5, 2.5, "3", True])
def test_max_iter_must_be_a_non_negative_int(max_iter):
    with pytest.raises(ValueError, match="minimize: max_iter must be an int >= 0"):
        cj.minimize(quadratic(), cj.ProjectedBFGS(), np.ones(7), max_iter=max_iter)


@pytest.mark.parametrize("gtol", [-1.0, np.nan, np.inf, None])
def test_gtol_must_be_finite_and_non_negative(gtol):
    with pytest.raises(ValueError, match="minimize: gtol must be a finite number >= 0"):
        cj.minimize(quadratic(), cj.ProjectedBFGS(), np.ones(7), gtol=gtol)


def test_max_iter_accepts_numpy_ints():
    record = cj.minimize(
        quadratic(), cj.ProjectedBFGS(), np.ones(7), max_iter=np.int64(2), gtol=0.0
    )
    assert record.iterations == 2 and record.reason == cj.StopReason.ITERATION_LIMIT
    assert (
        cj.minimize(quadratic(), cj.ProjectedBFGS(), np.ones(7), max_iter=np.int64(0)).iterations
        == 0
    )


@pytest.mark.parametrize(
    "z0, error, message",
    [
        (None, ValueError, "minimize needs z0, the scaled start"),
        (
            np.ones(2),
            ValueError,
            "z0 must have shape \\(7,\\) = n_sections areas \\+ 4 log-gains, got \\(2,\\)",
        ),
        (np.ones((7, 1)), ValueError, "z0 must have shape \\(7,\\)"),
        (np.array([1.0, np.nan, 1, 0, 0, 0, 0]), ValueError, "z0 must be finite"),
        ("abc", TypeError, "z0 must be an array of 7 numbers"),
    ],
)
def test_bad_starts_are_refused_before_any_evaluation(z0, error, message):
    problem = quadratic()
    with pytest.raises(error, match=message):
        cj.minimize(problem, cj.ProjectedBFGS(), z0)
    assert problem.n_values == problem.n_gradients == 0


@pytest.mark.parametrize("optimizer", [cj.ProjectedBFGS, "bfgs", cj.OPTIMIZERS["spg"]])
def test_an_optimizer_class_or_name_is_refused_with_how_to_make_one(optimizer):
    name = (
        optimizer
        if isinstance(optimizer, str)
        else {v: k for k, v in cj.OPTIMIZERS.items()}[optimizer]
    )
    with pytest.raises(
        TypeError, match=f"pass cj.OPTIMIZERS\\['{name}'\\]\\(\\).*cj.OPTIMIZERS maps the names"
    ):
        cj.minimize(quadratic(), optimizer, np.ones(7))
    with pytest.raises(TypeError, match="optimizer must be a csid_jax optimizer"):
        cj.minimize(quadratic(), object(), np.ones(7))


def test_problem_arguments_are_checked():
    with pytest.raises(TypeError, match="minimize: problem must be a csid_jax.Problem"):
        cj.minimize("case1", cj.ProjectedBFGS(), np.ones(7))
    with pytest.raises(
        TypeError,
        match="Problem: objective must be a csid_jax.Scenario .*cj.load_scenario.*got str",
    ):
        cj.Problem("heavy_long.toml", cj.ConstraintSet("CU"))
    with pytest.raises(
        TypeError,
        match="Problem: objective must be .* or a csid_jax.AbstractObjective, got function",
    ):
        cj.Problem(lambda z: z @ z, cj.ConstraintSet("CU"))
    with pytest.raises(
        TypeError,
        match="Problem: constraint must be a csid_jax.ConstraintSet \\(e.g. cj.ConstraintSet\\('CU'\\)\\)",
    ):
        cj.Problem(cj.Scenario(), "CU")
    with pytest.raises(
        ValueError, match="PerformanceObjective.trial_step_factor must be a finite number >= 1"
    ):
        cj.Problem(cj.Scenario(), cj.ConstraintSet("CU"), trial_step_factor=np.nan)
    with pytest.raises(
        TypeError, match="PerformanceObjective: scenario must be a csid_jax.Scenario"
    ):
        cj.PerformanceObjective(quadratic().objective)
    # The step budget is the simulated J's: an objective brings its own.
    with pytest.raises(TypeError, match="trial_step_factor is the simulated J's setting"):
        cj.Problem(quadratic().objective, cj.ConstraintSet("CU"), trial_step_factor=3.0)


def test_a_state_that_is_not_this_optimizers_record_is_refused():
    record = cj.minimize(quadratic(), cj.ProjectedBFGS(), np.ones(7), max_iter=1)
    with pytest.raises(
        ValueError,
        match="state is a record of the 'bfgs' optimizer, not of 'spg'.*cj.OPTIMIZERS\\['bfgs'\\]",
    ):
        cj.minimize(quadratic(), cj.SpectralProjectedGradient(), state=record, max_iter=3)
    with pytest.raises(
        ValueError, match="state must be a record that minimize returned.*it has no iteration"
    ):
        cj.minimize(quadratic(), cj.ProjectedBFGS(), state={"optimizer": "bfgs", "z": [1.0] * 7})
    with pytest.raises(TypeError, match="state must be a record"):
        cj.minimize(quadratic(), cj.ProjectedBFGS(), state=[1.0] * 7)


def test_resuming_under_another_problem_is_refused_naming_what_differs():
    import json

    nominal = cj.Scenario()
    n = nominal.n_sections
    record = cj.minimize(
        quadratic(n=n, scenario=nominal),
        cj.ProjectedBFGS(),
        np.ones(nominal.design.size),
        max_iter=1,
    )
    assert (
        record["problem"]["constraint"]["label"] == "CU"
        and record["problem"]["scenario"]["hub_mass"] == 120.0
    )
    saved = json.loads(json.dumps(record))  # as a checkpoint file holds it
    resumed = cj.minimize(
        quadratic(n=n, scenario=cj.Scenario()),
        cj.ProjectedBFGS(),
        state=saved,
        max_iter=3,
        gtol=0.0,
    )
    assert resumed.iterations == 3
    with pytest.raises(ValueError, match="another problem.*scenario.hub_mass: 120.0 -> 300.0"):
        cj.minimize(
            quadratic(n=n, scenario=cj.Scenario(hub_mass=300.0)),
            cj.ProjectedBFGS(),
            state=saved,
            max_iter=3,
        )
    with pytest.raises(ValueError, match="another problem.*constraint: .*'CU'.* -> .*'CC'"):
        cj.minimize(
            quadratic("CC", n=n, scenario=nominal), cj.ProjectedBFGS(), state=saved, max_iter=3
        )
    # Another objective (same areas, same set) is another problem too.
    unit = cj.minimize(quadratic(), cj.ProjectedBFGS(), np.ones(7), max_iter=1)
    with pytest.raises(
        ValueError,
        match="another problem.*objective: 'unit quadratic' -> 'quadratic CENTER/WEIGHTS'\\.$",
    ):
        cj.minimize(weighted_quadratic("CU"), cj.ProjectedBFGS(), state=unit, max_iter=3)
    # A record saved before the problem was recorded resumes as before.
    old = {k: v for k, v in saved.items() if k != "problem"}
    assert (
        cj.minimize(
            quadratic(n=n, scenario=cj.Scenario(hub_mass=300.0)),
            cj.ProjectedBFGS(),
            state=old,
            max_iter=2,
            gtol=0.0,
        ).iterations
        == 2
    )


def test_log_gains_beyond_50_are_refused_for_the_simulation(nominal):
    problem = cj.Problem(nominal, cj.ConstraintSet("CU"))
    layout = nominal.design
    n, size = layout.n_sections, layout.size
    z0 = cj.to_scaled(cj.initial_design("uniform"), layout)
    shape = f"z0 must have shape \\({size},\\) = n_sections areas \\+ 4 log-gains, got \\({size - 1},\\)"
    with pytest.raises(ValueError, match=shape):
        cj.minimize(problem, cj.ProjectedBFGS(), z0[:-1])
    with pytest.raises(
        ValueError, match=f"log-gains log G must lie within \\+-50.*cj.to_scaled\\(gamma, {n}\\)"
    ):
        cj.minimize(
            problem,
            cj.ProjectedBFGS(),
            np.where(np.arange(size) == layout.names.index("G2"), 60.0, z0),
        )
    assert problem.n_values == problem.n_gradients == 0


def test_physical_gamma_for_z0_is_refused_at_once_suggesting_to_scaled(nominal):
    gamma = np.asarray(
        cj.initial_design("uniform")
    )  # gains 1.5, 15, 0.035, 0.35: as log G, G2 = e^15
    problem = cj.Problem(nominal, cj.ConstraintSet("CU"))
    stiff = f"too stiff for the explicit solver.*G2 = 3.27e\\+06.*cj.to_scaled\\(gamma, {nominal.n_sections}\\)"
    with pytest.raises(ValueError, match=stiff):
        cj.minimize(problem, cj.ProjectedGaussNewton(), gamma)
    assert problem.n_values == problem.n_gradients == 0


def test_non_finite_designs_are_told_apart(nominal):
    problem = cj.Problem(nominal, cj.ConstraintSet("CU"))
    layout = nominal.design
    z = cj.to_scaled(cj.initial_design("uniform"), layout)
    entry = np.arange(layout.size)
    assert problem.value(np.where(entry == 2, np.nan, z)) == np.inf
    assert problem.last_failure == "non-finite design: an area ratio xi is NaN or inf"
    assert problem.value(np.where(entry == layout.names.index("G3"), np.nan, z)) == np.inf
    assert "a log-gain log G is NaN or inf" in problem.last_failure
    assert problem.value(np.where(entry == layout.names.index("G3"), 800.0, z)) == np.inf
    assert "a gain exp(log G) overflows" in problem.last_failure and problem.n_failures == 3


@pytest.mark.raises_in_jit
def test_a_step_limit_too_small_is_told_from_a_design_too_stiff():
    gamma = cj.initial_design("uniform")
    starved = cj.Scenario(t_final=40.0, slew_time=30.0, max_steps=1)
    with pytest.raises(
        RuntimeError,
        match="step limit, 1 steps \\(Scenario.max_steps = 1\\).*not too stiff.*increase Scenario.max_steps",
    ):
        cj.performance_index(gamma, starved)
    stiff = cj.Scenario(t_final=40.0, slew_time=30.0, max_steps=2000)
    layout = stiff.design
    huge_gains = layout.join(layout.areas(gamma), jnp.full(layout.n_gains, 1e12))
    tiny_areas = layout.join(jnp.full(layout.n_sections, 1e-12), layout.gains(gamma))
    for degenerate in (huge_gains, tiny_areas):
        with pytest.raises(
            RuntimeError, match="too stiff for the explicit solver.*Huge gains or tiny areas"
        ):
            cj.performance_index(degenerate, stiff)
    # A state that overflows at once: every step is rejected, and the message says why.
    blown = cj.Scenario(eta0=[1e150, 0.0, 0.0], t_final=40.0, slew_time=30.0, max_steps=2000)
    with pytest.raises(
        RuntimeError, match="the dynamics are not finite at t = 0.*check the initial state"
    ):
        cj.performance_index(gamma, blown)
    # The optimizers' Problem says the same of a failed evaluation.
    problem = cj.Problem(stiff, cj.ConstraintSet("UU"))
    assert problem.value(cj.to_scaled(tiny_areas, layout)) == np.inf
    assert "too stiff for the explicit solver" in problem.last_failure
    problem = cj.Problem(starved, cj.ConstraintSet("UU"))
    assert problem.value(cj.to_scaled(gamma, layout)) == np.inf
    assert (
        "Scenario.max_steps = 1" in problem.last_failure
        and "increase Scenario.max_steps" in problem.last_failure
    )
    # Under jit the message is fixed, and names the limit and both causes.
    with pytest.raises(
        Exception, match="step limit \\(Scenario.max_steps = 1, or the step_budget\\).*too stiff"
    ):
        jax.jit(cj.performance_index)(gamma, starved)


@pytest.mark.raises_in_jit
def test_bad_save_times_and_tolerances_are_refused(short):
    gamma = cj.initial_design("uniform")
    with pytest.raises(ValueError, match="ts must be finite times in s, got 1 NaN or inf of 2"):
        cj.simulate(gamma, short, jnp.array([0.0, jnp.nan]))
    with pytest.raises(ValueError, match="Scenario.rtol must be below 1"):
        cj.Scenario(rtol=1.0)
    with pytest.raises(Exception, match="Scenario.rtol is invalid"):
        jax.jit(lambda s: s.checked().rtol)(eqx.tree_at(lambda s: s.rtol, short, jnp.asarray(2.0)))


def test_stability_radii_are_those_of_the_tableaux():
    import diffrax

    from csid_jax._solve._stiffness import STABILITY_RADIUS

    for name, solver in (
        ("dopri8", diffrax.Dopri8),
        ("tsit5", diffrax.Tsit5),
        ("dopri5", diffrax.Dopri5),
    ):
        tableau = solver.tableau
        b = np.asarray(tableau.b_sol)
        a = np.zeros((b.size, b.size))
        for i, row in enumerate(tableau.a_lower):
            a[i + 1, : len(row)] = row
        z = np.outer(np.linspace(0.01, 8.0, 1600), np.exp(1j * np.linspace(np.pi / 2, np.pi, 91)))
        # R(z) = 1 + z b.k with k = 1 + z A k, solved stage by stage (A strictly lower).
        k = []
        for i in range(b.size):
            k.append(1 + z * sum(a[i, j] * k[j] for j in range(i)))
        stable = np.abs(1 + z * sum(b[i] * k[i] for i in range(b.size))) <= 1
        radius = np.max(np.abs(z[stable]))
        assert radius == pytest.approx(STABILITY_RADIUS[name], abs=0.02), name


@pytest.mark.parametrize(
    "core, error, message",
    [
        (
            "0",
            TypeError,
            "configure_cpu: core must be an int \\(a CPU core index\\) or None, got str '0'",
        ),
        (1.0, TypeError, "core must be an int"),
        (True, TypeError, "core must be an int"),
        (-1, ValueError, "configure_cpu: core must be in 0 \\.\\. "),
        (10_000, ValueError, "this machine has"),
    ],
)
def test_configure_cpu_checks_core(core, error, message):
    import os

    before = (
        os.environ.get("XLA_FLAGS"),
        os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None,
    )
    with pytest.raises(error, match=message):
        cj.configure_cpu(core=core)
    assert (
        os.environ.get("XLA_FLAGS"),
        os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None,
    ) == before


def test_scenario_file_angles_beyond_a_turn_are_refused_and_degrees_accepted(tmp_path):
    def load(text):
        path = tmp_path / "craft.toml"
        path.write_text(text)
        return cj.load_scenario(path)

    with pytest.raises(
        ValueError,
        match="slew_angle = -30 rad is beyond \\+-2 pi.*radians; for degrees write slew_angle_deg = -30",
    ):
        load("slew_angle = -30\n")
    with pytest.raises(ValueError, match="theta0 = 45 rad is beyond \\+-2 pi.*theta0_deg = 45"):
        load("theta0 = 45.0\n")
    scenario = load("slew_angle_deg = -30\ntheta0_deg = 30.0\n")
    assert float(scenario.slew_angle) == pytest.approx(-np.pi / 6, rel=1e-15)
    assert float(scenario.theta0) == pytest.approx(np.pi / 6, rel=1e-15)
    with pytest.raises(
        ValueError, match="give slew_angle \\(rad\\) or slew_angle_deg \\(degrees\\), not both"
    ):
        load("slew_angle = -0.5\nslew_angle_deg = -30\n")
    with pytest.raises(ValueError, match="slew_angle_deg must be a number"):
        load('slew_angle_deg = "-30"\n')
    with pytest.raises(ValueError, match="did you mean 'slew_angle_deg'"):
        load("slew_angle_degs = -30\n")
    # Within a turn, radians are taken as they are; Scenario itself takes any slew.
    assert float(load("slew_angle = -6.0\n").slew_angle) == -6.0
    assert float(cj.Scenario(slew_angle=-4 * np.pi).slew_angle) == pytest.approx(-4 * np.pi)


def test_scenario_mapping_takes_numpy_ints():
    assert (
        cj.scenario_from_mapping({"n_modes": np.int64(2), "max_steps": np.int32(5000)}).max_steps
        == 5000
    )


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        (
            {"area_sum": np.nan},
            ValueError,
            "ConstraintSet.area_sum must be a finite sum\\(xi\\) > 0, got nan",
        ),
        ({"area_sum": -10.0}, ValueError, "area_sum must be a finite"),
        (
            {"xi_min": 2.0},
            ValueError,
            "0 < xi_floor <= xi_min < xi_max, got xi_floor = 0.05, xi_min = 2.0, xi_max = 1.5",
        ),
        ({"xi_max": np.nan}, ValueError, "xi_max = nan"),
        ({"xi_min": "0.5"}, TypeError, "ConstraintSet.xi_min must be a number, got str '0.5'"),
    ],
)
def test_constraint_set_values_are_checked(kwargs, error, message):
    with pytest.raises(error, match=message):
        cj.ConstraintSet("CC", **kwargs)
    assert float(cj.ConstraintSet("CC", area_sum=np.float64(12.0)).area_sum) == 12.0


def test_a_stiff_design_within_the_stability_bound_is_still_named_stiff():
    # The physical gamma passed as z on a short manoeuvre: the stability bound (76 246
    # steps) is below the limit, yet the loop is 3.4e4 times faster than the beam.
    from csid_jax._solve._stiffness import Stiffness, _limit_message

    scenario = cj.Scenario(t_final=20.0, slew_time=10.0)
    gamma = scenario.design.join(np.ones(scenario.n_sections), np.exp([1.5, 15.0, 0.035, 0.35]))
    message = _limit_message(
        Stiffness(21006.0, 0.62, 76_246), gamma, scenario, 100_000, "the solve reached"
    )
    assert "most likely because the design is stiff" in message and "not too stiff" not in message
    sound = _limit_message(Stiffness(10.0, 20.0, 500), gamma, scenario, 100, "the solve reached")
    assert "not too stiff" in sound and "increase Scenario.max_steps" in sound


def test_an_orbit_inside_the_earth_is_refused():
    with pytest.raises(ValueError, match="orbit_radius = 1e\\+06 m is inside the Earth"):
        cj.Scenario(orbit_radius=1e6)
    assert (
        float(cj.Scenario(orbit_radius=1e6, mu=4.9048695e12).orbit_radius) == 1e6
    )  # the Moon's mu: its choice
    assert (
        float(cj.Scenario(orbit_radius=1e6, mu=0.0).orbit_radius) == 1e6
    )  # no orbit: R only places the hub
