"""A hub with several flexible appendages (csid_jax.AppendageScenario), checked against
references this project's code did not produce: the closed-form frequency equation of a
free hub carrying N identical cantilevers, the clamped cantilever's roots, exact mirror
symmetry, the conservation of energy and angular momentum in free flight, the frame
covariance of one appendage turned about the hub, and central differences of J.
"""

from __future__ import annotations

import functools
import math

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

import csid_jax as cj
from csid_jax._scenario._scenario import PAPER_GAINS

from .helpers import SMALL_3D, central_difference

GAINS = jnp.array([1.5, 15.0, 2.0, 3.0])


def _design(scenario, areas=(1.2, 1.0, 0.8)):
    n = scenario.design.n_sections
    xi = jnp.asarray((list(areas) * n)[:n])
    return scenario.design.join(xi, GAINS)


@pytest.mark.loop
def test_one_appendage_at_todays_mount_has_todays_vector_field():
    """The default appendage (and the same one given explicitly) is the one-beam 3-D
    model: the same layout and initial state, and the same vector field, bit for bit,
    at states off the equilibrium."""
    kw = dict(SMALL_3D, eta0=(0.01, 0.0), eta_rate0_out=(0.0, 0.002))
    one_beam = cj.SpatialScenario(**kw)
    gamma = _design(one_beam)
    explicit = cj.Appendage(
        "beam",
        mount=(1.0, 0.0, 0.0),
        axis=(1.0, 0.0, 0.0),
        eta0=(0.01, 0.0, 0.0, 0.0),
        eta_rate0=(0.0, 0.0, 0.0, 0.002),
    )
    reference = cj.closed_loop(gamma, one_beam)
    y0 = cj.initial_state(one_beam)
    state = y0 + 1e-3 * cj.state_scales(one_beam) * jnp.sin(1.3 * jnp.arange(y0.shape[0]))
    for scenario in (cj.AppendageScenario(**kw), cj.AppendageScenario((explicit,), **SMALL_3D)):
        assert scenario.design.names[:3] == ("beam.xi_1", "beam.xi_2", "beam.xi_3")
        np.testing.assert_array_equal(cj.initial_state(scenario), y0)
        np.testing.assert_array_equal(cj.state_scales(scenario), cj.state_scales(one_beam))
        field = cj.closed_loop(gamma, scenario)
        np.testing.assert_array_equal(field.reference_inertia, reference.reference_inertia)
        for t in (0.0, 2.0, 4.5, 7.0):
            np.testing.assert_array_equal(field(t, state, None), reference(t, state, None))


def test_one_appendage_at_todays_mount_gives_todays_j_and_gradient():
    """J and its gradient through the solve: the fields are equal bit for bit (above), so
    what differs is XLA's compilation of two programs of different structure (its fusion
    and rounding), which the solve carries to ~1e-12."""
    kw = dict(SMALL_3D, eta0=(0.01, 0.0), eta_rate0_out=(0.0, 0.002))
    one_beam, appendages = cj.SpatialScenario(**kw), cj.AppendageScenario(**kw)
    gamma = _design(one_beam)
    value_and_grad = jax.jit(jax.value_and_grad(cj.performance_index))
    j1, g1 = value_and_grad(gamma, one_beam)
    j2, g2 = value_and_grad(gamma, appendages)
    np.testing.assert_allclose(float(j2), float(j1), rtol=1e-12)
    assert float(jnp.linalg.norm(g2 - g1)) <= 1e-11 * float(jnp.linalg.norm(g1))


