"""Bad inputs to the library get one clear error naming the argument or field, at once
where the value is concrete (issue 19, "Bad input and faults")."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj


def set_field(scenario, name, value):
    return eqx.tree_at(lambda s: getattr(s, name), scenario, jnp.asarray(value))


@pytest.mark.parametrize("bad", [-1.0, 0.0, np.nan, np.inf])
def test_fea_helpers_refuse_bad_areas(nominal, bad):
    xi = jnp.ones(10).at[3].set(bad)
    for helper in (cj.beam_modes, cj.beam_model, cj.beam_mass):
        with pytest.raises(ValueError, match="xi: every area ratio"):
            helper(xi, nominal)


def test_beam_mass_of_negative_areas_is_refused_not_negative(nominal):
    with pytest.raises(ValueError, match="finite and positive"):
        cj.beam_mass(-jnp.ones(10), nominal)
    assert float(cj.beam_mass(jnp.ones(10), nominal)) == pytest.approx(2800 * 7.143e-5 * 20)


def test_fea_helpers_check_fields_set_by_tree_at(nominal):
    for name in ("youngs_modulus", "density"):
        bad = set_field(nominal, name, -1.0)
        for helper in (cj.beam_modes, cj.beam_model, cj.beam_mass):
            with pytest.raises(ValueError, match=f"Scenario.{name} must be positive"):
                helper(jnp.ones(10), bad)


def test_traced_bad_areas_raise_at_run_time(nominal):
    modes = jax.jit(lambda xi: cj.beam_modes(xi, nominal)[0])
    assert np.all(np.isfinite(np.asarray(modes(jnp.ones(10)))))
    with pytest.raises(Exception, match="xi: every area ratio must be finite and positive"):
        modes(-jnp.ones(10))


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
    shaken = cj.Scenario(slew_angle=0.0, theta_rate0=1e-3, eta_rate0=[1e-3, 0.0, 0.0], t_final=40.0, slew_time=30.0)
    calibrated = cj.calibrate_weights(shaken)
    terms = cj.cost_breakdown(cj.initial_design("uniform"), calibrated)
    np.testing.assert_allclose([terms.q, terms.r, terms.s], 111.73 / 3, rtol=1e-6)
