"""The CasADi peer (benchmarks/casadi_peer.py), an independent model of the same physics,
agrees with csid_jax: J to 1e-6 and the gradient to 1e-5 at csid_jax's default tolerances."""

import numpy as np
import pytest

import csid_jax as cj

from .helpers import J, grad_J

casadi_peer = pytest.importorskip("benchmarks.casadi_peer")

# A shorter manoeuvre than the study's (same tolerances, weights, orbit and beam) keeps
# CasADi's adjoint solve to a few seconds.
SCENARIO = cj.Scenario(slew_time=16.0, t_final=24.0)


@pytest.fixture(scope="module")
def peer():
    return casadi_peer.CasadiPeer(casadi_peer.scenario_numbers(SCENARIO))


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))


@pytest.mark.parametrize("design", ["uniform", "random"])
def test_casadi_peer_agrees_on_j_and_adjoint_gradient(peer, design):
    gamma = np.asarray(cj.initial_design("uniform")) if design == "uniform" else casadi_peer.random_design()
    j, g = peer.value_and_grad(gamma)
    ours = float(J(gamma, SCENARIO))
    assert abs(float(j) - ours) <= 1e-6 * abs(ours), (float(j), ours)
    assert _rel(np.asarray(g).ravel(), grad_J(gamma, SCENARIO)) <= 1e-5


def test_casadi_forward_sensitivities_agree(peer):
    gamma = casadi_peer.random_design(7)
    forward = np.asarray(peer.forward_gradient(gamma)).ravel()
    assert _rel(forward, grad_J(gamma, SCENARIO)) <= 1e-5


def test_mode_derivatives_against_central_differences():
    fea = casadi_peer.BeamFEA(casadi_peer.scenario_numbers(SCENARIO))
    xi = np.linspace(1.4, 0.6, 10)
    jac = fea.mode_jacobian(xi)
    h = 1e-4  # O(h^2) truncation ~1e-8 relative
    for i in (0, 4, 9):
        step = np.zeros(10)
        step[i] = h
        fd = (fea.mode_vector(xi + step) - fea.mode_vector(xi - step)) / (2 * h)
        assert np.max(np.abs(jac[:, i] - fd)) <= 1e-6 * np.max(np.abs(fd)), i


def test_casadi_frequencies_match_csid_and_euler_bernoulli():
    """The peer's own FEA gives the uniform beam's clamped-free frequencies."""
    p = casadi_peer.scenario_numbers(SCENARIO)
    lam = casadi_peer.BeamFEA(p).mode_vector(np.ones(10))[:3]
    beta_l = np.array([1.8751040687, 4.6940911330, 7.8547574382])
    ei, rho_a = p["youngs_modulus"] * p["inertia_ref"], p["density"] * p["area_ref"]
    exact = beta_l**2 * np.sqrt(ei / (rho_a * p["beam_length"] ** 4))
    assert np.allclose(np.sqrt(lam), exact, rtol=1e-4)
    assert np.allclose(np.sqrt(lam), np.asarray(cj.beam_modes(np.ones(10), SCENARIO)[0])[:3], rtol=1e-8)


def test_changing_the_orbit_changes_the_peers_j(peer):
    """The peer's J depends on mu (the tidal field): a check that the test can fail."""
    import equinox as eqx
    import jax.numpy as jnp

    no_orbit = eqx.tree_at(lambda s: s.mu, SCENARIO, jnp.zeros(()))
    gamma = np.asarray(cj.initial_design("tailored"))
    other = casadi_peer.CasadiPeer(casadi_peer.scenario_numbers(no_orbit))
    j_orbit, j_free = float(peer.cost(gamma)), float(other.cost(gamma))
    assert j_orbit != j_free
    ours = float(J(gamma, no_orbit))
    assert abs(j_free - ours) <= 1e-6 * abs(ours)