def _hub_beam_roots(n_beams, hub_inertia, radius, length, ei, rho_a, count):
    """The first `count` frequencies (rad/s) of a free hub of inertia `hub_inertia`
    carrying `n_beams` identical Euler-Bernoulli cantilevers clamped radially at `radius`,
    all bending in one sense about the hub (so it turns and does not translate).

    Derived here: the beam's absolute transverse displacement Y(x) e^{i w t} = (A cosh bx
    + B sinh bx + C cos bx + D sin bx) e^{i w t}, b^4 = rho A w^2 / (E I), clamped to the
    turning hub, Y(0) = r Theta and Y'(0) = Theta, free at the tip, Y''(L) = Y'''(L) = 0;
    the hub's angular momentum balance J theta'' + N E I (r Y'''(0) - Y''(0)) = 0
    (integrating d/dt of int rho A (r + x) dY/dt dx by parts). Zero determinant of the
    5 x 5 system in (A, B, C, D, Theta)."""

    def det(b):
        w2 = ei * b**4 / rho_a
        ch, sh, c, s = (
            np.cosh(b * length),
            np.sinh(b * length),
            np.cos(b * length),
            np.sin(b * length),
        )
        m = np.array(
            [
                [1.0, 0.0, 1.0, 0.0, -radius],
                [0.0, b, 0.0, b, -1.0],
                [ch, sh, -c, -s, 0.0],  # Y''(L) / b^2
                [sh, ch, s, -c, 0.0],  # Y'''(L) / b^3
                [-n_beams * ei * b**2, n_beams * ei * radius * b**3,
                 n_beams * ei * b**2, -n_beams * ei * radius * b**3, -w2 * hub_inertia],
            ]
        )  # fmt: skip
        return np.linalg.det(m) / np.cosh(b * length)

    grid = np.linspace(0.05, (count + 2) * math.pi / length, 4000)
    values = np.array([det(b) for b in grid])
    roots = [
        scipy.optimize.brentq(det, grid[k], grid[k + 1], xtol=1e-14)
        for k in np.flatnonzero(np.sign(values[:-1]) != np.sign(values[1:]))
    ]
    return np.sqrt(ei / rho_a) * np.asarray(roots[:count]) ** 2


def _free_flight_modes(scenario):
    """The spacecraft's natural frequencies (rad/s) and M-orthonormal mode vectors in the
    speeds (u_A, omega, deta), at rest with no gravity and no control: K = -d(forces)/
    d(eta) of the model's own equations, M its mass matrix."""
    sc = cj.appendage_spacecraft(jnp.ones(scenario.design.n_sections), scenario)
    n = sc.n_modes
    zero3, zeros = jnp.zeros(3), jnp.zeros(n)
    r_body = jnp.array([7e6, 0.0, 0.0])  # any: mu = 0

    def forces(eta):
        return sc.mass_matrix_and_forces(
            r_body, zero3, eta, zeros, zero3, jnp.zeros(2 * sum(sc.actuated))
        )[1]

    matrix, _ = sc.mass_matrix_and_forces(
        r_body, zero3, zeros, zeros, zero3, jnp.zeros(2 * sum(sc.actuated))
    )
    stiffness = np.zeros((6 + n, 6 + n))
    stiffness[:, 6:] = -np.asarray(jax.jacfwd(forces)(zeros))
    values, vectors = scipy.linalg.eigh(stiffness, np.asarray(matrix))
    return np.sqrt(np.clip(values, 0.0, None)), vectors


def _radial_beams(n_beams, radius, **beam):
    angles = 2 * np.pi * np.arange(n_beams) / n_beams
    return tuple(
        cj.Appendage(
            f"beam{k}",
            mount=radius * np.array([np.cos(a), np.sin(a), 0.0]),
            axis=np.array([np.cos(a), np.sin(a), 0.0]),
            areas="beams",
            **beam,
        )
        for k, a in enumerate(angles)
    )


