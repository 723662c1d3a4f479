"""The 3-D model's optional stiff families, axial stretching and torsion
(`SpatialScenario.n_modes_axial`, `n_modes_torsion`): their frequencies in the dynamics
against the frame elements and the closed forms, conservation in free flight with them
excited, the bending-only model unchanged when they are left out, and which manoeuvre
excites torsion.

The closed forms of the uniform clamped-free bar and shaft are
omega_k = (2k - 1) pi / (2 L) c, with c = sqrt(E A / rho A) (axial) and
c = sqrt(G J / rho I_p) (torsion; J = I_p = 2 I0 here, so c = sqrt(G / rho)). The mesh
error of linear elements with consistent mass is known exactly for the uniform mesh: the
discrete modes are the sampled continuous ones, at
omega_h = (c / h) sqrt(6 (1 - cos kh) / (2 + cos kh)), kh = (2k - 1) pi h / (2 L), which
is omega (1 + (kh)^2 / 24 + O((kh)^4)): 2.6e-4 for the first mode, 2.3e-3 for the second
at the default 20 elements.
"""

from __future__ import annotations

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj
from csid_jax._solve._simulate import solve
from csid_jax._spatial._closed_loop import spatial_spacecraft
from csid_jax._spatial._rotation import rotation_matrix
from csid_jax._structure._frame import FrameBeam, frame_modes

from .helpers import free_tumble

EXACT = dict(gravity="exact")
TIGHT = dict(rtol=1e-11, atol=1e-11, **EXACT)
HUGE = 1e12  # a hub this heavy holds the beam's root still: corrections ~ m_beam / HUGE
N_STIFF = 3  # axial and torsion modes in the frequency check

_J = jax.jit(cj.performance_index)


def _at_rest_matrix(scenario):
    """d(d2eta/dt2)/d(eta) at rest (eta = deta = omega = 0), and the spacecraft."""
    sc = spatial_spacecraft(jnp.ones(scenario.n_sections), scenario)
    nu = sc.beam.n_modes
    zero = jnp.zeros(nu)

    def eta_ddot(eta):
        return sc.accelerations(
            jnp.array([0.0, 0.0, 1.0]), jnp.zeros(3), eta, zero, jnp.zeros(3), jnp.zeros(2)
        )[2]

    return np.asarray(jax.jit(jax.jacfwd(eta_ddot))(zero)), sc


def _discrete(k, length, h, speed):
    """omega_h of mode k of the clamped-free bar of linear consistent-mass elements."""
    kh = (2 * k - 1) * np.pi * h / (2 * length)
    return speed / h * np.sqrt(6 * (1 - np.cos(kh)) / (2 + np.cos(kh)))


def test_axial_and_torsion_frequencies_of_the_dynamics():
    """At rest, on a huge hub, with mu = 0: the linearised modal accelerations give the
    frame elements' axial and torsion frequencies to 1e-9, the closed forms within the
    mesh error (the exact dispersion of linear consistent-mass elements, to 1e-9; the
    continuum values by 2.6e-4 (k = 1), 2.3e-3 (k = 2), 6.4e-3 (k = 3)), and the bending
    frequencies are those of the bending-only model."""
    s = cj.SpatialScenario(
        mu=0.0,
        orbit_radius=1.0,
        hub_mass=HUGE,
        hub_inertia=HUGE,
        hub_inertia_1=HUGE,
        hub_inertia_2=HUGE,
        n_modes_axial=N_STIFF,
        n_modes_torsion=N_STIFF,
    )
    a, sc = _at_rest_matrix(s)
    nb = s.n_modes + s.n_modes_out
    axial, torsion = slice(nb, nb + N_STIFF), slice(nb + N_STIFF, nb + 2 * N_STIFF)
    # The stiff families decouple from bending and from each other at rest.
    scale = np.abs(a).max()
    off = a.copy()
    for block in (slice(0, nb), axial, torsion):
        off[block, block] = 0.0
    assert np.abs(off).max() <= 1e-12 * scale

    def freqs(block):
        return np.sqrt(np.sort(np.linalg.eigvals(-a[block, block]).real))

    beam = FrameBeam.from_material(
        s.beam_length,
        s.area_ref,
        s.density,
        s.youngs_modulus,
        s.inertia_ref,
        0.33,
        s.n_sections,
        s.elements_per_section,
    )
    fe = frame_modes(jnp.ones(s.n_sections), beam, N_STIFF, N_STIFF, 0, 0)
    got_axial, got_torsion = freqs(axial), freqs(torsion)
    np.testing.assert_allclose(got_axial, np.asarray(fe.omega_axial), rtol=1e-9)
    np.testing.assert_allclose(got_torsion, np.asarray(fe.omega_torsion), rtol=1e-9)

    length, h = float(s.beam_length), float(s.beam_length) / s.n_elements
    c_axial = np.sqrt(float(s.youngs_modulus) / float(s.density))  # E A / rho A
    c_torsion = np.sqrt(
        float(s.youngs_modulus) / (2 * 1.33) / float(s.density)
    )  # G J / rho I_p, J = I_p
    k = np.arange(1, N_STIFF + 1)
    for got, c in ((got_axial, c_axial), (got_torsion, c_torsion)):
        np.testing.assert_allclose(got, _discrete(k, length, h, c), rtol=1e-9)
        continuum = (2 * k - 1) * np.pi / (2 * length) * c
        kh = (2 * k - 1) * np.pi * h / (2 * length)
        error = got / continuum - 1
        print("relative error against the closed form:", error)
        np.testing.assert_allclose(error, kh**2 / 24, rtol=0.02)  # leading order of the mesh error
    assert abs(got_axial[0] - 392.7) < 0.2 and abs(got_torsion[0] - 240.8) < 0.1
    # Bending unchanged by the extra families.
    bending_only, _ = _at_rest_matrix(_bending_only(s))
    assert np.abs(a[:nb, :nb] - bending_only).max() <= 1e-12 * np.abs(bending_only).max()


