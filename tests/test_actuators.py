"""Actuators that saturate (`Scenario.torque_limit`, `force_limit`, `saturation_width`;
`cj.saturate`): the saturation's closed form, J unchanged by a limit above the peak
command, the bang-bang minimum time of a rigid rest-to-rest slew under a torque limit,
the slew check's infeasibility warning, gradients through the saturation, refusals."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

from .helpers import SHORT_MANOEUVRE, TOY_3D, J, central_difference, grad_J, simulate

WIDTH = cj.Scenario().saturation_width


@pytest.mark.loop
def test_saturate_is_exact_below_its_band_the_limit_above_and_c1_between():
    """Closed form: the command itself for |u| <= (1 - w) L, sign(u) L for |u| >= (1 + w)
    L, within w L / 4 of the hard clip (the largest gap at |u| = L), never above L; its
    slope 1 and 0 at the band's edges and 1 at a zero command; width 0 is the clip."""
    limit, width = 2.0, 0.1
    band = width * limit
    below = jnp.array([0.0, 0.3, -1.1, 1.8, -1.8])
    assert jnp.array_equal(cj.saturate(below, limit, width), below)
    above = jnp.array([2.2, -2.2, 5.0, -1e6])
    assert jnp.array_equal(cj.saturate(above, limit, width), jnp.sign(above) * limit)
    u = jnp.linspace(-4.0, 4.0, 8001)
    applied = cj.saturate(u, limit, width)
    gap = jnp.abs(applied - jnp.clip(u, -limit, limit))
    assert float(jnp.max(gap)) <= band / 4 * (1 + 1e-12)
    assert float(cj.saturate(jnp.asarray(limit), limit, width)) == pytest.approx(
        limit - band / 4, rel=1e-15
    )
    assert float(jnp.max(jnp.abs(applied))) <= limit
    slope = jax.vmap(jax.grad(lambda x: cj.saturate(x, limit, width)))
    edges = jnp.array([limit - band, limit + band, limit])
    np.testing.assert_allclose(slope(edges), [1.0, 0.0, 0.5], rtol=0, atol=1e-12)
    assert float(jax.grad(lambda x: cj.saturate(x, limit, width))(0.0)) == 1.0
    assert jnp.array_equal(cj.saturate(u, limit, 0.0), jnp.clip(u, -limit, limit))


def _design(scenario):
    """Uniform areas and the paper's starting gains, in `scenario`'s layout."""
    gains = cj.initial_design("uniform")[-4:]
    return scenario.design.join(jnp.ones(scenario.n_sections), gains)


def _short(**fields):
    return cj.Scenario(**SHORT_MANOEUVRE, **fields)


def test_a_limit_above_the_peak_command_leaves_j_unchanged_on_both_models():
    """A torque and force limit just above what the feedback commands (peak / (1 - w)):
    every command lies below the band, so J is the ideal actuators' (to 1e-12; the
    program only gains selects), and `simulate`'s applied torque is the commanded one."""
    for ideal in (_short(), cj.SpatialScenario(**TOY_3D)):
        gamma = _design(ideal)
        tr = simulate(gamma, ideal)
        torque_peak = np.max(np.abs(np.asarray(tr.commanded_torque)), axis=0)
        force_peak = float(np.max(np.abs(np.asarray(tr.commanded_force))))
        limited = type(ideal)(
            **{**_fields(ideal), "torque_limit": 1.01 * torque_peak / (1 - WIDTH)},
            force_limit=1.01 * force_peak / (1 - WIDTH),
        )
        assert float(J(gamma, limited)) == pytest.approx(float(J(gamma, ideal)), rel=1e-12)
        tr_limited = simulate(gamma, limited)
        np.testing.assert_array_equal(tr_limited.torque, tr_limited.commanded_torque)


def _fields(scenario):
    """The keyword fields that built `scenario` (its concrete mapping, limits left out)."""
    mapping = cj.scenario_to_mapping(scenario)
    mapping.pop("model", None)
    return {k: v for k, v in mapping.items() if k not in ("torque_limit", "force_limit")}