@pytest.mark.parametrize("n_beams", [2, 4])
@pytest.mark.parametrize("inertia_ratio", [0.5, 5.0])
def test_free_hub_frequencies_match_the_exact_frequency_equation(n_beams, inertia_ratio):
    """A free hub carrying N identical cantilevers: its modes that turn the hub, within
    0.1 % of the closed-form equation's first three roots; for N = 4, its modes that
    leave the hub still, within 0.1 % of the clamped cantilever's (beta L = 1.8751,
    4.6941, 7.8548)."""
    radius, length = 1.0, 20.0
    rho_a, ei = 2800.0 * 7.143e-5, 70e9 * 1.4286e-8
    beams_inertia = n_beams * rho_a * ((radius + length) ** 3 - radius**3) / 3
    hub = inertia_ratio * beams_inertia
    scenario = cj.AppendageScenario(
        _radial_beams(
            n_beams, radius, n_sections=10, elements_per_section=1, n_modes=6, n_modes_out=1
        ),
        mu=0.0,
        hub_radius=radius,
        hub_inertia=hub,
        hub_inertia_1=hub,
        hub_inertia_2=hub,
    )
    frequencies, vectors = _free_flight_modes(scenario)
    size = np.max(np.abs(vectors), axis=0)
    flexible = frequencies > 1e-6
    turning = flexible & (np.abs(vectors[5]) > 1e-6 * size)
    translation = np.max(np.abs(vectors[:3]), axis=0)
    assert np.all(translation[turning] < 1e-9 * size[turning])  # the hub does not translate
    exact = _hub_beam_roots(n_beams, hub, radius, length, ei, rho_a, 3)
    np.testing.assert_allclose(frequencies[turning][:3], exact, rtol=1e-3)
    if n_beams == 4:
        still = flexible & (np.max(np.abs(vectors[:6]), axis=0) < 1e-9 * size)
        cantilever = (
            np.array([1.8751040687, 4.6940911330, 7.8547574382]) ** 2
            * math.sqrt(ei / rho_a)
            / length**2
        )
        in_plane_still = np.unique(np.round(frequencies[still], 6))
        for f in cantilever:
            assert np.min(np.abs(in_plane_still - f)) <= 1e-3 * f, f


def _mirrored_wings(**scenario):
    """Two wings along +a2 and -a2 sharing their areas, each first bending family
    turning about a3 in one sense (a3 x axis): a half turn about a3 maps one onto the
    other."""
    wings = (
        cj.Appendage("wing+", mount=(0.0, 1.0, 0.0), axis=(0.0, 1.0, 0.0), areas="wings"),
        cj.Appendage("wing-", mount=(0.0, -1.0, 0.0), axis=(0.0, -1.0, 0.0), areas="wings"),
    )
    return cj.AppendageScenario(wings, **scenario)


def test_mirrored_wings_slewed_about_the_mirror_axis_stay_mirrored():
    """Two mirrored wings slewed about a3 (no gravity, so nothing breaks the symmetry):
    the hub does not translate, the wings' modal states are equal, and nothing moves out
    of the a1-a2 plane, all to 1e-12."""
    kw = {k: v for k, v in SMALL_3D.items() if k != "slew_axis"}
    scenario = _mirrored_wings(**kw, mu=0.0, slew_axis=(0.0, 0.0, 1.0))
    gamma = _design(scenario)
    trajectory = cj.simulate(gamma, scenario, jnp.linspace(0.0, 8.0, 17))
    assert bool(trajectory.succeeded)
    plus, minus = np.split(np.asarray(trajectory.eta), 2, axis=1)
    scale = np.max(np.abs(plus))
    assert scale > 1e-3  # the wings do bend
    np.testing.assert_allclose(minus, plus, rtol=0, atol=1e-12 * scale)
    out_of_plane = np.concatenate([plus[:, 2:], minus[:, 2:]], 1)
    assert np.max(np.abs(out_of_plane)) <= 1e-12 * scale
    assert np.max(np.abs(np.asarray(trajectory.orbit_offset))) <= 1e-12 * 20.0
    assert np.max(np.abs(np.asarray(trajectory.attitude)[:, :2])) <= 1e-12


def _three_appendages(**scenario):
    """Two wings of different lengths and materials and a boom, pointing three different
    ways (none along a principal axis of the others), each with its own modal state."""
    return cj.AppendageScenario(
        (
            cj.Appendage("wing", mount=(0.0, 1.0, 0.1), axis=(0.1, 1.0, 0.0), beam_length=12.0,
                         eta0=(0.02, 0.0, 0.01, 0.0), eta_rate0=(0.0, 0.01, 0.0, -0.005)),
            cj.Appendage("panel", mount=(0.0, -1.0, 0.0), axis=(0.0, -1.0, 0.2), beam_length=9.0,
                         density=1600.0, youngs_modulus=120e9, n_sections=2,
                         eta0=(0.0, 0.01, -0.01, 0.0)),
            cj.Appendage("boom", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), tip_actuator=False,
                         eta_rate0=(0.01, 0.0, 0.0, 0.01)),
        ),
        **scenario,
    )  # fmt: skip


