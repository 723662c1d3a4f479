"""The 3-D model (csid_jax._spatial._dynamics, csid_jax._spatial._closed_loop) against published
references: the rotating cantilever's frequencies, the spin-up of a cantilever on a moving
base, and the libration of the rigid spacecraft in a circular orbit.

Sources:

- Wright, Smith, Thompson and Lee (1982), "Vibration modes of centrifugally stiffened
  beams", J. Appl. Mech. 49, 197-202, and Hodges and Rutkowski (1981), "Free-vibration
  analysis of rotating beams by a variable-order finite-element method", AIAA J. 19,
  1459-1466: the flapwise frequencies of the uniform cantilever spinning about its root
  (zero hub radius); the lagwise ones follow as omega_lag^2 = omega_flap^2 - lambda^2.
- Kane, Ryan and Banerjee (1987), "Dynamics of a cantilever beam attached to a moving
  base", J. Guidance 10(2), 139-151: the spin-up manoeuvre, bounded with the geometric
  stiffening, divergent without it. The stiffened response is checked against an
  independent Ritz solution of the linear rotating-beam equation (analytic cantilever
  modes, scipy's DOP853), since the figure gives no table.
- Hughes, Spacecraft Attitude Dynamics (Wiley 1986; Dover 2004), ch. 9: the linear pitch
  and the coupled roll-yaw libration frequencies of a rigid body in a circular orbit, and
  the pitch pendulum (its period from the complete elliptic integral K).
"""

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.optimize
import scipy.special
from scipy.integrate import solve_ivp

import csid_jax as cj
from csid_jax._scenario._scenario import PAPER_GAINS
from csid_jax._spatial._closed_loop import (
    circular_orbit,
    orbital_frame,
    rigid_inertia_tensor,
    spatial_closed_loop,
    spatial_initial_state,
    spatial_spacecraft,
)
from csid_jax._spatial._rotation import rotation_matrix

# A hub this heavy holds a prescribed spin: the beam's reaction changes its rate by ~1e-8.
HUGE = 1e12


def huge_hub(big=HUGE):
    return dict(hub_mass=big, hub_inertia=big, hub_inertia_1=big, hub_inertia_2=big, hub_radius=0.0)


# --------------------------------------------------------------------------------------
# 1. Rotating cantilever (Wright et al. 1982; Hodges and Rutkowski 1981)
# --------------------------------------------------------------------------------------

# Nondimensional flapwise frequencies omega / sqrt(EI / (rho A L^4)) at lambda = 0..12.
LAMBDA = np.arange(13)
FLAP_1 = np.array(
    [
        3.5160,
        3.6816,
        4.1373,
        4.7973,
        5.5850,
        6.4495,
        7.3604,
        8.2996,
        9.2568,
        10.2257,
        11.2023,
        12.1843,
        13.1702,
    ]
)
FLAP_2 = np.array(
    [
        22.0345,
        22.1810,
        22.6149,
        23.3203,
        24.2733,
        25.4461,
        26.8091,
        28.3341,
        29.9954,
        31.7705,
        33.6404,
        35.5890,
        37.6031,
    ]
)
# Modes per bending plane: 4 leaves the first lagwise mode 0.30 % off at lambda = 10,
# 6 gives 0.06 %, 8 gives 0.02 % (0.03 % at lambda = 12); 20 or 40 elements agree to 1e-6.
ROTATING_MODES = 8
ROTATING_ELEMENTS_PER_SECTION = 4


def rotating_beam_matrices(geometric_stiffening):
    """`f(Omega) -> (A, B)`: d(d2eta/dt2)/d(eta) and d(d2eta/dt2)/d(eta_dot) at eta =
    eta_dot = 0 of the unit beam (L = rho A = EI = 1, so frequencies are nondimensional
    and Omega = lambda) spinning at Omega about a3 through its root."""
    s = cj.SpatialScenario(
        mu=0.0,
        orbit_radius=1.0,
        **huge_hub(),
        beam_length=1.0,
        area_ref=1.0,
        density=1.0,
        youngs_modulus=1.0,
        inertia_ref=1.0,
        n_modes=ROTATING_MODES,
        n_modes_out=ROTATING_MODES,
        elements_per_section=ROTATING_ELEMENTS_PER_SECTION,
        geometric_stiffening=geometric_stiffening,
    )
    sc = spatial_spacecraft(jnp.ones(s.n_sections), s)
    zero = jnp.zeros(2 * ROTATING_MODES)
    r_body = jnp.array([0.0, 0.0, 1.0])  # mu = 0: only keeps the beam points off the Earth's centre

    @jax.jit
    def matrices(spin):
        omega = jnp.stack([0.0, 0.0, spin])

        def eta_ddot(eta, eta_dot):
            return sc.accelerations(r_body, omega, eta, eta_dot, jnp.zeros(3), jnp.zeros(2))[2]

        return jax.jacfwd(eta_ddot, 0)(zero, zero), jax.jacfwd(eta_ddot, 1)(zero, zero)

    return matrices