def _uniform_rigid_inertia(s: cj.Scenario) -> float:
    """I* of the uniform rigid spacecraft about its mass centre, in closed form: the hub's
    J3 plus a uniform rod of mass m on [r_h, r_h + L] about the hub centre, less the
    shift of the mass centre."""
    m = float(s.density * s.area_ref * s.beam_length)
    r, length = float(s.hub_radius), float(s.beam_length)
    about_hub = m * (r**2 + r * length + length**2 / 3)
    first = m * (r + length / 2)
    return float(s.hub_inertia) + about_hub - first**2 / (float(s.hub_mass) + m)


def test_a_torque_limit_below_the_reference_torque_gives_the_bang_bang_minimum_time():
    """A rigid rest-to-rest slew (no orbit, a beam 1000 times stiffer, no tip feedback)
    under |T| <= T_max = T* / 4, T* = 4 |dTheta| I* / t_m^2 the reference torque:

    - no applied torque exceeds T_max;
    - the attitude reaches (1 - eps) dTheta with a rate below w_tol no sooner than the
      bang-bang bound 2 sqrt((1 - eps) dTheta I / T_max) - w_tol I / T_max (|d2Theta| <=
      T_max / I; Bryson and Ho 1975, Sec. 7.3), and it does reach it;
    - the slew check flags t_m as infeasible and gives the minimum time 2 sqrt(dTheta I*
      / T_max) = 2 t_m, I* the uniform spacecraft's inertia in closed form."""
    ideal = cj.Scenario(
        mu=0.0, youngs_modulus=70e12, n_modes=2, slew_time=30.0, t_final=300.0, rtol=1e-9
    )
    inertia = _uniform_rigid_inertia(ideal)
    slew = abs(float(ideal.slew_angle))
    t_star = 4 * slew * inertia / float(ideal.slew_time) ** 2
    limit = t_star / 4
    scenario = cj.Scenario(**_fields(ideal), torque_limit=limit)
    gamma = cj.initial_design("uniform").at[-2:].set(0.0)  # no tip feedback
    tr = simulate(gamma, scenario)
    assert bool(tr.succeeded)
    assert float(jnp.max(jnp.abs(tr.torque))) <= limit
    eps, rate_tol = 0.01, 0.01 * slew / float(ideal.slew_time)
    turned = np.abs(np.asarray(tr.theta - ideal.theta0))
    arrived = (turned >= (1 - eps) * slew) & (np.abs(np.asarray(tr.theta_rate)) <= rate_tol)
    assert arrived.any(), "the limited slew never arrives in t_final"
    t_arrive = float(np.asarray(tr.t)[np.argmax(arrived)])
    bound = 2 * math.sqrt((1 - eps) * slew * inertia / limit) - rate_tol * inertia / limit
    assert t_arrive >= 0.99 * bound, (t_arrive, bound)  # 1 %: the beam's residual flexing

    check = cj.slew_check(gamma, scenario)
    assert not bool(check.within_limits) and not bool(check.ok)
    assert float(check.shortest_slew_time) == pytest.approx(
        2 * math.sqrt(slew * inertia / limit), rel=1e-10
    )
    assert float(check.shortest_slew_time) == pytest.approx(2 * float(ideal.slew_time), rel=1e-10)
    assert "Scenario.torque_limit" in str(check) and "infeasible" in str(check)
    roomy = cj.slew_check(gamma, cj.Scenario(**_fields(ideal), torque_limit=1.5 * t_star))
    assert bool(roomy.within_limits) and "torque_limit" not in str(roomy)


def test_the_3d_torque_limit_is_per_hub_axis_and_the_reference_peak_is_its_largest():
    """A 3-D slew about a non-principal axis with one limit per hub axis: each applied
    component stays within its own limit, the commanded torque exceeds it where the limit
    binds, and `reference_torque_peak` bounds T_rb(t) sampled over the slew and is reached
    by it (its extremes at t = 0 and t_m / 2, where the samples include t_m / 2 - 1e-9)."""
    ideal = cj.SpatialScenario(**TOY_3D)
    gamma = _design(ideal)
    commanded = np.max(np.abs(np.asarray(simulate(gamma, ideal).commanded_torque)), axis=0)
    limits = np.array([2.0, 0.5, 0.5]) * commanded
    tr = simulate(gamma, cj.SpatialScenario(**TOY_3D, torque_limit=tuple(limits)))
    applied = np.max(np.abs(np.asarray(tr.torque)), axis=0)
    assert np.all(applied <= limits)
    assert np.max(np.abs(np.asarray(tr.commanded_torque))[:, 1]) > limits[1]
    field = cj.closed_loop(gamma, ideal)
    half = 0.5 * float(ideal.slew_time)
    ts = jnp.concatenate([jnp.linspace(0.0, float(ideal.slew_time), 601), jnp.array([half - 1e-9])])
    sampled = np.max(np.abs(np.asarray(jax.vmap(field.reference_torque)(ts))), axis=0)
    peak = np.asarray(field.reference_torque_peak())
    assert np.all(sampled <= peak * (1 + 1e-12)) and np.all(sampled >= peak * (1 - 1e-6))


