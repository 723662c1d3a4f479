"""The CasADi peer (benchmarks/peers/casadi_model.py), an independent model of the same
physics, agrees with csid_jax: J to 1e-6 and the gradient to 1e-5 at csid_jax's default
tolerances."""

import numpy as np
import pytest

import csid_jax as cj
from benchmarks.peers import parameters

from .helpers import J, grad_J

pytest.importorskip("casadi")
from benchmarks.casadi_peer import random_design  # noqa: E402
from benchmarks.peers.casadi_beam import BeamFEA  # noqa: E402
from benchmarks.peers.casadi_model import CasadiPeer  # noqa: E402

pytestmark = pytest.mark.slow  # the CasADi peer's solves

# A shorter manoeuvre than the study's (same tolerances, weights, orbit and beam) keeps
# CasADi's adjoint solve to a few seconds.
SCENARIO = cj.Scenario(slew_time=16.0, t_final=24.0)
NUMBERS = parameters.numbers(slew_time=16.0, t_final=24.0)


@pytest.fixture(scope="module")
def peer(peers):
    return peers.build(CasadiPeer, NUMBERS)


def _rel(a, b):
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b))) / np.max(np.abs(np.asarray(b))))


@pytest.mark.parametrize("design", ["uniform", "random"])
def test_casadi_peer_agrees_on_j_and_adjoint_gradient(peer, design):
    gamma = np.asarray(cj.initial_design("uniform")) if design == "uniform" else random_design()
    j, g = peer.value_and_grad(gamma)
    ours = float(J(gamma, SCENARIO))
    assert abs(float(j) - ours) <= 1e-6 * abs(ours), (float(j), ours)
    assert _rel(np.asarray(g).ravel(), grad_J(gamma, SCENARIO)) <= 1e-5


def test_casadi_forward_sensitivities_agree(peer):
    gamma = random_design(7)
    forward = np.asarray(peer.forward_gradient(gamma)).ravel()
    assert _rel(forward, grad_J(gamma, SCENARIO)) <= 1e-5


def test_mode_derivatives_against_central_differences():
    fea = BeamFEA(NUMBERS)
    n = SCENARIO.n_sections
    xi = np.linspace(1.4, 0.6, n)
    jac = fea.mode_jacobian(xi)
    h = 1e-4  # O(h^2) truncation ~1e-8 relative
    for i in (0, n // 2 - 1, n - 1):  # root, middle and tip sections
        step = np.zeros(n)
        step[i] = h
        fd = (fea.mode_vector(xi + step) - fea.mode_vector(xi - step)) / (2 * h)
        assert np.max(np.abs(jac[:, i] - fd)) <= 1e-6 * np.max(np.abs(fd)), i


def test_casadi_frequencies_match_csid_and_euler_bernoulli():
    """The peer's own FEA gives the uniform beam's clamped-free frequencies."""
    p = NUMBERS
    uniform = np.ones(SCENARIO.n_sections)
    lam = BeamFEA(p).mode_vector(uniform)[:3]
    beta_l = np.array([1.8751040687, 4.6940911330, 7.8547574382])
    ei, rho_a = p["youngs_modulus"] * p["inertia_ref"], p["density"] * p["area_ref"]
    exact = beta_l**2 * np.sqrt(ei / (rho_a * p["beam_length"] ** 4))
    assert np.allclose(np.sqrt(lam), exact, rtol=1e-4)
    assert np.allclose(np.sqrt(lam), np.asarray(cj.beam_modes(uniform, SCENARIO)[0])[:3], rtol=1e-8)


def test_changing_the_orbit_changes_the_peers_j(peer, peers):
    """The peer's J depends on mu (the tidal field): a check that the test can fail."""
    import equinox as eqx
    import jax.numpy as jnp

    no_orbit = eqx.tree_at(lambda s: s.mu, SCENARIO, jnp.zeros(()))
    gamma = np.asarray(cj.initial_design("tailored"))
    other = peers.build(CasadiPeer, {**NUMBERS, "mu": 0.0})
    j_orbit, j_free = float(peer.cost(gamma)), float(other.cost(gamma))
    assert j_orbit != j_free
    ours = float(J(gamma, no_orbit))
    assert abs(j_free - ours) <= 1e-6 * abs(ours)


def test_the_peer_refuses_a_scenario_without_geometric_stiffening(peers):
    with pytest.raises(ValueError, match="geometric stiffening"):
        peers.build(CasadiPeer, {**NUMBERS, "geometric_stiffening": False})


def test_the_case_bridge_gives_the_peer_the_cases_numbers():
    """`numbers_of` a study case's scenario is the table with the case's changes."""
    from benchmarks.casadi_peer import numbers_of

    assert numbers_of(cj.Scenario()) == parameters.NOMINAL
    changed = numbers_of(cj.Scenario(mu=0.0, n_modes=2, eta0=[1e-3, 0.0]))
    assert changed == parameters.numbers(mu=0.0, n_modes=2, eta0=(1e-3, 0.0))