def rotating_frequencies(matrices, spin):
    """`(lag, flap, system)`: the in-plane (lagwise) and out-of-plane (flapwise)
    frequencies, ascending (NaN where unstable), and the magnitudes of the first-order
    system's eigenvalues; asserts the structure that lets them be read off -A."""
    a, b = (np.asarray(m) for m in matrices(spin))
    n = ROTATING_MODES
    scale = np.abs(a).max()
    assert np.abs(b).max() <= 1e-10 * scale, (
        "the eta_dot coupling must vanish at eta = 0 for a spin about a3"
    )
    assert np.abs(a[:n, n:]).max() <= 1e-10 * scale and np.abs(a[n:, :n]).max() <= 1e-10 * scale
    nu = 2 * n
    system = np.block([[np.zeros((nu, nu)), np.eye(nu)], [a, b]])
    magnitudes = np.sort(np.abs(np.linalg.eigvals(system)))

    def freqs(block):
        w2 = np.sort(np.linalg.eigvals(-block).real)
        return np.where(w2 > 0, np.sqrt(np.abs(w2)), np.nan)

    return freqs(a[:n, :n]), freqs(a[n:, n:]), magnitudes


def test_rotating_cantilever_frequencies():
    """First and second flapwise and lagwise frequencies against Wright et al. (1982)
    at every tabulated lambda = 0..12, within 0.1 %; the first-order system's eigenvalue
    magnitudes are the same frequencies (no gyroscopic coupling for a spin normal to the
    beam, checked)."""
    matrices = rotating_beam_matrices(True)
    errors = {"flap 1": [], "flap 2": [], "lag 1": [], "lag 2": []}
    for lam in LAMBDA:
        lag, flap, magnitudes = rotating_frequencies(matrices, float(lam))
        both = np.sort(np.concatenate([lag, flap]))
        np.testing.assert_allclose(magnitudes[::2], both, rtol=1e-9)
        np.testing.assert_allclose(magnitudes[1::2], both, rtol=1e-9)  # the +-i omega pairs
        errors["flap 1"].append(flap[0] / FLAP_1[lam] - 1)
        errors["flap 2"].append(flap[1] / FLAP_2[lam] - 1)
        errors["lag 1"].append(lag[0] / np.sqrt(FLAP_1[lam] ** 2 - lam**2) - 1)
        errors["lag 2"].append(lag[1] / np.sqrt(FLAP_2[lam] ** 2 - lam**2) - 1)
    worst = {k: float(np.max(np.abs(v))) for k, v in errors.items()}
    print("worst relative error per table:", worst)
    for name, err in errors.items():
        assert np.all(np.abs(err) < 1e-3), f"{name}: relative errors {np.round(err, 6)}"


def test_rotating_cantilever_without_stiffening_fails():
    """Without the foreshortening term (geometric_stiffening=False) the flapwise
    frequency stays the nonrotating 3.5160 (within 0.1 %) at every spin, the lagwise one
    softens as omega^2 = 3.516^2 - lambda^2 until it buckles past lambda = 3.516, and
    so the reference check above would fail."""
    matrices = rotating_beam_matrices(False)
    for lam in LAMBDA:
        lag, flap, _ = rotating_frequencies(matrices, float(lam))
        assert abs(flap[0] / FLAP_1[0] - 1) < 1e-3
        if lam >= 1:
            assert abs(flap[0] / FLAP_1[lam] - 1) > 1e-2  # misses the rotating reference
        if lam**2 < FLAP_1[0] ** 2:
            assert abs(lag[0] / np.sqrt(FLAP_1[0] ** 2 - lam**2) - 1) < 1e-3
        else:
            assert np.isnan(lag[0])  # -A has a negative eigenvalue: divergence


# --------------------------------------------------------------------------------------
# 2. Spin-up (Kane, Ryan and Banerjee 1987)
# --------------------------------------------------------------------------------------