def _bending_only(s):
    """`s` without the axial and torsion modes (the same other fields)."""
    fields = cj.scenario_to_mapping(s)
    return cj.scenario_from_mapping({**fields, "n_modes_axial": 0, "n_modes_torsion": 0})


def _tumble(t_final=5.0):
    """`helpers.free_tumble` (mu = 0, both bending planes vibrating) with one axial and
    one torsion mode, over `t_final` s."""
    return free_tumble(t_final, n_modes_axial=1, n_modes_torsion=1, **TIGHT)


@pytest.mark.slow
def test_free_flight_with_axial_and_torsion_modes_conserves_energy_and_momentum():
    """mu = 0, no control, a 3-axis tumble with the bending, axial and torsion modes all
    vibrating (axial eta 1e-4, torsion eta 1e-3 and rate 0.05: a 3.5e-2 rad tip twist,
    7 % of the energy): energy and angular momentum constant to 1e-9 relative (measured
    1.7e-10 and 6e-15 over 10 s). The momentum holds only with the sections' gyroscopic
    term J_p omega_s (omega x a1), which does no work: the energy alone would miss it."""
    scenario = _tumble()
    gamma = cj.initial_design("tailored").at[10:].set(0.0)
    field = cj.closed_loop(gamma, scenario)
    nb = scenario.n_modes + scenario.n_modes_out
    nu = nb + 2
    y0 = cj.initial_state(scenario)
    eta, eta_dot = 7, 13 + nu  # offsets of eta and deta in the flexible state
    y0 = y0.at[eta + nb].set(1e-4).at[eta + nb + 1].set(1e-3).at[eta_dot + nb + 1].set(0.05)
    ys = jax.jit(
        lambda y: (
            solve(
                field, scenario, diffrax.SaveAt(ts=jnp.linspace(0.0, scenario.t_final, 41)), y0=y
            ).ys
        )
    )(y0)
    sc = field.flexible

    def invariants(y):
        (delta, q, e, delta_dot, omega, e_dot), _, _ = field.layout.split(y)
        return sc.energy_and_momentum(
            jnp.array([1.0, 0.0, 0.0]) + delta, delta_dot, rotation_matrix(q), omega, e, e_dot
        )

    energy, momentum = (np.asarray(v) for v in jax.vmap(invariants)(ys))
    print("energy", np.max(np.abs(energy - energy[0])) / abs(energy[0]))
    norm = np.linalg.norm(momentum[0])
    print("momentum", np.max(np.linalg.norm(momentum - momentum[0], axis=1)) / norm)
    assert np.max(np.abs(energy - energy[0])) <= 1e-9 * abs(energy[0])
    assert np.max(np.linalg.norm(momentum - momentum[0], axis=1)) <= 1e-9 * norm
    assert np.min(np.abs(momentum[0])) > 1e-2 * norm  # a 3-D tumble
    # The stiff modes did vibrate, and exchange energy with the rest.
    e_axial = np.asarray(ys[:, eta + nb])
    assert np.max(np.abs(e_axial)) >= 0.9e-4 and np.min(e_axial) < -0.5e-4


