import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

from .helpers import J, breakdown, central_difference, grad_J


def test_calibration_reproduces_paper_j0_and_frozen_weights(nominal):
    calibrated = cj.calibrate_weights(cj.Scenario(w_q=1.0, w_r=1.0, w_s=1.0))
    for name in ("w_q", "w_r", "w_s"):
        np.testing.assert_allclose(getattr(calibrated, name), getattr(nominal, name), rtol=1e-6)
    terms = breakdown(cj.initial_design("uniform"), nominal)
    np.testing.assert_allclose(terms.total, 111.73, rtol=1e-6)
    for part in (terms.q, terms.r, terms.s):
        np.testing.assert_allclose(part, 111.73 / 3, rtol=1e-6)
    assert float(terms.mass) == 0.0


def test_mass_term(nominal):
    sc = eqx.tree_at(lambda s: s.mass_weight, nominal, 40.0)
    terms = breakdown(cj.initial_design("uniform"), sc)
    np.testing.assert_allclose(terms.mass, 40.0 * 4.00008, rtol=1e-12)
    np.testing.assert_allclose(terms.total, terms.mass + 111.73, rtol=1e-6)


def test_every_design_variable_changes_j(short):
    gamma = cj.initial_design("tailored")
    j0 = float(J(gamma, short))
    for i in range(short.n_design):
        j1 = float(J(gamma.at[i].multiply(1.05), short))
        assert abs(j1 - j0) > 1e-6 * abs(j0), i


def test_reverse_gradient_matches_central_differences(short):
    gamma = cj.initial_design("tailored")
    g = np.asarray(grad_J(gamma, short))

    def f(x):
        return float(J(x, short))

    fd = np.array([central_difference(f, gamma, i, rel_step=1e-4) for i in range(short.n_design)])
    scale = np.abs(g).max()
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-7 * scale)


def test_forward_mode_matches_reverse_mode(short):
    gamma = cj.initial_design("uniform")
    fwd = eqx.filter_jit(
        jax.jacfwd(lambda x, s: cj.performance_index(x, s, adjoint=diffrax.ForwardMode()))
    )(gamma, short)
    rev = grad_J(gamma, short)
    np.testing.assert_allclose(fwd, rev, rtol=1e-9, atol=1e-12 * float(jnp.abs(rev).max()))


def test_changing_values_never_recompiles(short):
    @eqx.debug.assert_max_traces(max_traces=1)
    def traced(gamma, sc):
        return cj.performance_index(gamma, sc)

    f = eqx.filter_jit(traced)
    gamma = cj.initial_design("uniform")
    f(gamma, short)
    f(gamma.at[3].set(1.2), short)
    new_values = tuple(jnp.array(v, dtype=jnp.float64) for v in (35.0, 3.9e14, 2.0))
    f(gamma, eqx.tree_at(lambda s: (s.t_final, s.mu, s.w_r), short, new_values))


def test_vmap_over_designs_and_scenario_values(short):
    gammas = jnp.stack([cj.initial_design("uniform"), cj.initial_design("tailored")])
    batched = jax.vmap(lambda g: cj.performance_index(g, short))(gammas)
    np.testing.assert_allclose(batched, [J(g, short) for g in gammas], rtol=1e-8)
    mus = jnp.array([3.986004418e14, 0.0])
    over_mu = jax.vmap(
        lambda mu: cj.performance_index(gammas[0], eqx.tree_at(lambda s: s.mu, short, mu))
    )(mus)
    assert over_mu[0] != over_mu[1]
    np.testing.assert_allclose(
        over_mu[1], J(gammas[0], eqx.tree_at(lambda s: s.mu, short, 0.0)), rtol=1e-8
    )


def test_gradient_with_respect_to_scenario_fields(short):
    gamma = cj.initial_design("uniform")
    g = eqx.filter_jit(eqx.filter_grad(lambda s: cj.performance_index(gamma, s)))(short)
    assert float(g.w_r) > 0 and float(g.w_q) > 0
    assert float(jnp.abs(g.youngs_modulus)) > 0