KRB = dict(
    length=10.0,
    mass_per_length=1.2,
    rigidity=1.4e4,
    spin=6.0,
    spin_time=15.0,
    hub=1e10,
    t_final=30.0,
)


def krb_rate(t):
    """dOmega/dt of the spin-up profile, rad/s^2."""
    omega_s, t_s = KRB["spin"], KRB["spin_time"]
    return jnp.where(t < t_s, omega_s / t_s * (1 - jnp.cos(2 * jnp.pi * t / t_s)), 0.0)


def krb_spin(t):
    """Omega(t), rad/s: (Omega_s / T_s) (t - T_s / (2 pi) sin(2 pi t / T_s)), then Omega_s."""
    omega_s, t_s = KRB["spin"], KRB["spin_time"]
    t = np.asarray(t)
    return np.where(
        t < t_s, omega_s / t_s * (t - t_s / (2 * np.pi) * np.sin(2 * np.pi * t / t_s)), omega_s
    )


class SpinUp(eqx.Module):
    """(omega, eta, eta_dot) of the spacecraft with mu = 0 under the hub torque
    I_hub dOmega/dt a3 (its translation does not enter the other rates)."""

    sc: cj.SpatialSpacecraft

    def __call__(self, t, y, args):
        nu = self.sc.beam.n_modes
        omega, eta, eta_dot = y[:3], y[3 : 3 + nu], y[3 + nu :]
        torque = jnp.array([0.0, 0.0, 1.0]) * KRB["hub"] * krb_rate(t)
        _, omega_dot, eta_ddot = self.sc.accelerations(
            jnp.array([0.0, 0.0, 1.0]), omega, eta, eta_dot, torque, jnp.zeros(2)
        )
        return jnp.concatenate([omega_dot, eta_dot, eta_ddot])


def krb_spacecraft(geometric_stiffening):
    # rho = 3000 kg/m^3, A = 4e-4 m^2, E = 70 GPa, I = 2e-7 m^4: rho A = 1.2 kg/m, EI = 1.4e4 N m^2.
    s = cj.SpatialScenario(
        mu=0.0,
        orbit_radius=1.0,
        **huge_hub(KRB["hub"]),
        beam_length=KRB["length"],
        area_ref=4e-4,
        density=3000.0,
        youngs_modulus=7e10,
        inertia_ref=2e-7,
        n_modes=4,
        n_modes_out=1,  # n_modes_out=0 is accepted by SpatialScenario but crashes beam_model
        elements_per_section=2,
        geometric_stiffening=geometric_stiffening,
    )
    return spatial_spacecraft(jnp.ones(s.n_sections), s)


def krb_simulate(geometric_stiffening, ts):
    """`(tip v(L) (m), omega_3 (rad/s), result)` at times `ts`."""
    sc = krb_spacecraft(geometric_stiffening)
    nu = sc.beam.n_modes
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(SpinUp(sc)),
        diffrax.Dopri8(),
        jnp.asarray(0.0),
        jnp.asarray(KRB["t_final"]),
        jnp.asarray(0.01),
        jnp.zeros(3 + 2 * nu),
        saveat=diffrax.SaveAt(ts=jnp.asarray(ts)),
        stepsize_controller=diffrax.PIDController(
            rtol=1e-9, atol=1e-12, jump_ts=jnp.array([KRB["spin_time"]])
        ),
        max_steps=100_000,
        throw=False,
    )
    tip = np.asarray(sol.ys[:, 3 : 3 + nu] @ sc.beam.tip_shape[0])
    return tip, np.asarray(sol.ys[:, 2]), sol.result


