"""Cross-check against the independent NumPy/SciPy peer (benchmarks/peers/numpy_peer.py),
and the peers' table of scenario numbers against csid_jax's defaults."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj
from benchmarks.peers import parameters
from benchmarks.peers.numpy_peer import peer_cost

from .helpers import J

SCENARIO = cj.Scenario(t_final=24.0, slew_time=16.0, rtol=1e-10, atol=1e-10)
NUMBERS = parameters.numbers(t_final=24.0, slew_time=16.0, rtol=1e-10, atol=1e-10)


def random_design(seed):
    layout = SCENARIO.design
    k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
    xi = jax.random.uniform(k1, (layout.n_sections,), minval=0.5, maxval=1.5)
    noise = jnp.exp(jax.random.uniform(k2, (layout.n_gains,), minval=-1.0, maxval=1.0))
    return layout.join(xi, layout.gains(cj.initial_design("uniform")) * noise)


def test_the_peers_table_is_the_nominal_scenario():
    """The peers' own numbers equal csid_jax's defaults, exactly: a change on one side
    and not the other fails here."""
    nominal = cj.Scenario()
    for name, value in parameters.NOMINAL.items():
        ours = getattr(nominal, name)
        if isinstance(value, tuple):
            assert np.asarray(ours).tolist() == list(value), name
        elif isinstance(value, float):
            assert float(ours) == value, name
        else:
            assert ours == value, name
    for name in ("uniform", "tailored"):
        assert np.asarray(cj.initial_design(name)).tolist() == parameters.design(name), name


def test_the_table_refuses_an_unknown_number_and_sizes_the_modal_state():
    with pytest.raises(KeyError, match="unknown scenario numbers \\['hub_mas'\\]"):
        parameters.numbers(hub_mas=1.0)
    assert parameters.numbers(n_modes=5)["eta0"] == (0.0,) * 5
    assert parameters.numbers()["eta0"] == parameters.NOMINAL["eta0"]


def test_the_peer_refuses_what_it_does_not_model():
    gamma = np.asarray(cj.initial_design("uniform"))
    with pytest.raises(ValueError, match="modes at rest"):
        peer_cost(gamma, parameters.numbers(eta0=(1e-3, 0.0, 0.0)))
    with pytest.raises(ValueError, match="gamma must have shape"):
        peer_cost(gamma[:-1], NUMBERS)


@pytest.mark.parametrize(
    "gamma",
    [cj.initial_design("uniform"), cj.initial_design("tailored"), random_design(3)],
    ids=["uniform", "tailored", "random"],
)
def test_independent_peer_agrees_on_j(gamma):
    ours = float(J(gamma, SCENARIO))
    theirs = peer_cost(np.asarray(gamma), NUMBERS)
    assert abs(ours - theirs) <= 1e-6 * abs(theirs), (ours, theirs)


def test_peer_agrees_without_orbit_and_with_mass_weight():
    import equinox as eqx

    sc = eqx.tree_at(lambda s: (s.mu, s.mass_weight), SCENARIO, (jnp.zeros(()), jnp.asarray(0.1)))
    gamma = cj.initial_design("tailored")
    ours = float(J(gamma, sc))
    theirs = peer_cost(np.asarray(gamma), {**NUMBERS, "mu": 0.0, "mass_weight": 0.1})
    assert abs(ours - theirs) <= 1e-6 * abs(theirs), (ours, theirs)