def _three_axis_slew(**values):
    axis = np.array([0.3, -0.5, 1.0])
    return cj.SpatialScenario(
        slew_axis=axis, slew_angle=-np.pi / 4, roll0=0.05, pitch0=-0.03, **EXACT, **values
    )


# J of the 3-axis slew of tests/test_spatial.py (uniform design, J1 = J2 = 130 kg m^2 given
# explicitly) by the bending-only code before the axial and torsion families existed
# (csid_jax of git 9834f70). Another CPU (another SIMD width, so other summation orders)
# accepts slightly different adaptive steps: J then agrees only to the integrator's
# tolerance, not to the bit (1.2e-12 relative was measured on another 2-core machine), so
# the bound is the solve's: 10 rtol of J.
BENDING_ONLY_J = float.fromhex("0x1.a239b58a22c6fp+6")
HUB = dict(hub_inertia_1=130.0, hub_inertia_2=130.0)


def test_without_the_stiff_families_J_is_the_bending_only_J():
    """n_modes_axial = n_modes_torsion = 0 (the defaults) is the bending-only model: J of
    a 3-axis slew is identical whether they are given or left out (one program, one run:
    to the bit), and equal to the bending-only code's within the integrator's tolerance."""
    gamma = cj.initial_design("uniform")
    scenario = _three_axis_slew(**HUB)
    default = float(_J(gamma, scenario))
    explicit = float(
        _J(gamma, _three_axis_slew(n_modes_axial=0, n_modes_torsion=0, poisson_ratio=0.33, **HUB))
    )
    assert default == explicit
    tolerance = 10 * float(scenario.rtol)
    assert abs(default - BENDING_ONLY_J) <= tolerance * BENDING_ONLY_J, (default, BENDING_ONLY_J)
    # And the layout is the bending-only one.
    assert (
        cj.initial_state(_three_axis_slew()).shape == cj.initial_state(cj.SpatialScenario()).shape
    )


@jax.jit
def _torsion_history(gamma, scenario):
    field = cj.closed_loop(gamma, scenario)
    sol = solve(field, scenario, diffrax.SaveAt(ts=jnp.linspace(0.0, 1.0, 91) * scenario.t_final))
    (_, _, eta, _, _, eta_dot), _, _ = jax.vmap(field.layout.split)(sol.ys)
    return eta[:, -1], eta_dot[:, -1], sol.stats["num_steps"]


@pytest.mark.slow
def test_a_roll_slew_twists_the_beam_and_the_in_plane_slew_does_not():
    """One torsion mode: a slew about a1 (the beam axis) drives it through the sections'
    polar inertia (J_p domega_1: a quasi-static twist ~ c alpha / Omega^2), the in-plane
    slew about a3 leaves it at zero (omega . a1 = 0 throughout, no torque about a1)."""
    gamma = cj.initial_design("uniform")
    roll = cj.SpatialScenario(slew_axis=np.array([1.0, 0.0, 0.0]), n_modes_torsion=1, **EXACT)
    planar = cj.SpatialScenario(n_modes_torsion=1, **EXACT)
    eta_roll, _, _ = _torsion_history(gamma, roll)
    eta_planar, rate_planar, _ = _torsion_history(gamma, planar)
    roll_amplitude = float(np.max(np.abs(np.asarray(eta_roll))))
    planar_amplitude = max(
        float(np.max(np.abs(np.asarray(eta_planar)))),
        float(np.max(np.abs(np.asarray(rate_planar)))),
    )
    print("torsion amplitude: roll slew", roll_amplitude, "in-plane slew", planar_amplitude)
    # The quasi-static estimate: eta = -(sum J_p Psi_theta) alpha / Omega^2, alpha = 4 (pi/4) / t_m^2.
    sc = spatial_spacecraft(jnp.ones(roll.n_sections), roll)
    b = sc.beam
    coupling = float(jnp.abs(b.point_polar @ b.point_twist[:, -1]))
    estimate = coupling * np.pi / 60.0**2 / float(b.omega[-1]) ** 2
    assert 0.3 * estimate < roll_amplitude < 3 * estimate, (roll_amplitude, estimate)
    assert planar_amplitude <= 1e-12 * roll_amplitude