@pytest.mark.raises_in_jit
def test_bad_input_raises_clearly(short):
    with pytest.raises(ValueError, match="gamma must have shape"):
        cj.performance_index(jnp.ones(13), short)
    with pytest.raises(Exception, match="area ratio xi must be positive"):
        J(cj.initial_design("uniform").at[2].set(-0.1), short)
    with pytest.raises(ValueError, match="initial_design"):
        cj.initial_design("optimal")
    with pytest.raises(ValueError, match="ts must"):
        cj.simulate(cj.initial_design("uniform"), short, jnp.array([0.0, 100.0]))


@pytest.mark.raises_in_jit  # the user's default: diffrax's step limit raising inside jit
def test_failed_solve_is_reported(short):
    starved = cj.Scenario(t_final=40.0, slew_time=30.0, max_steps=20)
    gamma = cj.initial_design("uniform")
    with pytest.raises(Exception, match="max_steps"):
        cj.performance_index(gamma, starved)
    terms = cj.cost_breakdown(gamma, starved, throw=False)
    assert not bool(terms.succeeded)
    assert np.isnan(float(terms.total))


@pytest.mark.raises_in_jit
def test_values_set_by_tree_at_are_checked_where_they_are_used(short):
    gamma = cj.initial_design("uniform")
    negative = eqx.tree_at(lambda s: s.density, short, jnp.asarray(-2800.0))
    with pytest.raises(ValueError, match="Scenario.density must be positive"):
        cj.performance_index(gamma, negative)  # concrete: at once
    with pytest.raises(Exception, match="Scenario.density is invalid"):
        J(gamma, negative)  # traced: at run time, before any solve
    early = eqx.tree_at(lambda s: s.t_final, short, jnp.asarray(10.0))
    with pytest.raises(Exception, match="t_final must be at least Scenario.slew_time"):
        J(gamma, early)
    with pytest.raises(ValueError, match="t_final = 10 s must be at least slew_time"):
        cj.Scenario(t_final=10.0, slew_time=30.0)
    with pytest.raises(Exception, match="area ratios xi must be finite"):
        J(gamma.at[4].set(jnp.inf), short)


@pytest.mark.raises_in_jit
def test_infeasible_mass_equality_raises_under_jit():
    project = jax.jit(lambda c, xi: c.project(xi))
    with pytest.raises(Exception, match="mass equality sum"):
        project(cj.ConstraintSet("CC", area_sum=20.0), jnp.ones(10))  # at most 10 x 1.5 = 15
    np.testing.assert_allclose(
        jnp.sum(project(cj.ConstraintSet("CC", area_sum=12.0), jnp.ones(10))), 12.0
    )


def test_failed_solve_without_throw_has_a_nan_gradient():
    starved = cj.Scenario(t_final=40.0, slew_time=30.0, max_steps=20)
    g = jax.grad(lambda x: cj.performance_index(x, starved, throw=False))(
        cj.initial_design("uniform")
    )
    assert np.all(np.isnan(np.asarray(g)))


def test_reference_torque_needs_no_eigensolve(nominal):
    # The closed form of the uniform rigid spacecraft's inertia against its point sums.
    uniform = cj.beam_model(jnp.ones(nominal.n_sections), nominal)
    inertia = cj.rigid_inertia(uniform, nominal)
    expected = 4 * nominal.slew_angle * inertia / nominal.slew_time**2
    np.testing.assert_allclose(cj.reference_torque_amplitude(nominal), expected, rtol=1e-13)


def test_expanded_gravity_matches_the_exact_path_in_j_and_gradient(short):
    # The default tidal expansion against the per-point exact field, in orbit, <= 1e-9.
    gamma = cj.initial_design("tailored")
    exact = cj.Scenario(t_final=40.0, slew_time=30.0, rtol=1e-10, atol=1e-10, gravity="exact")
    j, j_exact = float(J(gamma, short)), float(J(gamma, exact))
    assert abs(j - j_exact) <= 1e-9 * abs(j_exact)
    g, g_exact = np.asarray(grad_J(gamma, short)), np.asarray(grad_J(gamma, exact))
    assert np.linalg.norm(g - g_exact) <= 1e-9 * np.linalg.norm(g_exact)
