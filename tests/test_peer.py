"""Cross-check against the independent NumPy/SciPy implementation in tests/peer.py."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj
from tests.peer import peer_cost, scenario_numbers

from .helpers import J

SCENARIO = cj.Scenario(t_final=24.0, slew_time=16.0, rtol=1e-10, atol=1e-10)


def random_design(seed):
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    xi = jax.random.uniform(k1, (10,), minval=0.5, maxval=1.5)
    gains = cj.initial_design("uniform")[10:] * jnp.exp(jax.random.uniform(k2, (4,), minval=-1.0, maxval=1.0))
    return jnp.concatenate([xi, gains])


@pytest.mark.parametrize(
    "gamma", [cj.initial_design("uniform"), cj.initial_design("tailored"), random_design(3)], ids=["uniform", "tailored", "random"]
)
def test_independent_peer_agrees_on_j(gamma):
    ours = float(J(gamma, SCENARIO))
    theirs = peer_cost(np.asarray(gamma), scenario_numbers(SCENARIO))
    assert abs(ours - theirs) <= 1e-6 * abs(theirs), (ours, theirs)


def test_peer_agrees_without_orbit_and_with_mass_weight():
    import equinox as eqx

    sc = eqx.tree_at(lambda s: (s.mu, s.mass_weight), SCENARIO, (jnp.zeros(()), jnp.asarray(0.1)))
    gamma = cj.initial_design("tailored")
    ours = float(J(gamma, sc))
    theirs = peer_cost(np.asarray(gamma), scenario_numbers(sc))
    assert abs(ours - theirs) <= 1e-6 * abs(theirs), (ours, theirs)
