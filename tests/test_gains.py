"""Starting gains carried to another spacecraft keep what the paper's gains do."""

import math

import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

pytestmark = pytest.mark.loop  # the development loop (docs/tests.md)


def _invariants(gains, scenario):
    """Rigid closed loop: omega_c t_m and damping ratio; first mode: added stiffness and
    damping ratio of the tip force. I* from the FE beam's point masses (`rigid_inertia`)."""
    beam = cj.beam_model(jnp.ones(scenario.n_sections), scenario)
    inertia = float(cj.rigid_inertia(beam, scenario))
    g1, g2, g3, g4 = (float(g) for g in gains)
    omega, tip = float(beam.omega[0]), float(beam.tip_shape[0])
    return np.array(
        [
            math.sqrt(g1 / inertia) * float(scenario.slew_time),
            g2 / (2 * math.sqrt(g1 * inertia)),
            g3 * tip**2 / omega**2,
            g4 * tip**2 / (2 * omega),
        ]
    )


def test_starting_gains_are_table_2_on_the_paper_spacecraft():
    np.testing.assert_allclose(
        cj.starting_gains(cj.Scenario()),
        cj.Scenario().design.gains(cj.initial_design("uniform")),
        rtol=1e-12,
    )


def test_starting_gains_keep_the_closed_loop_of_the_paper_spacecraft():
    paper = cj.Scenario()
    other = cj.Scenario.at_altitude(
        500e3,
        hub_mass=300.0,
        hub_inertia=400.0,
        beam_length=30.0,
        slew_time=90.0,
        t_final=270.0,
        theta0=math.pi / 2,
        slew_angle=-math.pi / 2,
    )
    gains = cj.starting_gains(other)
    # The new spacecraft is stiffer to turn and its beam softer: the gains do change...
    assert not np.allclose(gains, cj.starting_gains(paper), rtol=0.1)
    # ... so that the closed loop keeps the paper's frequencies and damping ratios.
    np.testing.assert_allclose(
        _invariants(gains, other), _invariants(cj.starting_gains(paper), paper), rtol=1e-9
    )
