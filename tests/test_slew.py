"""The reference slew: the fixed (paper) and the design's own reference torque, the slew
check, and the own-spacecraft starting point."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj
from csid_jax._scenario._scenario import CALIBRATED_W_Q, CALIBRATED_W_R, CALIBRATED_W_S

TAILORED = cj.initial_design("tailored")
UNIFORM = cj.initial_design("uniform")


def _rigid_inertia(gamma, scenario):
    return float(cj.rigid_inertia(cj.beam_model(scenario.design.areas(gamma), scenario), scenario))


@pytest.mark.parametrize("reference", ["nominal", "design"])
def test_reference_end_matches_the_rigid_body_closed_form(reference):
    # Without gravity (mu = 0, at rest in inertial space) a rigid body of inertia I under
    # the bang-bang torque +-T* over t_m/2 each turns T* t_m^2 / (4 I) and ends at rest:
    # the elementary double integration of T*/I (e.g. Wie, Space Vehicle Dynamics and
    # Control, 2nd ed., Sec. 7.3, rest-to-rest bang-bang slews).
    scenario = cj.Scenario(mu=0.0, reference=reference)
    inertia = _rigid_inertia(TAILORED, scenario)
    amplitude = float(
        cj.reference_torque_amplitude(
            scenario, cj.beam_model(scenario.design.areas(TAILORED), scenario)
        )
    )
    expected_turn = amplitude * float(scenario.slew_time) ** 2 / (4 * inertia)
    check = cj.slew_check(TAILORED, scenario)
    # Theta is measured from the local vertical, which turns by Phi = (A*'s sideways
    # motion as the body turns about its mass centre, ~1 m) / R (6.8e6 m): ~1e-7 rad.
    assert float(check.reference_end - scenario.theta0) == pytest.approx(expected_turn, abs=1e-6)
    if reference == "design":
        assert float(check.miss) == pytest.approx(0.0, abs=1e-6)
        assert bool(check.ok)
    else:
        nominal = float(cj.reference_torque_amplitude(scenario)) / (4 * float(scenario.slew_angle))
        nominal *= float(scenario.slew_time) ** 2  # I* of the uniform design
        assert float(check.fraction) == pytest.approx(abs(nominal / inertia - 1), abs=2e-6)


def test_the_fixed_torque_misses_the_slew_of_the_tailored_design_and_says_so():
    check = cj.slew_check(TAILORED, cj.Scenario())
    assert float(check.fraction) > cj.SLEW_MISS_TOLERANCE
    assert not bool(check.ok)
    assert "WARNING" in str(check)
    uniform = cj.slew_check(UNIFORM, cj.Scenario())
    assert bool(uniform.ok) and "WARNING" not in str(uniform)
    assert cj.SlewCheck.from_dict(check.to_dict()).to_dict() == check.to_dict()


def test_design_reference_is_the_paper_torque_for_the_uniform_beam():
    # I*(xi = 1) from the quadrature points equals the closed-form uniform-beam inertia
    # (the integrand is quadratic along the beam), so J is unchanged there.
    nominal, design = cj.Scenario(), cj.Scenario(reference="design")
    beam = cj.beam_model(design.design.areas(UNIFORM), design)
    np.testing.assert_allclose(
        cj.reference_torque_amplitude(design, beam),
        cj.reference_torque_amplitude(nominal),
        rtol=1e-13,
    )
    np.testing.assert_allclose(
        cj.performance_index(UNIFORM, design), cj.performance_index(UNIFORM, nominal), rtol=1e-10
    )
    with pytest.raises(ValueError, match="beam model"):
        cj.reference_torque_amplitude(design)


def test_design_reference_changes_J_and_its_gradient_matches_central_differences():
    scenario = cj.Scenario(reference="design")
    f = jax.jit(lambda g: cj.performance_index(g, scenario))
    assert abs(float(f(TAILORED)) - float(cj.performance_index(TAILORED, cj.Scenario()))) > 1e-3
    grad = jax.grad(f)(TAILORED)
    for i in (0, scenario.n_sections - 1):  # the root section (most of I*) and the tip
        h = 1e-5
        step = jnp.zeros(scenario.n_design).at[i].set(h)
        fd = (float(f(TAILORED + step)) - float(f(TAILORED - step))) / (2 * h)
        assert float(grad[i]) == pytest.approx(fd, rel=1e-5, abs=1e-7)


def test_minimize_records_and_prints_the_slew(capsys):
    problem = cj.Problem(cj.Scenario(), cj.ConstraintSet("CU"))
    record = cj.minimize(
        problem,
        cj.ProjectedGaussNewton(),
        cj.Scenario().design.to_scaled(TAILORED),
        max_iter=0,
        verbose=True,
    )
    assert record.reason == cj.StopReason.ITERATION_LIMIT
    assert record["slew"]["ok"] is False and record["slew"]["fraction"] > 0.02
    out = capsys.readouterr().out
    assert "slew: rigid reference ends" in out and "WARNING" in out
    assert "WARNING" in str(record)


def test_starting_point_is_the_paper_start_on_the_paper_spacecraft():
    scenario, gamma0 = cj.starting_point(cj.Scenario())
    np.testing.assert_allclose(gamma0, UNIFORM, rtol=1e-14)
    # The frozen weights come from a solve at rtol 1e-8 run elsewhere (other steps): they
    # agree to the solve's tolerance, not to its last bits (w_s by 5.2e-10 measured).
    np.testing.assert_allclose(
        [scenario.w_q, scenario.w_r, scenario.w_s],
        [CALIBRATED_W_Q, CALIBRATED_W_R, CALIBRATED_W_S],
        rtol=1e-8,
    )


def test_the_tailored_start_needs_the_paper_sections():
    fewer = cj.Scenario(n_sections=5)
    with pytest.raises(
        ValueError, match="tailored design has .* sections; this scenario has n_sections = 5"
    ):
        cj.starting_point(fewer, "tailored", calibrate=False)
    _, gamma0 = cj.starting_point(fewer, calibrate=False)
    assert gamma0.shape == (fewer.n_design,)
    np.testing.assert_array_equal(fewer.design.areas(gamma0), 1.0)


def test_starting_point_balances_the_terms_of_another_spacecraft(tmp_path):
    own = cj.Scenario.at_altitude(
        700e3,
        hub_mass=500.0,
        hub_inertia=800.0,
        beam_length=12.0,
        slew_angle=-math.radians(30),
        theta0=math.radians(30),
        slew_time=40.0,
        t_final=120.0,
        reference="design",
    )
    scenario, gamma0 = cj.starting_point(own)
    np.testing.assert_allclose(own.design.gains(gamma0), cj.starting_gains(own), rtol=0)
    terms = cj.cost_breakdown(gamma0, scenario)
    for term in (terms.q, terms.r, terms.s):
        assert float(term) == pytest.approx(
            float(cj.performance_index(gamma0, scenario)) / 3, rel=1e-9
        )
    # The TOML path does the same: reference "design" by default, weights at this start.
    path = tmp_path / "own.toml"
    path.write_text(
        "hub_mass = 500.0\nhub_inertia = 800.0\nbeam_length = 12.0\naltitude = 700e3\n"
        f"slew_angle = {-math.radians(30)!r}\ntheta0 = {math.radians(30)!r}\nslew_time = 40.0\n"
        "t_final = 120.0\ncalibrate_weights = true\n"
    )
    loaded = cj.load_scenario(path)
    assert loaded.reference == "design"
    np.testing.assert_allclose(
        [loaded.w_q, loaded.w_r, loaded.w_s], [scenario.w_q, scenario.w_r, scenario.w_s], rtol=1e-12
    )
    path.write_text(path.read_text() + 'reference = "nominal"\n')
    assert cj.load_scenario(path).reference == "nominal"


def test_the_reference_is_static_and_checked():
    with pytest.raises(ValueError, match="reference"):
        cj.Scenario(reference="own")
    leaves = jax.tree_util.tree_leaves(cj.Scenario(reference="design"))
    assert "design" not in leaves
    assert cj.Scenario().reference == "nominal"