def krb_linear_reference(ts, n_modes=6):
    """Tip deflection (m) of the linear rotating-beam equation

        rho A v_tt + EI v'''' - (T v')' - rho A Omega^2 v = -rho A x dOmega/dt,
        T(x) = rho A Omega^2 (L^2 - x^2) / 2,

    by Ritz with the analytic cantilever modes (Blevins), integrated by scipy's DOP853:
    independent of the model's finite elements, modes and Kane's equations."""
    length, rho_a, ei = KRB["length"], KRB["mass_per_length"], KRB["rigidity"]
    g, w = np.polynomial.legendre.leggauss(400)
    x, w = 0.5 * length * (g + 1), 0.5 * length * w
    shapes, slopes, curvatures, tip = [], [], [], []
    for k in range(1, n_modes + 1):
        guess = (k - 0.5) * np.pi
        beta_l = scipy.optimize.brentq(
            lambda b: np.cos(b) * np.cosh(b) + 1, guess - 0.4, guess + 0.4
        )
        b = beta_l / length
        sg = (np.cosh(beta_l) + np.cos(beta_l)) / (np.sinh(beta_l) + np.sin(beta_l))
        shapes.append(np.cosh(b * x) - np.cos(b * x) - sg * (np.sinh(b * x) - np.sin(b * x)))
        slopes.append(b * (np.sinh(b * x) + np.sin(b * x) - sg * (np.cosh(b * x) - np.cos(b * x))))
        curvatures.append(
            b**2 * (np.cosh(b * x) + np.cos(b * x) - sg * (np.sinh(b * x) + np.sin(b * x)))
        )
        tip.append(2.0 * (-1) ** (k + 1))  # phi_k(L) = +-2
    p, d, d2 = np.array(shapes), np.array(slopes), np.array(curvatures)
    mass = rho_a * (p * w) @ p.T
    stiffness = ei * (d2 * w) @ d2.T
    tension = rho_a * (d * w * (length**2 - x**2) / 2) @ d.T  # per Omega^2
    load = rho_a * (p * w) @ x
    inverse = np.linalg.inv(mass)

    def rhs(t, y):
        q, q_dot = y[:n_modes], y[n_modes:]
        ramp = t < KRB["spin_time"]
        phase = 2 * np.pi * t / KRB["spin_time"]
        spin = KRB["spin"] * (
            (t - np.sin(phase) * KRB["spin_time"] / (2 * np.pi)) / KRB["spin_time"] if ramp else 1.0
        )
        rate = KRB["spin"] / KRB["spin_time"] * (1 - np.cos(phase)) if ramp else 0.0
        force = -(stiffness + spin**2 * (tension - mass)) @ q - rate * load
        return np.concatenate([q_dot, inverse @ force])

    sol = solve_ivp(
        rhs,
        (0.0, ts[-1]),
        np.zeros(2 * n_modes),
        method="DOP853",
        t_eval=ts,
        rtol=1e-11,
        atol=1e-13,
    )
    assert sol.success
    return sol.y[:n_modes].T @ np.array(tip)


def test_spin_up_with_stiffening_stays_bounded():
    """KRB's spin-up (L = 10 m, rho A = 1.2 kg/m, EI = 1.4e4 N m^2, Omega_s = 6 rad/s,
    T_s = 15 s, zero hub radius, 4 in-plane modes): the prescribed spin is held, the tip
    lags by ~0.58 m at the peak angular acceleration (the quasi-static estimate
    11 q0 L^4 / (120 EI) = 0.63 m for q0 = rho A L dOmega/dt = 9.6 N/m at rest, less the
    centrifugal stiffening), returns, and rings at a few mm after the spin-up; the
    history matches the independent linear Ritz solution within 1 % of the peak."""
    ts = np.linspace(0.0, KRB["t_final"], 601)
    tip, spin, result = krb_simulate(True, ts)
    assert result == diffrax.RESULTS.successful
    assert np.max(np.abs(spin - krb_spin(ts))) < 1e-5  # the spin is prescribed
    reference = krb_linear_reference(ts)
    peak, peak_ref = tip[np.argmax(np.abs(tip))], reference[np.argmax(np.abs(reference))]
    print(
        f"spin-up with stiffening: peak v(L) = {peak:.4f} m (linear Ritz {peak_ref:.4f} m) at t = "
        f"{ts[np.argmax(np.abs(tip))]:.2f} s; max |v - v_ref| = {np.max(np.abs(tip - reference)):.2e} m; "
        f"max |v(L)| after T_s = {np.max(np.abs(tip[ts > KRB['spin_time']])):.2e} m"
    )
    assert np.max(np.abs(tip)) < 1.0
    assert abs(peak / peak_ref - 1) < 0.01
    assert np.max(np.abs(tip - reference)) < 0.01 * abs(peak_ref)
    assert np.max(np.abs(tip[ts > KRB["spin_time"] + 1.0])) < 0.01


