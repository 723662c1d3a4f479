"""The CasADi peer of the 3-D model (benchmarks/peers/casadi_spatial.py), written
independently of csid_jax (inertial Cartesian hub position, Kane's equations by CasADi's
symbolic derivatives, CVODES with adjoint sensitivities), agrees with csid_jax's
SpatialScenario: the state rates at one state, J and its gradient over a 3-axis slew,
and, for the planar motion, the planar CasADi peer's J.

Tolerances: csid_jax at rtol = atol = 1e-10 (its J is then within 1e-10 of its 1e-12
value), the peer's CVODES (Adams) at rtol = atol = 1e-11 (within 3e-9 of its 1e-12
value; the two models' converged J differ by 5e-10)."""

import math

import equinox as eqx
import numpy as np
import pytest

import csid_jax as cj
from benchmarks.peers import parameters

from .helpers import J, grad_J

pytest.importorskip("casadi")
from benchmarks.peers.casadi_model import CasadiPeer  # noqa: E402
from benchmarks.peers.casadi_spatial import (  # noqa: E402
    SPATIAL_NOMINAL,
    CasadiSpatialPeer,
    spatial_numbers,
    spatial_numbers_of,
)

CSID_TOL = dict(rtol=1e-10, atol=1e-10)
PEER_TOL = dict(rtol=1e-11, atol=1e-11)
THREE_AXIS = dict(slew_axis=(0.3, -0.5, 1.0), roll0=0.05, pitch0=-0.03)
TAILORED = np.asarray(cj.initial_design("tailored"))


def _rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b)))


def test_the_peers_3d_table_is_the_nominal_spatial_scenario():
    """The peer's 3-D numbers are csid_jax's SpatialScenario defaults, and the bridge
    reads a scenario's changes."""
    assert spatial_numbers_of(cj.SpatialScenario()) == spatial_numbers()
    assert spatial_numbers_of(cj.SpatialScenario(**THREE_AXIS)) == spatial_numbers(**THREE_AXIS)
    assert set(SPATIAL_NOMINAL) <= set(spatial_numbers_of(cj.SpatialScenario()))
    assert spatial_numbers(n_modes_out=2)["eta0_out"] == (0.0, 0.0)
    with pytest.raises(KeyError, match="unknown scenario numbers"):
        spatial_numbers(yaw0=1.0)


def _circular_orbit(mu, radius, t):
    n = math.sqrt(mu / radius**3)
    c, s = math.cos(n * t), math.sin(n * t)
    return (
        radius * np.array([c, s, 0.0]),
        radius * n * np.array([-s, c, 0.0]),
        -(n**2) * radius * np.array([c, s, 0.0]),
    )


@eqx.filter_jit
def _csid_at(gamma, scenario, t, y):
    """csid_jax's state rates, `(phi, rate error)` and `(T, T_rb, F)` at (t, y)."""
    field = cj.closed_loop(gamma, scenario)
    return field(t, y, None), field.errors(t, y), field.controls(t, y)