def test_free_flight_conserves_energy_and_angular_momentum():
    """No gravity, no control, every appendage bending in both planes and the hub
    tumbling: energy and angular momentum (about a point 1 m from A*) conserved to 1e-9."""
    kw = {k: v for k, v in SMALL_3D.items() if k not in ("slew_axis",)}
    scenario = _three_appendages(
        **kw, mu=0.0, orbit_radius=1.0, slew_angle=0.0, theta_rate0=0.02, roll_rate0=0.03,
        rtol=1e-11, atol=1e-11,
    )  # fmt: skip
    layout = scenario.design
    gamma = layout.join(jnp.ones(layout.n_sections), jnp.zeros(layout.n_gains))
    trajectory = cj.simulate(gamma, scenario, jnp.linspace(0.0, 8.0, 9))
    assert bool(trajectory.succeeded)
    energy, momentum = np.asarray(trajectory.energy), np.asarray(trajectory.angular_momentum)
    assert np.max(np.abs(np.diff(np.asarray(trajectory.eta), axis=0))) > 1e-3  # it moves
    np.testing.assert_allclose(energy, energy[0], rtol=1e-9)
    np.testing.assert_allclose(
        momentum,
        np.broadcast_to(momentum[0], momentum.shape),
        rtol=0,
        atol=1e-9 * np.linalg.norm(momentum[0]),
    )


def test_one_appendage_turned_about_the_hub_is_the_same_spacecraft():
    """One beam along a2 on a hub of inertias (J2, J1, J3) is the one-beam spacecraft
    (beam along a1, inertias (J1, J2, J3)) with its hub axes turned by 90 degrees about
    a3: yaw less 90 degrees, the slew axis's components turned, in orbit with exact
    gravity. J is frame-independent, so the two agree."""
    one_beam = cj.SpatialScenario(**SMALL_3D)
    k = np.asarray(SMALL_3D["slew_axis"])
    turned = cj.AppendageScenario(
        (cj.Appendage("beam", mount=(0.0, 1.0, 0.0), axis=(0.0, 1.0, 0.0)),),
        **dict(
            SMALL_3D,
            hub_inertia_1=SMALL_3D["hub_inertia_2"],
            hub_inertia_2=SMALL_3D["hub_inertia_1"],
            theta0=float(one_beam.theta0) - math.pi / 2,
            slew_axis=(-k[1], k[0], k[2]),
        ),
    )
    gamma = _design(one_beam)
    j = jax.jit(cj.performance_index)
    np.testing.assert_allclose(float(j(gamma, turned)), float(j(gamma, one_beam)), rtol=1e-10)


def test_gradient_matches_central_differences_and_forward_mode():
    """Appendages of different lengths and materials, a non-principal slew axis, in
    orbit: dJ/dgamma by reverse mode against central differences (1e-5 of its norm) and
    against forward mode along a random direction (1e-9)."""
    scenario = _three_appendages(**SMALL_3D, rtol=1e-10, atol=1e-10)
    gamma = _design(scenario)
    j = jax.jit(cj.performance_index)
    reverse = np.asarray(jax.jit(jax.grad(cj.performance_index))(gamma, scenario))
    # Forward mode along one direction that mixes every entry (one tangent, not twelve).
    direction = jnp.asarray(np.random.default_rng(3).normal(size=gamma.shape[0]))
    forward_j = functools.partial(cj.performance_index, adjoint=diffrax.ForwardMode())
    _, forward = jax.jit(lambda g, v: jax.jvp(lambda x: forward_j(x, scenario), (g,), (v,)))(
        gamma, direction
    )
    scale = np.linalg.norm(reverse) * float(jnp.linalg.norm(direction))
    assert abs(float(forward) - reverse @ np.asarray(direction)) <= 1e-9 * scale
    differences = np.array(
        [
            central_difference(lambda g: float(j(g, scenario)), gamma, i)
            for i in range(gamma.shape[0])
        ]
    )
    assert np.linalg.norm(differences - reverse) <= 1e-5 * np.linalg.norm(reverse)


