"""The CasADi peer of a hub with several appendages (benchmarks/peers/casadi_appendages.py)
agrees with csid_jax's AppendageScenario. The peer is written independently of csid_jax's
appendage and 3-D code: every mass point of every appendage placed in inertial Cartesian
coordinates (hub position r, quaternion q, modal coordinates), Kane's equations from
CasADi's symbolic derivatives of those positions (no modal integrals, no per-appendage
speed transforms), the exact inverse-square tidal field at every point, CVODES with
adjoint sensitivities for the gradient; only the scenario's numbers are shared.

Tolerances: the state rates, attitude errors and controls at one state to 1e-10 of each
block's size (the two formulations round differently; measured <= 1e-13), the hub's
rates relative to the circular orbit with a floor of 1e-14 of the orbit's speed and
acceleration (the peer integrates the inertial r and v, and loses <= 5e-16 of them to
the subtraction). J to 1e-6 and dJ/dgamma to 1e-5 of its norm, the issue's bounds, with
csid_jax at rtol = atol = 1e-10 and the peer's CVODES (Adams) at 1e-11, which converge
both far below them (measured 6e-13 in J and 1.2e-11 in the gradient)."""

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

from .helpers import SMALL_3D

pytest.importorskip("casadi")
from benchmarks.peers.casadi_appendages import (  # noqa: E402
    CasadiAppendagePeer,
    appendage_frame,
    appendage_numbers_of,
)

CSID_TOL = dict(rtol=1e-10, atol=1e-10)
PEER_TOL = dict(rtol=1e-11, atol=1e-11)
# The appendage tests' small spacecraft (tests/helpers.py), from a rolled, pitched attitude.
SMALL = SMALL_3D | dict(roll0=0.05, pitch0=-0.03)
GAINS = (1.5, 15.0, 2.0, 3.0)


def _wing(**changes):
    """A 12 m aluminium wing roughly along a2, its root off the a2 axis, bent at t = 0."""
    values = dict(mount=(0.0, 1.0, 0.1), axis=(0.1, 1.0, 0.0), beam_length=12.0)
    values |= dict(eta0=(0.02, 0.0, 0.01, 0.0), eta_rate0=(0.0, 0.01, 0.0, -0.005))
    return cj.Appendage("wing", **values | changes)


def _boom(**changes):
    """An 8 m boom of another material and 2 sections, tilted out of every hub plane
    from a root off its own axis (r_i . a_i = 0.93 m, |r_i| = 1.04 m), first bending
    direction a1 made normal to its axis."""
    values = dict(mount=(0.6, -0.6, 0.6), axis=(0.5, -0.3, 1.0), bending=(1.0, 0.0, 0.0))
    values |= dict(beam_length=8.0, density=1600.0, youngs_modulus=120e9, n_sections=2)
    return cj.Appendage("boom", **values | changes)


def two_appendages(**changes):
    """The wing and the boom, both with tip actuators (arms l_i = 13.00 and 9.04 m)."""
    return cj.AppendageScenario((_wing(), _boom()), **SMALL | changes)


def three_appendages(**changes):
    """The wing, the boom without a tip actuator, and a mirrored wing sharing the wing's
    areas, with 3 first-family modes and 1 of the second; the design's own reference
    inertia. (An appendage keeps at least one mode of each family: csid_jax refuses
    n_modes_out = 0, as the one-beam 3-D model does.)"""
    mirrored = cj.Appendage(
        "wing-",
        mount=(0.0, -1.0, -0.1),
        axis=(0.1, -1.0, 0.0),
        beam_length=12.0,
        areas="wing",
        n_modes=3,
        n_modes_out=1,
        eta_rate0=(0.0, 0.01, 0.0, 0.002),
    )
    appendages = (_wing(), _boom(tip_actuator=False), mirrored)
    return cj.AppendageScenario(appendages, **SMALL | dict(reference="design") | changes)


def _design(scenario):
    layout = scenario.design
    areas = np.resize([1.2, 1.0, 0.8, 0.9, 1.1], layout.n_sections)
    return np.asarray(layout.join(jnp.asarray(areas), jnp.asarray(GAINS)))


def _rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / np.linalg.norm(np.asarray(b)))


def _actuated_levers(peer):
    """The lever arm of each actuated beam of `peer` (run in the peer's process)."""
    return [b.lever for b in peer.beams if b.actuated]


