"""`csid_jax.linearize` on the paper's planar spacecraft (the closed forms and refusals in the
development loop, the gradients beside): the rigid attitude loop against
its closed form, the least damping ratio's gradient against central differences, and the
refusals. (The Jacobian against central differences, on every model, and the third
model's exact PD loop: tests/test_protocol.py.)"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

from .helpers import central_difference

GAMMA = cj.initial_design("uniform")


@pytest.mark.loop
def test_a_stiff_beam_leaves_the_rigid_pd_loop_of_the_whole_spacecraft():
    # No gravity (mu = 0) and a beam 10^4 times stiffer: the attitude loop is the rigid
    # body's, I s^2 + G2 s + G1 = 0 with I the undeformed spacecraft's inertia about its
    # mass centre (the hub's centre moves freely). A uniform beam of rho A on [r, r + L]:
    # I = J + rho A ((r + L)^3 - r^3) / 3 - (rho A ((r + L)^2 - r^2) / 2)^2 / (m_h + rho A L).
    # The beam's modes, now near 140 rad/s, shift the pair by about (0.05 / 140)^2.
    s = cj.Scenario(mu=0.0, youngs_modulus=7e14)
    r, length, rho_a = s.hub_radius, s.beam_length, s.density * s.area_ref
    first = rho_a * ((r + length) ** 2 - r**2) / 2
    inertia = (
        s.hub_inertia
        + rho_a * ((r + length) ** 3 - r**3) / 3
        - first**2 / (s.hub_mass + rho_a * length)
    )
    g1, g2 = float(GAMMA[10]), float(GAMMA[11])
    lin = cj.linearize(GAMMA, s, "initial")
    labels = np.array(lin.labels())
    attitude = np.asarray(lin.eigenvalues)[labels == "rigid: attitude"]
    np.testing.assert_allclose(
        np.sort_complex(attitude), np.sort_complex(np.roots([inertia, g2, g1])), rtol=1e-5
    )
    assert (labels == "flexible: in-plane 1").sum() == 2
    # Without gravity nothing holds the hub's centre: the orbit's states drift freely.
    orbit = np.asarray(lin.eigenvalues)[labels == "rigid: orbit"]
    assert orbit.size == 4 and np.max(np.abs(orbit)) < 1e-9


def test_the_least_damping_ratio_has_the_gradient_of_central_differences():
    # The paper's spacecraft at rest before the slew: its least damped mode above
    # 0.01 rad/s is the second bending mode (zeta 0.012 at 4.2 rad/s), well apart from
    # the others (0.02, 0.23, 0.24), so the ratio is smooth in the design.
    s = cj.Scenario()

    def least(gamma):
        return cj.linearize(gamma, s, "initial").least_damping_ratio(above=0.01)

    value, gradient = jax.jit(jax.value_and_grad(least))(GAMMA)
    assert 0.005 < float(value) < 0.02
    least_jit = jax.jit(least)
    for i in (0, 4, 9, 10, 11, 12, 13):
        fd = central_difference(lambda g: float(least_jit(g)), GAMMA, i)
        np.testing.assert_allclose(float(gradient[i]), fd, rtol=1e-5, atol=1e-10)
    # The tip rate gain damps that mode: a larger G4, a larger ratio.
    assert float(gradient[13]) > 0


def test_the_attitude_loops_phase_margin_has_the_gradient_of_central_differences():
    # The paper's spacecraft before the slew, broken at the hub torque: one crossover of
    # |L| = 1 near the rigid loop's 0.05 rad/s, away from the beam's resonances.
    s = cj.Scenario()

    def phase_margin(gamma):
        return cj.linearize(gamma, s, "initial").margins().phase_margin[0]

    value, gradient = jax.jit(jax.value_and_grad(phase_margin))(GAMMA)
    assert 10.0 < float(value) < 60.0
    margin_jit = jax.jit(phase_margin)
    for i in (0, 9, 10, 11, 13):
        fd = central_difference(lambda g: float(margin_jit(g)), GAMMA, i)
        np.testing.assert_allclose(float(gradient[i]), fd, rtol=1e-5, atol=1e-8)
    # More rate gain, more phase margin (the PD zero moves down past the crossover).
    assert float(gradient[11]) > 0


@pytest.mark.loop
def test_linearize_refuses_a_time_it_cannot_take_and_says_when_the_solve_failed():
    s = cj.Scenario(t_final=40.0, slew_time=30.0)
    for at in ("middle", -1.0, 41.0, True, [1.0]):
        with pytest.raises(ValueError, match="linearize: at"):
            cj.linearize(GAMMA, s, at)
    starved = cj.Scenario(t_final=40.0, slew_time=30.0, max_steps=2)
    with pytest.raises(Exception, match="step limit"):
        cj.linearize(GAMMA, starved)
    lin = cj.linearize(GAMMA, starved, throw=False)
    assert not bool(lin.succeeded)
    assert "the solve to this time FAILED" in lin.summary()
    with pytest.raises(ValueError, match="the solve to that time failed"):
        lin.labels()
    # At the initial state nothing is solved: it stands.
    assert bool(cj.linearize(GAMMA, starved, "initial").succeeded)


def test_the_linearization_at_the_slews_end_vmaps_over_designs():
    # At t = t_m, after a solve: the same modes as before the slew to a few per cent (the
    # beam still vibrates, and the geometric stiffening follows the spin), and a larger
    # tip rate gain G4 damps the least damped (second bending) mode more.
    s = cj.Scenario(t_final=40.0, slew_time=30.0)
    designs = jnp.stack([GAMMA, GAMMA.at[13].mul(2.0)])
    ratios = jax.vmap(lambda g: cj.linearize(g, s).least_damping_ratio(0.01))(designs)
    assert ratios.shape == (2,) and float(ratios[1]) > float(ratios[0])
    before = float(cj.linearize(GAMMA, s, "initial").least_damping_ratio(0.01))
    np.testing.assert_allclose(float(ratios[0]), before, rtol=0.05)


def _cubic_loop(k):
    """G(s) = 1 / (s + 1)^3 (controllable canonical form) under u = -k y: (A, B, K)."""
    a_open = jnp.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -3.0, -3.0]])
    b = jnp.array([[0.0], [0.0], [1.0]])
    feedback = -k * jnp.array([[1.0, 0.0, 0.0]])
    return a_open + b @ feedback, b, feedback


@pytest.mark.loop
def test_the_margins_of_k_over_s_plus_one_cubed_are_the_textbook_ones():
    # L = k / (s + 1)^3: the phase is -180 deg at w = sqrt(3), where |L| = k / 8, so the
    # gain margin is 8 / k; |L| = 1 at w_c = sqrt(k^(2/3) - 1), the phase margin
    # 180 - 3 atan(w_c) deg (Ogata, Modern Control Engineering, 5th ed., sec. 7-6).
    k = 4.0
    margins = cj.loop_margins(*_cubic_loop(k))
    w_c = np.sqrt(k ** (2 / 3) - 1)
    np.testing.assert_allclose(float(margins.gain_margin[0]), 8 / k, rtol=1e-10)
    np.testing.assert_allclose(float(margins.phase_crossover[0]), np.sqrt(3), rtol=1e-10)
    np.testing.assert_allclose(float(margins.gain_crossover[0]), w_c, rtol=1e-10)
    np.testing.assert_allclose(
        float(margins.phase_margin[0]), 180 - 3 * np.degrees(np.arctan(w_c)), rtol=1e-10
    )
    # Differentiable: d PM / dk = -3 (180 / pi) w_c' / (1 + w_c^2), w_c' = k^(-1/3) / (3 w_c);
    # the gain margin's d(8 / k)/dk = -8 / k^2.
    d_pm = jax.grad(lambda k: cj.loop_margins(*_cubic_loop(k)).phase_margin[0])(k)
    d_gm = jax.grad(lambda k: cj.loop_margins(*_cubic_loop(k)).gain_margin[0])(k)
    w_c_prime = k ** (-1 / 3) / (3 * w_c)
    np.testing.assert_allclose(float(d_pm), -3 * np.degrees(w_c_prime) / (1 + w_c**2), rtol=1e-8)
    np.testing.assert_allclose(float(d_gm), -8 / k**2, rtol=1e-8)
    assert float(margins.lower_gain_margin[0]) == 0.0  # the gain may shrink to nothing
    # A gain past 8 destabilises it: no upward margin, the gain must shrink to 8 / k, and
    # the phase margin is negative.
    unstable = cj.loop_margins(*_cubic_loop(10.0))
    assert np.isinf(float(unstable.gain_margin[0]))
    np.testing.assert_allclose(float(unstable.lower_gain_margin[0]), 0.8, rtol=1e-10)
    w_c = np.sqrt(10.0 ** (2 / 3) - 1)  # arg L = -3 atan(w_c) = -187 deg: 7 deg past -1
    np.testing.assert_allclose(
        float(unstable.phase_margin[0]), 180 - 3 * np.degrees(np.arctan(w_c)), rtol=1e-10
    )


def _rigid_and_mode(kp, kd, omega, zeta):
    """u = -(kp + kd s) q: a rigid body x'' = u driving, through a mode of frequency
    `omega` (rad/s) and damping `zeta`, the output q it reads (non-collocated), as
    (A_open + B K, B, K) of `cj.loop_margins`, and L(s) in closed form."""
    a_open = jnp.array(
        [[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 1], [omega**2, 0, -(omega**2), -2 * zeta * omega]]
    )
    b = jnp.array([[0.0], [1.0], [0.0], [0.0]])
    feedback = -jnp.array([[0.0, 0.0, kp, kd]])

    def loop(s):
        return (kp + kd * s) * omega**2 / (s**2 * (s**2 + 2 * zeta * omega * s + omega**2))

    return (a_open + b @ feedback, b, feedback), loop


@pytest.mark.loop
def test_the_phase_margin_is_the_least_turn_to_minus_one_over_every_crossover():
    """A rigid PD loop that reads through a light mode: |L| crosses 1 three times, at the
    second with arg L = +172 deg (a phase lag of 368 deg, past a whole turn). The margin is
    the least phase change, lag or lead, that puts L on -1: there 7.6 deg of lead, less
    than the 8.6 deg of lag at the first crossover; a wrapped 180 + arg L would call this
    stable loop (poles in the left half-plane, numpy) unstable at -7.6 deg. Reference: the
    closed-form L(j w), its crossovers by brentq (1e-10)."""
    import scipy.optimize

    system, loop = _rigid_and_mode(kp=0.3, kd=0.1, omega=1.5, zeta=0.05)
    assert np.max(np.linalg.eigvals(np.asarray(system[0])).real) < 0
    w = np.logspace(-3, 3, 20001)
    log_gain = np.log(np.abs(loop(1j * w)))
    brackets = np.nonzero(np.sign(log_gain[:-1]) != np.sign(log_gain[1:]))[0]
    crossovers = [
        scipy.optimize.brentq(lambda x: np.log(np.abs(loop(1j * x))), w[i], w[i + 1], xtol=1e-14)
        for i in brackets
    ]
    phases = np.degrees(np.angle([loop(1j * x) for x in crossovers]))
    assert len(crossovers) == 3 and phases[1] > 170  # the case this test is for
    turns = np.minimum(np.abs(180 + phases), np.abs(180 - phases))
    margins = cj.loop_margins(*system)
    np.testing.assert_allclose(float(margins.phase_margin[0]), np.min(turns), rtol=1e-8)
    np.testing.assert_allclose(
        float(margins.gain_crossover[0]), crossovers[np.argmin(turns)], rtol=1e-8
    )


def test_a_margin_floor_adds_its_shortfalls_to_j_on_the_papers_spacecraft():
    # Below both floors at the uniform start: the second and third bending modes
    # (zeta 0.012, 0.020 < 0.05; the first, 0.23, and the rigid loop, 0.24, above) and the
    # phase margin (27.7 deg < 30 deg). J + w/2 |r|^2 and its gradient, against the
    # linearization's own numbers and central differences.
    s = cj.Scenario(t_final=40.0, slew_time=30.0)
    floor = cj.MarginFloor(s, min_damping=0.05, min_phase_margin=30.0, above=0.01, weight=100.0)
    z = s.design.to_scaled(GAMMA)
    lin = cj.linearize(GAMMA, s, "initial")
    zeta = np.asarray(lin.damping_ratios)[np.asarray(lin.frequencies) > 0.01]
    margin = float(lin.margins().phase_margin[0])
    expected = np.concatenate([np.maximum(0.0, 0.05 - zeta), [(30.0 - margin) / 30.0]])
    r = np.asarray(floor.shortfalls(z))
    np.testing.assert_allclose(np.sort(r[r > 0]), np.sort(expected[expected > 0]), rtol=1e-10)
    assert (r > 0).sum() == 5  # two complex pairs and the phase margin
    j = float(cj.performance_index(GAMMA, s))
    np.testing.assert_allclose(float(floor.value(z)), j + 50.0 * float(r @ r), rtol=1e-10)
    f, g = floor.value_and_grad(z)
    value = jax.jit(lambda x: floor._penalty(x)[0])
    _, penalty_gradient, _ = floor._penalty(z)
    for i in (0, 9, 11, 13):
        fd = central_difference(lambda x: float(value(x)), jnp.asarray(z), i)
        np.testing.assert_allclose(float(penalty_gradient[i]), fd, rtol=1e-5, atol=1e-9)
    _, g_j = jax.value_and_grad(lambda x: cj.performance_index(s.design.from_scaled(x), s))(z)
    np.testing.assert_allclose(
        np.asarray(g), np.asarray(g_j) + np.asarray(penalty_gradient), rtol=1e-7, atol=1e-10
    )