@pytest.mark.loop
def test_the_design_layout_names_each_area_set_and_the_mass_sums_them():
    scenario = _three_appendages(**SMALL_3D)
    names = scenario.design.names
    assert names == (
        "wing.xi_1", "wing.xi_2", "wing.xi_3", "panel.xi_1", "panel.xi_2",
        "boom.xi_1", "boom.xi_2", "boom.xi_3", "G1", "G2", "G3", "G4",
    )  # fmt: skip
    xi = np.linspace(0.6, 1.4, 8)
    # rho A0 L / n of each appendage (the scenario's material unless given).
    rho_a = 2800.0 * 7.143e-5
    expected = (
        rho_a * 12.0 / 3 * xi[:3].sum()
        + 1600.0 * 7.143e-5 * 9.0 / 2 * xi[3:5].sum()
        + rho_a * 20.0 / 3 * xi[5:].sum()
    )
    np.testing.assert_allclose(float(cj.beam_mass(xi, scenario)), expected, rtol=1e-13)
    field = cj.closed_loop(scenario.design.join(xi, GAINS), scenario)
    np.testing.assert_allclose(float(field.structural_mass()), expected, rtol=1e-12)
    wings = _mirrored_wings(**SMALL_3D)
    assert wings.design.names[:3] == ("wings.xi_1", "wings.xi_2", "wings.xi_3")
    assert wings.design.size == 3 + 4
    np.testing.assert_allclose(float(cj.beam_mass(np.ones(3), wings)), 2 * rho_a * 20.0, rtol=1e-13)


@pytest.mark.loop
@pytest.mark.parametrize(
    "appendages, match",
    [
        ((), "empty"),
        ((cj.Appendage("a", mount=(0.5, 0.0, 0.0), axis=(1.0, 0.0, 0.0)),), "'a'.*inside the hub"),
        (
            (
                cj.Appendage("a", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0)),
                cj.Appendage("b", mount=(1.0, 0.0, 0.0), axis=(2.0, 0.0, 0.0)),
            ),
            "'a' and 'b' are clamped at one point",
        ),
        ((cj.Appendage("a", mount=(1.0, 0.0, 0.0), axis=(0.0, 0.0, 0.0)),), "'a'.*axis"),
        ((cj.Appendage("a", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), n_sections=0),), "'a'.*n_sections"),
        ((cj.Appendage("a", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), n_modes_out=0),), "'a'.*n_modes_out must be an int >= 1"),
        (
            (
                cj.Appendage("a", mount=(0.0, 1.0, 0.0), axis=(0.0, 1.0, 0.0), areas="w"),
                cj.Appendage("b", mount=(0.0, -1.0, 0.0), axis=(0.0, -1.0, 0.0), areas="w", beam_length=19.0),
            ),
            "'b'.*shares the areas 'w'.*beam_length",
        ),
        ((cj.Appendage("a", mount=(0.0, 0.0, 1.0), axis=(0.0, 0.0, 1.0)),), "'a'.*bending must be given"),
        ((cj.Appendage("a", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), bending=(2.0, 0.0, 0.0)),), "'a'.*parallel"),
        ((cj.Appendage("a", mount=(1.0, 0.0, 0.0), axis=(-1.0, 0.0, 0.0)),), "'a'.*points into the hub"),
        ((cj.Appendage("a", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), density=-1.0),), "'a'.*density"),
        ((cj.Appendage("a", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), eta0=(1.0,)),), "'a'.*eta0"),
    ],
)  # fmt: skip
def test_bad_appendages_are_refused_naming_the_appendage_and_the_field(appendages, match):
    with pytest.raises(ValueError, match=match):
        cj.AppendageScenario(appendages)