def test_the_peer_reads_the_scenarios_appendages_and_design(peers):
    """The bridge's numbers: each appendage's frame, beam (its own or the scenario's),
    area set and actuator; the peer's design layout, structural mass and initial state
    are csid_jax's."""
    scenario = three_appendages()
    p = appendage_numbers_of(scenario)
    wing, boom, mirrored = p["appendages"]
    np.testing.assert_allclose(
        appendage_frame(boom["axis"], boom["bending"]),
        np.asarray(scenario.appendages[1].frame()),
        rtol=0,
        atol=1e-15,
    )
    assert (boom["density"], boom["n_sections"], wing["density"]) == (1600.0, 2, 2800.0)
    assert (mirrored["areas"], mirrored["n_modes_out"], boom["tip_actuator"]) == ("wing", 1, False)
    assert p["reference"] == "design" and p["mu"] > 0
    peer = peers.build(CasadiAppendagePeer, p)
    gamma = _design(scenario)
    assert peer.n_design == scenario.design.size == 3 + 2 + 4
    assert peer.n_modes == 4 + 4 + 4
    np.testing.assert_allclose(
        float(peer.structural_mass(gamma)), float(cj.beam_mass(gamma[:5], scenario)), rtol=1e-14
    )
    levers = peer.apply(_actuated_levers)
    np.testing.assert_allclose(np.repeat(levers, 2), np.asarray(scenario.lever_arm), rtol=1e-15)
    y0 = np.asarray(cj.initial_state(scenario))
    z0 = peer.initial_state() * peer.scales
    nu = peer.n_modes
    # The hub's inertial position and velocity are csid_jax's circular orbit plus delta = 0.
    same = np.r_[3 : 7 + nu, 10 + nu : 13 + 2 * nu]
    np.testing.assert_allclose(z0[same], y0[same], rtol=0, atol=1e-14)


@eqx.filter_jit
def _csid_at(gamma, scenario, t, y):
    """csid_jax's state rates, `(phi, rate error)` and `(T, T_rb, F)` at (t, y)."""
    field = cj.closed_loop(gamma, scenario)
    return field(t, y, None), field.errors(t, y), field.controls(t, y)


def _circular_orbit(mu, radius, t):
    n = math.sqrt(mu / radius**3)
    c, s = math.cos(n * t), math.sin(n * t)
    return (
        radius * np.array([c, s, 0.0]),
        radius * n * np.array([-s, c, 0.0]),
        -(n**2) * radius * np.array([c, s, 0.0]),
    )


def _turned(q0, rotation):
    """q0 * (1, rotation), normalised."""
    w, v = q0[0], q0[1:]
    out = np.concatenate([[w - v @ rotation], w * rotation + v + np.cross(v, rotation)])
    return out / np.linalg.norm(out)