def test_spin_up_without_stiffening_diverges():
    """The same spin-up without geometric stiffening: past Omega ~ omega_1 = 3.80 rad/s
    the lagwise stiffness EI - rho A Omega^2 goes negative and v(L) diverges (KRB's
    'conventional' theory)."""
    ts = np.linspace(0.0, KRB["t_final"], 601)
    tip, _, result = krb_simulate(False, ts)
    finite = np.isfinite(tip)
    big = np.abs(np.where(finite, tip, np.inf)) > 1.0
    assert big.any() or result != diffrax.RESULTS.successful
    first = ts[np.argmax(big)] if big.any() else np.nan
    print(
        f"spin-up without stiffening: |v(L)| > 1 m from t = {first:.2f} s, peak |v(L)| = "
        f"{np.nanmax(np.abs(tip)):.3g} m, result {result}"
    )
    assert first < KRB["t_final"]
    assert np.nanmax(np.abs(tip)) > 100.0


# --------------------------------------------------------------------------------------
# 3. Libration of the rigid spacecraft in a circular orbit (Hughes ch. 9)
# --------------------------------------------------------------------------------------

HUB_INERTIAS = dict(hub_inertia_1=70.0, hub_inertia_2=90.0, hub_inertia=130.0)


class RigidLibration(eqx.Module):
    """(delta, q, ddelta, omega) of the rigid spacecraft (SpatialClosedLoop's `rigid`,
    the reference part of the state) under zero torque."""

    loop: cj.SpatialClosedLoop

    def __call__(self, t, y, args):
        delta, q, delta_dot, omega = y[:3], y[3:7], y[7:10], y[10:]
        none = jnp.zeros(0)
        rates = self.loop._body_rates(
            self.loop.rigid, t, delta, q, delta_dot, omega, none, none, jnp.zeros(3), jnp.zeros(2)
        )
        return jnp.concatenate([rates[0], rates[1], rates[3], rates[4]])


def libration_setup(**initial):
    """`(loop, y0, J (3, 3), n (rad/s))` of the rigid spacecraft in the nominal orbit."""
    s = cj.SpatialScenario(**HUB_INERTIAS, **initial)
    gamma = jnp.concatenate([jnp.ones(s.n_sections), jnp.asarray(PAPER_GAINS)])  # gains unused
    loop = spatial_closed_loop(gamma, s)
    y0 = spatial_initial_state(s)[loop.layout.reference]
    b = loop.rigid.beam
    inertia = np.asarray(
        rigid_inertia_tensor(
            loop.rigid.hub_inertia,
            loop.rigid.hub_mass,
            loop.rigid.hub_radius,
            b.point_mass,
            b.point_x,
        )
    )
    return loop, y0, inertia, float(np.sqrt(s.mu / s.orbit_radius**3))


def libration_solve(loop, y0, t_final, ts):
    return diffrax.diffeqsolve(
        diffrax.ODETerm(RigidLibration(loop)),
        diffrax.Dopri8(),
        jnp.asarray(0.0),
        jnp.asarray(t_final),
        jnp.asarray(1.0),
        y0,
        saveat=diffrax.SaveAt(ts=jnp.asarray(ts), dense=True),
        stepsize_controller=diffrax.PIDController(rtol=1e-11, atol=1e-12),
        max_steps=200_000,
    )


def orbital_euler(loop, t, y):
    """(roll, pitch, yaw) 3-2-1 of the hub relative to its orbital frame, rad:
    C_EB = orbital_frame(r_A)^T C_NB."""
    r_c, _ = circular_orbit(loop.rigid.mu, loop.orbit_radius, t)
    c = orbital_frame(r_c + y[:3]).T @ rotation_matrix(y[3:7])
    return jnp.stack(
        [jnp.arctan2(c[2, 1], c[2, 2]), -jnp.arcsin(c[2, 0]), jnp.arctan2(c[1, 0], c[0, 0])]
    )


def hughes_axes(inertia):
    """Hughes' (I1 along-track, I2 orbit normal, I3 radial) = our (a2, a3, a1)."""
    return inertia[1, 1], inertia[2, 2], inertia[0, 0]


def pencil_frequencies(signals, dt, order):
    """Angular frequencies (rad/s, ascending, one per conjugate pair) of the `order`
    damped exponentials that best fit the uniformly sampled `signals` `(samples,
    channels)` together: the matrix-pencil (SVD linear-prediction) method."""
    n = signals.shape[0]
    window = n // 2
    hankel = np.concatenate(
        [np.stack([sig[i : i + window + 1] for i in range(n - window)]) for sig in signals.T]
    )
    _, _, vt = np.linalg.svd(hankel, full_matrices=False)
    v = vt[:order].T
    z = np.linalg.eigvals(np.linalg.pinv(v[:-1]) @ v[1:])
    assert np.all(np.abs(np.abs(z) - 1) < 1e-3)  # undamped
    return np.sort(np.angle(z)[np.angle(z) > 0]) / dt