def test_rates_errors_and_controls_agree_at_one_state(peers):
    """At a perturbed state (beam bent in both planes, attitude and rates off the
    reference's, hub off the circular orbit), in a scenario with J1 != J2 (so the hub's
    gravity-gradient torque acts), an out-of-plane family of its own stiffness and two
    modes: the peer's rates, attitude errors, torques, tip force and integrands are
    csid_jax's."""
    values = dict(
        THREE_AXIS, hub_inertia_1=50.0, hub_inertia_2=80.0, bending_inertia_ratio=1.5, n_modes_out=2
    )
    scenario = cj.SpatialScenario(**values, **CSID_TOL)
    peer = peers.build(CasadiSpatialPeer, spatial_numbers_of(scenario))
    gamma = TAILORED
    nu = scenario.n_modes + scenario.n_modes_out
    rng = np.random.default_rng(5)
    # csid_jax's layout: [delta, q, eta, ddelta, omega, deta], [delta, q, ddelta, omega] of
    # the reference, [Q, R, S].
    y0 = np.asarray(cj.initial_state(scenario))
    cut = np.cumsum([3, 4, nu, 3, 3, nu, 3, 4, 3, 3])
    delta, q, eta, ddelta, omega, deta, d_ref, q_ref, dd_ref, w_ref, costs = np.split(y0, cut)

    def turned(q0, size):
        dq = np.concatenate([[1.0], size * rng.normal(size=3)])
        w, v = q0[0], q0[1:]
        u, x = dq[0], dq[1:]
        out = np.concatenate([[w * u - v @ x], w * x + u * v + np.cross(v, x)])
        return out / np.linalg.norm(out)

    delta, ddelta = delta + rng.normal(size=3) * 0.3, ddelta + rng.normal(size=3) * 1e-3
    d_ref, dd_ref = d_ref + rng.normal(size=3) * 0.3, dd_ref + rng.normal(size=3) * 1e-3
    q, q_ref = turned(q, 0.02), turned(q_ref, 0.01)
    omega, w_ref = omega + rng.normal(size=3) * 1e-2, w_ref + rng.normal(size=3) * 1e-2
    eta, deta = rng.normal(size=nu) * 1e-2, rng.normal(size=nu) * 1e-2
    y = np.concatenate([delta, q, eta, ddelta, omega, deta, d_ref, q_ref, dd_ref, w_ref, costs])

    t = 7.0  # in the first half of the slew: T_rb = a I* k + (a t)^2 k x I* k
    r_c, v_c, a_c = _circular_orbit(scenario.mu, scenario.orbit_radius, t)
    state = np.concatenate(
        [
            r_c + delta,
            q,
            eta,
            v_c + ddelta,
            omega,
            deta,
            r_c + d_ref,
            q_ref,
            v_c + dd_ref,
            w_ref,
            costs,
        ]
    )
    a = 4 * scenario.slew_angle / scenario.slew_time**2
    half = 0.5 * scenario.slew_time
    tau = t / half
    beam = np.asarray(peer.beam_parameters(gamma[:10])).ravel()
    par = np.concatenate([beam, gamma[10:], [a, 0.0, a * half, half]])
    out = peer.diagnostics(z=state / peer.scales, p=par, tau=tau)
    ours, (phi, rate_error), (torque, t_rb, force) = _csid_at(gamma, scenario, t, y)
    ours = np.asarray(ours)
    rates = np.asarray(out["rates"]).ravel()
    n = 13 + 2 * nu
    theirs = rates.copy()
    theirs[0:3] -= v_c  # d(r - r_c)/dt
    theirs[7 + nu : 10 + nu] -= a_c  # d2(r - r_c)/dt2
    theirs[n : n + 3] -= v_c
    theirs[n + 7 : n + 10] -= a_c
    blocks = {
        "ddelta": slice(0, 3),
        "dq": slice(3, 7),
        "deta": slice(7, 7 + nu),
        "d2delta": slice(7 + nu, 10 + nu),
        "domega": slice(10 + nu, 13 + nu),
        "d2eta": slice(13 + nu, n),
        "reference ddelta": slice(n, n + 3),
        "reference dq": slice(n + 3, n + 7),
        "reference d2delta": slice(n + 7, n + 10),
        "reference domega": slice(n + 10, n + 13),
        "integrands": slice(n + 13, n + 16),
    }
    # The hub's rates relative to the circular orbit lose ~1e-16 of the inertial v and a
    # to the subtraction above: a floor of 1e-15 of those.
    floor = {
        "ddelta": np.linalg.norm(v_c),
        "reference ddelta": np.linalg.norm(v_c),
        "d2delta": np.linalg.norm(a_c),
        "reference d2delta": np.linalg.norm(a_c),
    }
    for name, part in blocks.items():
        bound = 1e-9 * np.max(np.abs(ours[part])) + 1e-15 * floor.get(name, 0.0)
        assert np.max(np.abs(theirs[part] - ours[part])) <= bound, name
    for name, value in {
        "phi": phi,
        "rate_error": rate_error,
        "T": torque,
        "T_rb": t_rb,
        "F": force,
    }.items():
        peer_value = np.asarray(out[name]).ravel()
        assert np.max(np.abs(peer_value - np.asarray(value))) <= 1e-10 * np.max(
            np.abs(np.asarray(value))
        ), name


@pytest.fixture(scope="module")
def three_axis_peer(peers):
    return peers.build(CasadiSpatialPeer, spatial_numbers(**THREE_AXIS, **PEER_TOL))


@pytest.mark.slow
def test_three_axis_slew_j_and_adjoint_gradient_agree(three_axis_peer):
    """A 3-axis slew from a rolled and pitched attitude, the tailored design: J to 1e-6
    and the CVODES adjoint gradient to 1e-5 of its norm (measured 3e-9 and ~3e-8)."""
    scenario = cj.SpatialScenario(**THREE_AXIS, **CSID_TOL)
    ours = float(J(TAILORED, scenario))
    j, g = three_axis_peer.value_and_grad(TAILORED)
    assert abs(float(j) - ours) <= 1e-6 * abs(ours), (float(j), ours)
    assert _rel(np.asarray(g).ravel(), np.asarray(grad_J(TAILORED, scenario))) <= 1e-5


@pytest.mark.slow
def test_planar_motion_gives_the_planar_peers_j(peers):
    """The default SpatialScenario (a slew about a3, no roll or pitch) is the planar
    motion: the 3-D peer's J is the planar CasADi peer's (measured 4e-12) and csid_jax's
    3-D J; the out-of-plane states stay exactly at rest."""
    numbers = spatial_numbers(**PEER_TOL)
    peer = peers.build(CasadiSpatialPeer, numbers)
    j3 = float(peer.cost(TAILORED))
    planar_peer = peers.build(CasadiPeer, parameters.numbers(**PEER_TOL))
    planar = float(planar_peer.cost(TAILORED))
    assert abs(j3 - planar) <= 1e-8 * planar, (j3, planar)
    ours = float(J(TAILORED, cj.SpatialScenario(**CSID_TOL)))
    assert abs(j3 - ours) <= 1e-6 * ours, (j3, ours)
    final = np.asarray(peer.final_state(TAILORED)).ravel()
    nv, nw = numbers["n_modes"], numbers["n_modes_out"]
    nu = nv + nw
    out_of_plane = np.r_[
        2, 4, 5, 7 + nv : 7 + nu, 7 + nu + 2, 10 + nu, 11 + nu, 13 + nu + nv : 13 + 2 * nu
    ]
    assert np.all(final[out_of_plane] == 0.0)
