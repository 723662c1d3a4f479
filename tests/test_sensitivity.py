"""Forward sensitivities: J and its gradient as reverse mode gives them, and the
Gauss-Newton matrix as the time integral of the residuals' sensitivities."""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

_sensitivities = eqx.filter_jit(cj.sensitivities)


DESIGN = cj.Scenario().design  # the layout of the paper's designs


def random_design(seed=3):
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    xi = jax.random.uniform(k1, (DESIGN.n_sections,), minval=0.6, maxval=1.4)
    spread = jnp.exp(jax.random.uniform(k2, (DESIGN.n_gains,), minval=-0.4, maxval=0.4))
    return DESIGN.join(xi, DESIGN.gains(cj.initial_design("uniform")) * spread)


@pytest.mark.parametrize("design", ["uniform", "random"])
def test_value_and_gradient_match_reverse_mode(short, design):
    gamma = cj.initial_design("uniform") if design == "uniform" else random_design()
    scenario = eqx.tree_at(lambda s: s.mass_weight, short, 0.3)  # the mass term's gradient too
    out = _sensitivities(gamma, scenario)
    value, grad = eqx.filter_jit(jax.value_and_grad(cj.performance_index))(gamma, scenario)
    # The same controller on the same state: the same steps, except that a step right at
    # the acceptance threshold may round the other way in the other compiled program (or
    # on another CPU), and the steps after it differ. Round-off has moved these counts by
    # 1 (SSE4.2 code) and a 1-ulp design change moves a solve's by up to 5 of ~500: 1 % of
    # the steps. J then moves by a fraction of its error at rtol 1e-10 (up to 1.6e-11
    # against rtol 1e-13): 1e-10, not 1e-11.
    np.testing.assert_allclose(out.value, value, rtol=1e-10)
    np.testing.assert_allclose(
        out.gradient, grad, rtol=1e-8, atol=1e-10 * float(jnp.max(jnp.abs(grad)))
    )
    steps = int(cj.cost_breakdown(gamma, scenario).num_steps)
    assert abs(int(out.num_steps) - steps) <= 0.01 * steps


def test_directions_give_directional_derivatives(short):
    gamma = random_design(5)
    directions = jnp.array(np.random.default_rng(0).normal(size=(2, DESIGN.size)))
    full = _sensitivities(gamma, short)
    along = _sensitivities(gamma, short, directions)
    np.testing.assert_allclose(along.gradient, directions @ full.gradient, rtol=1e-9)
    np.testing.assert_allclose(
        along.gauss_newton, directions @ full.gauss_newton @ directions.T, rtol=1e-8
    )


def test_gauss_newton_is_the_integral_of_the_residual_sensitivities(short):
    """G = int Dr^T Dr dt, checked against forward-mode derivatives of the residuals on a
    fine time grid, integrated by Simpson's rule (independent of the augmented system)."""
    gamma = random_design(7)
    directions = jnp.eye(DESIGN.size)[
        jnp.array([DESIGN.names.index(n) for n in ("xi_3", "G2", "G4")])
    ]
    ts = jnp.linspace(0.0, short.t_final, 2001)

    def residuals(c):
        g = gamma + c @ directions
        traj = cj.simulate(g, short, ts, adjoint=diffrax.ForwardMode())
        omega = cj.beam_model(short.design.areas(g), short).omega
        feedback = traj.torque - traj.reference_torque
        blocks = [
            jnp.sqrt(short.w_q) * jnp.concatenate([traj.eta_rate, traj.eta * omega], 1),
            jnp.sqrt(short.w_r) * jnp.stack([feedback, short.lever_arm * traj.force], 1),
            jnp.sqrt(short.w_s)
            * jnp.stack([traj.theta - traj.theta_ref, traj.theta_rate - traj.theta_ref_rate], 1),
        ]
        return jnp.concatenate(blocks, 1)  # (times, residuals)

    dr = jax.jit(jax.jacfwd(residuals))(jnp.zeros(3))  # (times, residuals, 3)
    integrand = np.einsum("tri,trj->tij", dr, dr)
    dt = float(ts[1] - ts[0])
    weights = np.ones(ts.shape[0])
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    expected = dt / 3 * np.einsum("t,tij->ij", weights, integrand)
    out = _sensitivities(gamma, short, directions)
    # The torque switches at t_m/2 and t_m lie on the grid; the residuals are smooth between.
    np.testing.assert_allclose(
        out.gauss_newton, expected, rtol=2e-3, atol=1e-6 * np.max(np.abs(expected))
    )
    assert np.all(
        np.linalg.eigvalsh(np.asarray(out.gauss_newton)) > -1e-10 * np.max(np.abs(expected))
    )


@pytest.mark.raises_in_jit
def test_bad_directions_and_failed_solves(short):
    gamma = cj.initial_design("uniform")
    with pytest.raises(ValueError, match="directions must have shape"):
        cj.sensitivities(gamma, short, jnp.ones((2, 13)))
    starved = cj.Scenario(t_final=40.0, slew_time=30.0, max_steps=20)
    with pytest.raises(Exception, match="max_steps"):
        cj.sensitivities(gamma, starved)
    out = cj.sensitivities(gamma, starved, throw=False)
    assert not bool(out.succeeded)
    assert np.isnan(float(out.value)) and np.all(np.isnan(np.asarray(out.gradient)))