def test_small_libration_frequencies():
    """Pitch (about the orbit normal) Omega^2 = 3 n^2 (I1 - I3) / I2 and the roll-yaw
    pair Omega^4 - (1 + 3 k1 + k1 k3) n^2 Omega^2 + 4 k1 k3 n^4 = 0 (Hughes ch. 9), from
    1e-4 rad offsets on every axis over five orbits, within 0.1 %."""
    loop, y0, inertia, n = libration_setup(theta0=1e-4, roll0=1e-4, pitch0=1e-4)
    assert np.allclose(inertia, np.diag(np.diag(inertia)))
    moments = np.diag(inertia)
    assert len(set(np.round(moments, 6))) == 3
    i1, i2, i3 = hughes_axes(inertia)
    assert i2 > i1 > i3  # the Lagrange region: pitch and roll-yaw both stable
    k1, k3 = (i2 - i3) / i1, (i2 - i1) / i3
    pitch_theory = n * np.sqrt(3 * (i1 - i3) / i2)
    roll_yaw_theory = n * np.sqrt(
        np.sort(np.roots([1.0, -(1 + 3 * k1 + k1 * k3), 4 * k1 * k3]).real)
    )

    t_final = 5 * 2 * np.pi / n
    ts = np.linspace(0.0, t_final, 1001)
    sol = libration_solve(loop, y0, t_final, ts)
    angles = np.asarray(jax.vmap(lambda t, y: orbital_euler(loop, t, y))(sol.ts, sol.ys))
    dt = ts[1] - ts[0]
    pitch = pencil_frequencies(angles[:, 2:3], dt, 2)  # our yaw, about a3 = Hughes' pitch
    roll_yaw = pencil_frequencies(angles[:, :2], dt, 4)  # about a1 and a2
    errors = np.concatenate([pitch / pitch_theory, roll_yaw / roll_yaw_theory]) - 1
    print(
        f"libration / n: pitch {pitch / n} (theory {pitch_theory / n:.6f}), roll-yaw {roll_yaw / n} "
        f"(theory {roll_yaw_theory / n}); relative errors {errors}"
    )
    assert np.all(np.abs(errors) < 1e-3)


def test_large_pitch_libration_period():
    """Planar pitch from 35 deg at rest in the orbital frame: the pendulum theta'' +
    (w0^2 / 2) sin 2 theta = 0, w0^2 = 3 n^2 (I1 - I3) / I2, of period 4 K(sin^2
    theta_max) / w0 (Hughes ch. 9), within 0.1 %, from the zero crossings of the
    dense solution; roll and pitch stay zero."""
    theta_max = np.deg2rad(35.0)
    loop, y0, inertia, n = libration_setup(theta0=theta_max)
    i1, i2, i3 = hughes_axes(inertia)
    w0 = n * np.sqrt(3 * (i1 - i3) / i2)
    period = 4 * scipy.special.ellipk(np.sin(theta_max) ** 2) / w0
    linear_period = 2 * np.pi / w0
    t_final = 3.2 * period
    ts = np.linspace(0.0, t_final, 1001)
    sol = libration_solve(loop, y0, t_final, ts)
    angles = np.asarray(jax.vmap(lambda t, y: orbital_euler(loop, t, y))(sol.ts, sol.ys))
    assert np.max(np.abs(angles[:, :2])) < 1e-9
    yaw = jax.jit(lambda t: orbital_euler(loop, t, sol.evaluate(t))[2])
    cross = np.nonzero(np.sign(angles[:-1, 2]) != np.sign(angles[1:, 2]))[0]
    roots = np.array(
        [scipy.optimize.brentq(lambda t: float(yaw(t)), ts[i], ts[i + 1], xtol=1e-8) for i in cross]
    )
    assert len(roots) >= 6
    simulated = 2 * np.polyfit(np.arange(len(roots)), roots, 1)[0]  # two crossings a period
    error = simulated / period - 1
    print(
        f"35 deg pitch: period {simulated:.3f} s, pendulum {period:.3f} s (linear {linear_period:.3f} s), "
        f"relative error {error:.2e}; amplitude {np.rad2deg(np.max(np.abs(angles[:, 2]))):.5f} deg"
    )
    assert abs(error) < 1e-3
    assert abs(simulated / linear_period - 1) > 0.05  # the amplitude effect is resolved