@pytest.mark.parametrize("build", [two_appendages, three_appendages])
def test_state_rates_errors_and_controls_agree_at_one_state(build, peers):
    """At a state off the equilibrium (every appendage bent and moving in both planes,
    attitude and rates off the reference's, both hubs off the circular orbit), in each
    piece of the slew (accelerating, braking, coasting): the peer's state rates, attitude
    errors, torques, tip forces and integrands are csid_jax's vector field's."""
    scenario = build()
    peer = peers.build(CasadiAppendagePeer, appendage_numbers_of(scenario))
    gamma = _design(scenario)
    nu = peer.n_modes
    rng = np.random.default_rng(7)
    cut = np.cumsum([3, 4, nu, 3, 3, nu, 3, 4, 3, 3])
    parts = np.split(np.asarray(cj.initial_state(scenario)), cut)
    delta, q, _, ddelta, omega, _, d_ref, q_ref, dd_ref, w_ref, costs = parts
    delta, d_ref = delta + 0.3 * rng.normal(size=3), d_ref + 0.3 * rng.normal(size=3)
    ddelta, dd_ref = ddelta + 1e-3 * rng.normal(size=3), dd_ref + 1e-3 * rng.normal(size=3)
    q, q_ref = _turned(q, 0.02 * rng.normal(size=3)), _turned(q_ref, 0.01 * rng.normal(size=3))
    omega, w_ref = omega + 1e-2 * rng.normal(size=3), w_ref + 1e-2 * rng.normal(size=3)
    eta, deta = 1e-2 * rng.normal(size=nu), 1e-2 * rng.normal(size=nu)
    y = np.concatenate([delta, q, eta, ddelta, omega, deta, d_ref, q_ref, dd_ref, w_ref, costs])

    a = 4 * float(scenario.slew_angle) / float(scenario.slew_time) ** 2
    half = 0.5 * float(scenario.slew_time)
    coast = float(scenario.t_final) - 2 * half
    # (t, the peer's piece [alpha, rate at its start, change, duration], tau in the piece)
    pieces = [
        (2.0, [a, 0.0, a * half, half], 2.0 / half),
        (4.5, [-a, a * half, -a * half, half], (4.5 - half) / half),
        (7.0, [0.0, 0.0, 0.0, coast], (7.0 - 2 * half) / coast),
    ]
    beam = np.asarray(peer.beam_parameters(gamma)).ravel()
    n = 13 + 2 * nu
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
    mu, radius = float(scenario.mu), float(scenario.orbit_radius)
    for t, piece, tau in pieces:
        r_c, v_c, a_c = _circular_orbit(mu, radius, t)
        inertial = np.concatenate(
            [r_c + delta, q, eta, v_c + ddelta, omega, deta]
            + [r_c + d_ref, q_ref, v_c + dd_ref, w_ref, costs]
        )
        par = np.concatenate([beam, GAINS, piece])
        out = peer.diagnostics(z=inertial / peer.scales, p=par, tau=tau)
        ours, (phi, rate_error), (torque, t_rb, force) = _csid_at(gamma, scenario, t, y)
        ours = np.asarray(ours)
        theirs = np.asarray(out["rates"]).ravel().copy()
        # The peer's inertial r and v, relative to the circular orbit.
        theirs[blocks["ddelta"]] -= v_c
        theirs[blocks["d2delta"]] -= a_c
        theirs[blocks["reference ddelta"]] -= v_c
        theirs[blocks["reference d2delta"]] -= a_c
        floor = {"ddelta": v_c, "reference ddelta": v_c, "d2delta": a_c, "reference d2delta": a_c}
        for name, part in blocks.items():
            size = np.linalg.norm(floor[name]) if name in floor else 0.0
            bound = 1e-10 * np.max(np.abs(ours[part])) + 1e-14 * size
            error = np.max(np.abs(theirs[part] - ours[part]))
            assert error <= bound, (t, name, error, bound)
        for name, value in {
            "phi": phi,
            "rate_error": rate_error,
            "T": torque,
            "T_rb": t_rb,
            "F": force,
        }.items():
            value = np.asarray(value)
            error = np.max(np.abs(np.asarray(out[name]).ravel() - value))
            assert error <= 1e-10 * np.max(np.abs(value)), (t, name, error)


@pytest.fixture(scope="module")
def j_and_gradient(peers):
    """`(csid_jax's (J, dJ/dgamma), the peer's)` of the two appendages' slew (the issue's
    check; the three appendages' J and gradient agreed as closely, 1.6e-13 and 2.5e-11,
    and are left to their state-rate check to keep CI's time)."""
    build = two_appendages
    scenario = build(**CSID_TOL)
    gamma = _design(scenario)
    value_and_grad = eqx.filter_jit(jax.value_and_grad(cj.performance_index))
    j, g = value_and_grad(jnp.asarray(gamma), scenario)
    peer = peers.build(CasadiAppendagePeer, appendage_numbers_of(build(**PEER_TOL)))
    pj, pg = peer.value_and_grad(gamma)
    return (float(j), np.asarray(g)), (float(pj), np.asarray(pg).ravel())


@pytest.mark.slow
def test_slew_j_agrees(j_and_gradient):
    """J over the 8 s slew, to 1e-6 (measured 6e-13 with two appendages, 2e-13 with
    three)."""
    (ours, _), (theirs, _) = j_and_gradient
    assert abs(theirs - ours) <= 1e-6 * abs(ours), (theirs, ours)


@pytest.mark.slow
def test_slew_adjoint_gradient_agrees(j_and_gradient):
    """dJ/dgamma (every area set and the four gains): the peer's CVODES adjoint against
    csid_jax's reverse mode, to 1e-5 of its norm (the issue's bound; measured 1.2e-11 and
    2.5e-11), and each entry to 1e-6 of itself (measured <= 1.1e-10), so the small
    entries (the gains', 1e-3 of the norm) are checked too. With three appendages one
    area set is shared by two wings and the reference inertia is the design's, so the
    gradient also runs through both wings' modes and through I*(xi)."""
    (_, ours), (_, theirs) = j_and_gradient
    assert _rel(theirs, ours) <= 1e-5, (theirs, ours)
    np.testing.assert_allclose(theirs, ours, rtol=1e-6, atol=0)