@pytest.mark.loop
def test_scenario_level_refusals():
    beam = cj.Appendage("a", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="two appendages are named 'a'"):
        cj.AppendageScenario((beam, cj.Appendage("a", mount=(0.0, 1.0, 0.0), axis=(0.0, 1.0, 0.0))))
    with pytest.raises(ValueError, match="eta0 is nonzero"):
        cj.AppendageScenario((beam,), eta0=(0.1, 0.0, 0.0))
    with pytest.raises(ValueError, match="torsion"):
        cj.AppendageScenario((beam,), n_modes_torsion=1)
    with pytest.raises(TypeError, match="tuple of csid_jax.Appendage"):
        cj.AppendageScenario(beam)
    # A mass equality on sum(xi) where the areas carry unequal masses is no mass target.
    two = cj.AppendageScenario(
        (beam, cj.Appendage("b", mount=(0.0, 1.0, 0.0), axis=(0.0, 1.0, 0.0), beam_length=5.0))
    )
    with pytest.raises(ValueError, match="unequal masses"):
        cj.Problem(two, cj.ConstraintSet("CC", area_sum=20.0))
    cj.Problem(two, cj.ConstraintSet.mass_target(two, 4.0))  # a mass target in kg
    cj.Problem(two, cj.ConstraintSet("CU"))  # the box acts on every area
    mirrored = cj.AppendageScenario(
        tuple(
            cj.Appendage(n, mount=(0.0, y, 0.0), axis=(0.0, y, 0.0), areas="w")
            for n, y in (("p", 1.0), ("m", -1.0))
        )
    )
    cj.Problem(mirrored, cj.ConstraintSet("UC"))  # one set of equal masses: sum(xi) is the mass

    # A subclass registers nothing and is refused, as every scenario type.
    class Mine(cj.AppendageScenario):
        pass

    with pytest.raises(TypeError, match="No model is registered for Mine"):
        cj.closed_loop(jnp.ones(7), Mine((beam,)))


@pytest.mark.loop
def test_the_example_scenario_file_reads_its_appendages_and_round_trips():
    import tomllib
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples/scenarios/two_wings_and_boom.toml"
    table = tomllib.loads(path.read_text())
    scenario = cj.scenario_from_mapping(table)  # no calibration: the file's table as it is
    assert isinstance(scenario, cj.AppendageScenario)
    assert [a.name for a in scenario.appendages] == ["wing+", "wing-", "boom"]
    assert scenario.area_sets == (("wings", 5), ("boom", 4))
    assert scenario.design.size == 5 + 4 + 4
    boom = scenario.appendages[2]
    assert float(boom.density) == 1600.0 and float(boom.beam_length) == 12.0
    assert boom.n_modes == 3 and boom.tip_actuator is False  # the scenario's default, its own
    np.testing.assert_allclose(np.asarray(scenario.appendages[1].mount), [0.0, -1.0, 0.0])
    again = cj.scenario_from_mapping(cj.scenario_to_mapping(scenario))
    assert again.appendage_tables() == scenario.appendage_tables()
    assert cj.scenario_to_mapping(again) == cj.scenario_to_mapping(scenario)


@pytest.mark.loop
@pytest.mark.parametrize(
    "table, match",
    [
        ({"appendage": [{"name": "a", "mount": [1.0, 0, 0], "axis": [1.0, 0, 0]}]}, 'need model = "appendages"'),
        ({"model": "appendages", "appendage": [{"name": "a", "mount": [1.0, 0, 0]}]}, r"\[\[appendage\]\] 1: axis is required"),
        ({"model": "appendages", "appendage": [{"name": "a", "mount": [1.0, 0], "axis": [1.0, 0, 0]}]}, "mount must have 3 numbers"),
        ({"model": "appendages", "appendage": [{"name": "a", "mount": [1.0, 0, 0], "axis": [1.0, 0, 0], "lenght": 3.0}]}, "unknown key"),
        ({"model": "appendages", "appendage": [{"name": "a", "mount": [1.0, 0, 0], "axis": [1.0, 0, 0], "n_sections": 2.0}]}, "n_sections must be an integer"),
        ({"model": "appendages", "appendage": [{"name": "a", "mount": [0.2, 0, 0], "axis": [1.0, 0, 0]}]}, "inside the hub"),
    ],
)  # fmt: skip
def test_bad_appendage_tables_are_refused_naming_the_table_and_the_key(table, match):
    with pytest.raises(ValueError, match=match):
        cj.scenario_from_mapping(table, source="file.toml")