def test_gradients_through_a_binding_saturation_match_central_differences():
    """With the torque and tip-force limits binding (half of the ideal peaks), dJ/dgamma
    and dJ/dtorque_limit against central differences (float64, relative step 1e-5)."""
    gamma = cj.initial_design("tailored")
    ideal = _short(rtol=1e-11, atol=1e-11)
    tr = simulate(gamma, ideal)
    limits = dict(
        torque_limit=0.5 * float(jnp.max(jnp.abs(tr.commanded_torque))),
        force_limit=0.5 * float(jnp.max(jnp.abs(tr.commanded_force))),
    )
    scenario = _short(rtol=1e-11, atol=1e-11, **limits)
    grad = np.asarray(grad_J(gamma, scenario))
    for i in (0, 9, 10, 11, 12, 13):
        fd = float(central_difference(lambda g: J(g, scenario), gamma, i))
        assert abs(grad[i] - fd) <= 1e-5 * np.max(np.abs(grad)), (i, grad[i], fd)

    def j_of_limit(limit):
        return cj.performance_index(
            gamma, _short(rtol=1e-11, atol=1e-11, **limits | {"torque_limit": limit})
        )

    limit = limits["torque_limit"]
    exact = float(jax.grad(j_of_limit)(limit))
    h = 1e-5 * limit
    fd = (float(j_of_limit(limit + h)) - float(j_of_limit(limit - h))) / (2 * h)
    assert exact < 0 and abs(exact - fd) <= 1e-5 * abs(fd), (exact, fd)


@pytest.mark.loop
@pytest.mark.parametrize(
    "fields, message",
    [
        (dict(torque_limit=0.0), "torque_limit must be positive"),
        (dict(torque_limit=-1.0), "torque_limit must be positive"),
        (dict(force_limit=float("nan")), "force_limit must be finite"),
        (dict(force_limit=float("inf")), "force_limit must be finite"),
        (dict(saturation_width=1.0), "saturation_width must be below 1"),
        (dict(saturation_width=-0.1), "saturation_width must be non-negative"),
    ],
)
def test_a_bad_limit_is_refused_naming_the_field(fields, message):
    with pytest.raises(ValueError, match=message):
        cj.Scenario(**fields)


@pytest.mark.loop
def test_limits_go_through_scenario_files_and_the_3d_torque_takes_one_number_or_three():
    spatial = cj.SpatialScenario(torque_limit=0.4, force_limit=0.1)
    np.testing.assert_array_equal(spatial.torque_limit, [0.4, 0.4, 0.4])
    with pytest.raises(ValueError, match=r"torque_limit must have shape \(3,\)"):
        cj.SpatialScenario(torque_limit=(1.0, 2.0))
    with pytest.raises(ValueError, match=r"torque_limit must have shape \(\)"):
        cj.Scenario(torque_limit=(1.0, 2.0, 3.0))
    mapping = cj.scenario_to_mapping(cj.SpatialScenario(torque_limit=(0.1, 0.2, 0.3)))
    assert mapping["torque_limit"] == [0.1, 0.2, 0.3] and "force_limit" not in mapping
    back = cj.scenario_from_mapping(mapping)
    np.testing.assert_array_equal(back.torque_limit, [0.1, 0.2, 0.3])
    assert back.force_limit is None and cj.Scenario().torque_limit is None
    planar = cj.scenario_from_mapping({"torque_limit": 0.25, "saturation_width": 0.0})
    assert float(planar.torque_limit) == 0.25 and float(planar.saturation_width) == 0.0