def test_two_spinning_appendages_each_match_the_rotating_cantilever():
    """A hub too heavy to turn (1e12 kg m^2) spins at Omega about a3, normal to two unit
    beams (L1 = 1, L2 = sqrt 2, rho A = EI = 1) pointing 120 degrees apart: each one's
    first two flapwise and lagwise frequencies match Wright et al. (1982) at its own
    lambda = Omega L^2 (lambda = 0..6 and 0..12), within 0.1 %, as the one-beam test
    does (tests/test_spatial_reference.py; omega_lag^2 = omega_flap^2 - lambda^2)."""
    from .test_spatial_reference import (
        FLAP_1,
        FLAP_2,
        ROTATING_ELEMENTS_PER_SECTION,
        ROTATING_MODES,
    )

    modes = ROTATING_MODES  # per plane: 0.03 % on the first lagwise mode at lambda = 12
    big = 1e12
    lengths = (1.0, math.sqrt(2.0))
    angles = (0.0, 2 * math.pi / 3)
    scenario = cj.AppendageScenario(
        tuple(
            cj.Appendage(f"beam{k}", mount=(0.0, 0.0, 0.0), axis=(math.cos(a), math.sin(a), 0.0),
                         beam_length=length)
            for k, (a, length) in enumerate(zip(angles, lengths))
        ),
        mu=0.0, orbit_radius=1.0, hub_mass=big, hub_inertia=big, hub_inertia_1=big,
        hub_inertia_2=big, hub_radius=0.0, area_ref=1.0, density=1.0, youngs_modulus=1.0,
        inertia_ref=1.0, n_modes=modes, n_modes_out=modes,
        elements_per_section=ROTATING_ELEMENTS_PER_SECTION,
    )  # fmt: skip
    sc = cj.appendage_spacecraft(jnp.ones(scenario.design.n_sections), scenario)
    zero = jnp.zeros(sc.n_modes)
    r_body = jnp.array([0.0, 0.0, 1.0])

    @jax.jit
    def stiffness(spin):
        omega = jnp.stack([0.0, 0.0, spin])

        def eta_ddot(eta):
            return sc.accelerations(r_body, omega, eta, zero, jnp.zeros(3), jnp.zeros(4))[2]

        return -jax.jacfwd(eta_ddot)(zero)

    def frequencies(block):
        return np.sqrt(np.sort(np.linalg.eigvals(block).real))

    for spin in range(7):
        k = np.asarray(stiffness(float(spin)))
        for i, length in enumerate(lengths):
            lam = round(spin * length**2)
            unit = 1.0 / length**2  # sqrt(EI / (rho A L^4))
            lag = slice(2 * modes * i, 2 * modes * i + modes)
            flap = slice(2 * modes * i + modes, 2 * modes * (i + 1))
            got_flap = frequencies(k[flap, flap]) / unit
            got_lag = frequencies(k[lag, lag]) / unit
            np.testing.assert_allclose(got_flap[:2], [FLAP_1[lam], FLAP_2[lam]], rtol=1e-3)
            expected_lag = np.sqrt(np.array([FLAP_1[lam], FLAP_2[lam]]) ** 2 - lam**2)
            np.testing.assert_allclose(got_lag[:2], expected_lag, rtol=1e-3)


@pytest.mark.loop
def test_starting_gains_of_one_appendage_are_the_one_beam_spacecraft_s():
    """The paper's spacecraft as one appendage gets the paper's Table 2 gains (what
    `starting_gains` carries over: I* about the slew axis, the first mode of the actuated
    beam); a second beam raises the attitude gains with I* and keeps the tip gains."""
    np.testing.assert_allclose(
        np.asarray(cj.starting_gains(cj.AppendageScenario())), PAPER_GAINS, rtol=1e-12
    )
    wings = _mirrored_wings()
    gains = np.asarray(cj.starting_gains(wings))
    np.testing.assert_allclose(gains[2:], PAPER_GAINS[2:], rtol=1e-12)  # the same beam
    assert np.all(gains[:2] > np.asarray(PAPER_GAINS[:2]))  # two beams: a larger I*
    scenario, gamma0 = cj.starting_point(wings, calibrate=False)
    assert gamma0.shape == (wings.design.size,)


@pytest.mark.loop
def test_an_appendage_follows_the_scenario_fields_it_leaves_out():
    """A beam float an appendage leaves out is the scenario's at every use: changing the
    scenario's density (eqx.tree_at, as uncertainty and jax.grad do) changes the mass of
    the appendages that leave it out, and not of the one that gives its own."""
    import equinox as eqx

    scenario = _three_appendages(**SMALL_3D)  # the panel gives its density, 1600 kg/m^3
    assert scenario.appendages[0].density is None and scenario.beams[0].density is not None
    xi = jnp.ones(scenario.design.n_sections)
    denser = eqx.tree_at(lambda s: s.density, scenario, 2.0 * scenario.density)
    masses = np.asarray(scenario.section_masses())
    changed = np.asarray(denser.section_masses()) / masses
    np.testing.assert_allclose(changed[[0, 1, 2, 5, 6, 7]], 2.0, rtol=1e-15)  # wing, boom
    np.testing.assert_allclose(changed[3:5], 1.0, rtol=0)  # the panel's own density
    sensitivity = jax.grad(
        lambda rho: cj.beam_mass(xi, eqx.tree_at(lambda s: s.density, scenario, rho))
    )(scenario.density)
    np.testing.assert_allclose(
        float(sensitivity), (masses[[0, 1, 2, 5, 6, 7]] / 2800.0).sum(), rtol=1e-12
    )
    field = cj.closed_loop(_design(denser), denser)
    np.testing.assert_allclose(
        float(field.structural_mass()), float(cj.beam_mass(_design(denser)[:8], denser)), rtol=1e-12
    )


def test_collocated_tip_loops_on_a_fixed_hub_damp_every_mode():
    """On a hub of 10^8 kg and 10^8 kg m^2 (it barely moves), each tip-actuated appendage
    is a clamped beam whose tip force F = -G3 v - G4 dv/dt is collocated with its sensor
    in both bending planes. The loop is then passive, its power -G4 |dv/dt|^2 (the G3
    term is a spring to the hub), so every cantilever mode, all of which move the tip, is
    damped (Balas 1979, "Direct velocity feedback control of large space structures", J.
    Guidance and Control 2(3)). Two appendages pointing off the hub's axes, one tilted
    out of the a1-a2 plane, check each one's actuator and sensor directions. Without the
    tip loop (G3 = G4 = 0) the same modes are undamped. (On a light hub the tip loops
    need not damp: docs/appendages.md, "Several tip actuators".)"""
    kw = {k: v for k, v in SMALL_3D.items() if k not in ("hub_inertia_1", "hub_inertia_2")}
    heavy = dict(hub_mass=100e6, hub_inertia=100e6, hub_inertia_1=110e6, hub_inertia_2=120e6)
    scenario = cj.AppendageScenario(
        (
            cj.Appendage("wing", mount=(0.0, 1.0, 0.1), axis=(0.1, 1.0, 0.0), beam_length=12.0),
            cj.Appendage(
                "panel",
                mount=(0.0, -1.0, 0.0),
                axis=(0.0, -1.0, 0.2),
                beam_length=9.0,
                density=1600.0,
                youngs_modulus=120e9,
                n_sections=2,
            ),
        ),
        **kw,
        **heavy,
        mu=0.0,
        slew_angle=0.0,
    )  # at rest, no gravity: an equilibrium
    gamma = _design(scenario)
    lin = cj.linearize(gamma, scenario, "initial")
    flexible = np.array([label.startswith("flexible") for label in lin.labels()])
    zeta = np.asarray(lin.damping_ratios)[flexible]
    assert flexible.sum() == 16 and np.all(zeta > 0.1), np.sort(zeta)  # measured >= 0.16
    undamped = np.asarray(cj.linearize(gamma.at[-2:].set(0.0), scenario, "initial").eigenvalues)
    oscillating = undamped[np.abs(undamped.imag) > 0.1]
    assert oscillating.size == 2 * 8  # 4 modes an appendage, each a complex pair
    # Undamped to round-off (measured |Re| <= 1e-13 against |lambda| >= 2 rad/s).
    assert np.all(np.abs(oscillating.real) <= 1e-8 * np.abs(oscillating)), oscillating
