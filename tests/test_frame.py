"""The 3-D frame beam (csid_jax._structure._frame): cantilever frequencies against closed forms,
mesh convergence, agreement with the planar model, mode-shape consistency, derivatives at
the degenerate (equal-plane) bending frequencies, and bad inputs."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj
from csid_jax._structure._fea import _element_dofs, _hermite, beam_modes
from csid_jax._structure._frame import FAMILIES, FrameBeam, frame_matrices, frame_modes

# Euler-Bernoulli cantilever eigenvalues beta_k L (Blevins, Formulas for Natural Frequency
# and Mode Shape, table 8-1, clamped-free).
BETA_L = np.array([1.875104068711961, 4.694091132974175, 7.854757438237613])
N_MODES = 3


def make_beam(elements_per_section=2, **material):
    """The project's default beam (csid_jax.Scenario's material) as a FrameBeam."""
    sc = cj.Scenario()
    args = dict(
        length=sc.beam_length,
        area_ref=sc.area_ref,
        density=sc.density,
        youngs_modulus=sc.youngs_modulus,
        inertia_ref=sc.inertia_ref,
    )
    return FrameBeam.from_material(
        **{**args, **material}, elements_per_section=elements_per_section
    )


def all_modes(xi, beam, n=N_MODES):
    return frame_modes(xi, beam, n_axial=n, n_torsion=n, n_bending_y=n, n_bending_z=n)


def analytic(beam):
    """Closed-form cantilever frequencies of the uniform beam, rad/s, per family.

    Axial and torsion: fixed-free rod/shaft, omega_k = (2k - 1) pi / (2 L) sqrt(EA / rho A)
    and sqrt(GJ / rho I_p) (Rao, Vibration of Continuous Systems, sections 9.3 and 10.3).
    Bending: omega_k = (beta_k L)^2 sqrt(EI / (rho A L^4)) (Blevins, table 8-1).
    """
    length = float(beam.length)
    rod = (2 * np.arange(1, N_MODES + 1) - 1) * np.pi / (2 * length)
    bend = BETA_L**2 / length**2
    rho_a = float(beam.mass_per_length)
    return {
        "axial": rod * np.sqrt(float(beam.axial_rigidity) / rho_a),
        "torsion": rod * np.sqrt(float(beam.torsional_rigidity) / float(beam.polar_inertia)),
        "bending_y": bend * np.sqrt(float(beam.bending_rigidity_y) / rho_a),
        "bending_z": bend * np.sqrt(float(beam.bending_rigidity_z) / rho_a),
    }


@pytest.fixture(scope="module")
def beam():
    return make_beam()


PER_SECTION = (1, 2, 4, 8)  # meshes of 10, 20, 40, 80 elements: h halves each time


@pytest.fixture(scope="module")
def meshes():
    """(beam, modes) of the uniform beam on each mesh of `PER_SECTION`."""
    out = []
    for eps in PER_SECTION:
        beam = make_beam(elements_per_section=eps)
        out.append((beam, all_modes(jnp.ones(beam.n_sections), beam)))
    return out


@pytest.fixture(scope="module")
def fine(meshes):
    """The finest mesh, 10 sections x 8 elements."""
    return meshes[-1]


def test_from_material_gives_the_project_section(beam):
    sc = cj.Scenario()
    np.testing.assert_allclose(beam.mass_per_length, sc.mass_per_length_ref, rtol=1e-15)
    np.testing.assert_allclose(beam.bending_rigidity_z, sc.flexural_rigidity_ref, rtol=1e-15)
    np.testing.assert_allclose(beam.bending_rigidity_y, sc.flexural_rigidity_ref, rtol=1e-15)
    np.testing.assert_allclose(beam.axial_rigidity, sc.youngs_modulus * sc.area_ref, rtol=1e-15)
    shear = sc.youngs_modulus / (2 * 1.33)
    np.testing.assert_allclose(beam.torsional_rigidity, shear * 2 * sc.inertia_ref, rtol=1e-15)
    np.testing.assert_allclose(beam.polar_inertia, 2 * sc.density * sc.inertia_ref, rtol=1e-15)
    assert all(getattr(beam, f).dtype == jnp.float64 for f in ("length", "polar_inertia"))


def test_uniform_cantilever_matches_closed_forms(fine):
    """10 sections x 8 elements against Rao (rod, shaft) and Blevins (bending)."""
    beam, modes = fine
    exact = analytic(beam)
    np.testing.assert_allclose(exact["axial"][0], 392.699, rtol=1e-5)
    np.testing.assert_allclose(exact["torsion"][0], 240.779, rtol=1e-5)
    # Linear elements, consistent mass: omega_h / omega - 1 ~ (k h)^2 / 24 (1.6e-5 for mode 1).
    rod_rtol = np.array([3e-5, 2e-4, 5e-4])
    bend_rtol = np.array([2e-9, 2e-8, 1e-7])  # Hermite: ~ h^4, mode 1 near round-off
    for family, rtol in zip(FAMILIES, (rod_rtol, rod_rtol, bend_rtol, bend_rtol)):
        omega, _ = modes.family(family)
        error = np.abs(np.asarray(omega) / exact[family] - 1)
        assert np.all(error < rtol), (family, error)
        # The FE frequencies bound the exact ones from above (Rayleigh-Ritz, consistent mass).
        assert np.all(np.asarray(omega) > exact[family]), family


def test_frequency_error_converges_at_the_elements_order(meshes):
    """Linear elements with consistent mass converge as h^2, cubic Hermite as h^4."""
    errors = {f: [] for f in FAMILIES}
    for beam, modes in meshes:
        exact = analytic(beam)
        for family in FAMILIES:
            errors[family].append(np.abs(np.asarray(modes.family(family)[0]) / exact[family] - 1))
    for family in FAMILIES:
        e = np.array(errors[family])  # (meshes, modes)
        order = np.log2(e[:-1] / e[1:])  # h halves between meshes
        if family in ("axial", "torsion"):
            assert np.all((1.8 < order) & (order < 2.2)), (family, order)
        else:
            # Bending mode 1 reaches the eigensolver's round-off (~3e-10) at 80 elements.
            assert np.all((3.6 < order[:2, 0]) & (order[:2, 0] < 4.4)), (family, order)
            assert np.all((3.6 < order[:, 1:]) & (order[:, 1:] < 4.4)), (family, order)


def test_bending_z_is_the_planar_model(beam):
    xi = jnp.asarray(np.random.default_rng(7).uniform(0.5, 1.5, beam.n_sections))
    omega_2d, shapes_2d = jax.jit(beam_modes)(xi, cj.Scenario(n_modes=N_MODES))
    modes = all_modes(xi, beam)
    # Two assemblies of the same matrices: omega_1 carries ~3e-12 relative round-off (the
    # stiffness's condition; 3.9e-13 measured between them), so 1e-11, not 1e-12.
    np.testing.assert_allclose(modes.omega_bending_z, omega_2d, rtol=1e-11)
    planar = modes.shapes_bending_z[1:, [1, 5], :].reshape(-1, N_MODES)  # (v, theta_z)
    np.testing.assert_allclose(planar, shapes_2d, rtol=0, atol=1e-10)


def test_the_two_bending_planes_are_degenerate_and_mirror_each_other(beam):
    modes = all_modes(jnp.ones(beam.n_sections), beam)
    np.testing.assert_allclose(modes.omega_bending_y, modes.omega_bending_z, rtol=1e-12)
    y, z = modes.shapes_bending_y, modes.shapes_bending_z
    np.testing.assert_allclose(y[:, 2], z[:, 1], atol=1e-12)  # w = v
    np.testing.assert_allclose(y[:, 4], -z[:, 5], atol=1e-12)  # theta_y = -theta_z


def first_frequencies(xi, beam):
    """omega_1 of each family, in `FAMILIES` order, rad/s."""
    modes = all_modes(xi, beam)
    return jnp.stack([modes.family(f)[0][0] for f in FAMILIES])


@pytest.fixture(scope="module")
def derivatives(beam):
    """omega_1 per family at the uniform design and its Jacobians in (xi, beam), by
    reverse and forward mode: `(omega, (d_xi, d_beam) reverse, (d_xi, d_beam) forward)`."""
    xi = jnp.ones(beam.n_sections)
    reverse = jax.jit(jax.jacrev(first_frequencies, argnums=(0, 1)))(xi, beam)
    forward = jax.jit(jax.jacfwd(first_frequencies, argnums=(0, 1)))(xi, beam)
    return first_frequencies(xi, beam), reverse, forward


def test_first_frequency_gradients_match_finite_differences_at_the_uniform_design(
    beam, derivatives
):
    """At xi = 1 bending_y and bending_z share omega_1, yet each family's gradient exists.

    Central differences with step 3e-4: omega_1 of bending carries ~3e-12 relative
    round-off (the FE stiffness's condition), ~2e-11 / step relative to the gradient in
    the difference quotient, while the truncation error grows as step^2. At step 1e-6 the
    round-off alone is 2e-5 of the gradient; at 3e-4 the total is 1e-7 (axial, torsion:
    6e-8, truncation)."""
    _, (grad, _), (forward, _) = derivatives
    grad = np.asarray(grad)  # (families, sections)
    assert np.all(np.isfinite(grad))
    np.testing.assert_allclose(forward, grad, rtol=1e-9, atol=1e-12)
    xi, step = jnp.ones(beam.n_sections), 3e-4
    f = jax.jit(first_frequencies)
    fd = np.stack(
        [
            (f(xi.at[i].add(step), beam) - f(xi.at[i].add(-step), beam)) / (2 * step)
            for i in range(xi.size)
        ],
        axis=1,
    )
    relative = np.linalg.norm(fd - grad, axis=1) / np.linalg.norm(grad, axis=1)
    assert np.all(relative <= 1e-6), dict(zip(FAMILIES, relative))
    np.testing.assert_allclose(grad[2], grad[3], rtol=1e-9)  # the planes mirror each other
    # A root section carries everything outboard: thickening it raises omega_1.
    assert np.all(grad[:, 0] > 0) and np.all(grad[:, -1] < 0)


def test_gradients_reach_the_beam_fields_at_the_degeneracy(beam, derivatives):
    """omega is proportional to sqrt(rigidity): d omega / d EI_y = omega / (2 EI_y) for
    bending_y, and 0 for bending_z, although both share the frequency."""
    omega, (_, jac), (_, forward) = derivatives
    axial, torsion, bend_y, bend_z = range(4)
    for field, family in (
        ("axial_rigidity", axial),
        ("torsional_rigidity", torsion),
        ("bending_rigidity_y", bend_y),
        ("bending_rigidity_z", bend_z),
    ):
        d = np.asarray(getattr(jac, field))
        np.testing.assert_allclose(getattr(forward, field), d, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(d[family], omega[family] / (2 * getattr(beam, field)), rtol=1e-9)
        others = [i for i in range(4) if i != family]
        np.testing.assert_allclose(d[others], 0.0, atol=1e-15)
    # d omega / d(rho I_p) = -omega / (2 rho I_p), torsion only.
    expected = -omega[torsion] / (2 * beam.polar_inertia)
    np.testing.assert_allclose(jac.polar_inertia[torsion], expected, rtol=1e-9)


def test_jit_matches_eager(beam):
    """Up to omega_1's round-off (~3e-12 relative, the stiffness's condition)."""
    xi = jnp.asarray(np.random.default_rng(3).uniform(0.5, 1.5, beam.n_sections))
    eager = all_modes(xi, beam)
    jitted = jax.jit(all_modes)(xi, beam)
    for a, b in zip(jax.tree.leaves(eager), jax.tree.leaves(jitted)):
        np.testing.assert_allclose(a, b, rtol=1e-10, atol=1e-12)


def test_shapes_have_six_consistent_components(fine):
    """On the uniform beam, whose shapes are smooth: a section's jump in EI kinks dv/dx."""
    beam, modes = fine
    n_el, h = beam.n_elements, float(beam.length) / beam.n_elements
    own = {"axial": [0], "torsion": [3], "bending_y": [2, 4], "bending_z": [1, 5]}
    for family in FAMILIES:
        shapes = np.asarray(modes.family(family)[1])
        assert shapes.shape == (n_el + 1, 6, N_MODES)
        other = [c for c in range(6) if c not in own[family]]
        assert np.all(shapes[:, other] == 0.0), family  # exactly uncoupled
        assert np.all(shapes[0] == 0.0), family  # clamped root
        assert np.all(shapes[-1, own[family][0]] > 0), family  # tip sign convention
    # Slopes: the Hermite interpolant of (v, theta_z) has dv/dx = theta_z at both ends of
    # every element (C1), and theta_z matches the central difference of v to O(h^2);
    # theta_y = -dw/dx likewise.
    _, dn = _hermite(np.array([0.0, 1.0]), h)
    for family, disp, slope, sign in (("bending_z", 1, 5, 1.0), ("bending_y", 2, 4, -1.0)):
        shapes = np.asarray(modes.family(family)[1])
        planar = np.stack([shapes[:, disp], sign * shapes[:, slope]], 1).reshape(-1, N_MODES)
        ends = np.einsum("sd,edm->esm", dn, planar[_element_dofs(n_el)])  # dv/dx at s=0, 1
        np.testing.assert_allclose(ends[:, 0], sign * shapes[:-1, slope], atol=1e-12)
        np.testing.assert_allclose(ends[:, 1], sign * shapes[1:, slope], atol=1e-12)
        difference = (shapes[2:, disp] - shapes[:-2, disp]) / (2 * h)
        scale = np.max(np.abs(shapes[:, slope]), axis=0)
        error = np.abs(difference - sign * shapes[1:-1, slope])
        assert np.all(error < 5e-3 * scale), (family, error.max(axis=0) / scale)


def test_shapes_are_mass_normalised_and_diagonalise_the_stiffness(beam):
    xi = jnp.asarray(np.random.default_rng(11).uniform(0.5, 1.5, beam.n_sections))
    modes = all_modes(xi, beam)
    stiffness, mass = frame_matrices(xi, beam, clamped=False)
    phi = jnp.concatenate([modes.family(f)[1].reshape(-1, N_MODES) for f in FAMILIES], axis=1)
    omega = jnp.concatenate([modes.family(f)[0] for f in FAMILIES])
    np.testing.assert_allclose(phi.T @ mass @ phi, np.eye(4 * N_MODES), atol=1e-11)
    generalized = phi.T @ stiffness @ phi / omega[:, None] / omega[None, :]
    np.testing.assert_allclose(generalized, np.eye(4 * N_MODES), atol=1e-9)


def test_matrices_are_symmetric_and_carry_the_right_mass_and_inertia(beam):
    xi = jnp.asarray(np.random.default_rng(2).uniform(0.5, 1.5, beam.n_sections))
    stiffness, mass = frame_matrices(xi, beam, clamped=False)
    size = 6 * (beam.n_elements + 1)
    assert stiffness.shape == mass.shape == (size, size)
    np.testing.assert_array_equal(stiffness, stiffness.T)
    np.testing.assert_array_equal(mass, mass.T)
    total = float(beam.mass_per_length * beam.length * jnp.mean(xi))
    for c, expected in ((0, total), (1, total), (2, total)):
        ones = np.zeros(size)
        ones[c::6] = 1.0  # rigid translation along a_{c+1}
        np.testing.assert_allclose(ones @ mass @ ones, expected, rtol=1e-13)
        np.testing.assert_allclose(stiffness @ ones, 0.0, atol=1e-9 * float(jnp.max(stiffness)))
    spin = np.zeros(size)
    spin[3::6] = 1.0  # rigid spin about the axis
    rotary = float(beam.polar_inertia * beam.length * jnp.mean(xi))
    np.testing.assert_allclose(spin @ mass @ spin, rotary, rtol=1e-13)
    clamped_k, clamped_m = frame_matrices(xi, beam)
    np.testing.assert_array_equal(clamped_k, stiffness[6:, 6:])
    np.testing.assert_array_equal(clamped_m, mass[6:, 6:])
    assert np.all(np.linalg.eigvalsh(np.asarray(clamped_k)) > 0)


def test_changing_an_input_changes_the_output(beam):
    xi = jnp.ones(beam.n_sections)
    base = all_modes(xi, beam)
    stiffer = eqx.tree_at(lambda b: b.torsional_rigidity, beam, 2 * beam.torsional_rigidity)
    twisted = all_modes(xi, stiffer)
    np.testing.assert_allclose(twisted.omega_torsion, np.sqrt(2) * base.omega_torsion, rtol=1e-12)
    np.testing.assert_allclose(twisted.omega_axial, base.omega_axial, rtol=1e-15)
    np.testing.assert_allclose(twisted.omega_bending_y, base.omega_bending_y, rtol=1e-15)
    # A thicker root section raises the first bending frequency, in both planes.
    thick = all_modes(xi.at[0].set(1.5), beam)
    assert thick.omega_bending_y[0] > base.omega_bending_y[0] * 1.01
    assert thick.omega_bending_z[0] > base.omega_bending_z[0] * 1.01
    # Scaling every section alike scales stiffness and mass alike: no frequency moves.
    scaled = all_modes(2 * xi, beam)
    for family in FAMILIES:
        np.testing.assert_allclose(scaled.family(family)[0], base.family(family)[0], rtol=1e-11)


def test_zero_modes_of_a_family_give_empty_arrays(beam):
    modes = frame_modes(jnp.ones(beam.n_sections), beam, n_axial=0, n_torsion=0, n_bending_y=0)
    assert modes.omega_axial.shape == (0,)
    assert modes.shapes_torsion.shape == (beam.n_elements + 1, 6, 0)
    assert modes.omega_bending_z.shape == (3,)


@pytest.mark.raises_in_jit
def test_bad_inputs_raise_value_errors(beam):
    good = jnp.ones(beam.n_sections)
    with pytest.raises(ValueError, match=r"xi must have shape \(10,\)"):
        frame_modes(jnp.ones(9), beam)
    with pytest.raises(ValueError, match=r"xi must have shape"):
        frame_matrices(jnp.ones((10, 1)), beam)
    for bad in (0.0, -0.5, np.nan):
        with pytest.raises(ValueError, match="finite and positive"):
            frame_modes(good.at[3].set(bad), beam)
    with pytest.raises(
        ValueError, match="FrameBeam.bending_rigidity_y must be finite and positive"
    ):
        FrameBeam(20.0, 0.2, 5e6, -1.0, 1e3, 1e3, 1e-4)
    with pytest.raises(ValueError, match="youngs_modulus must be finite and positive"):
        make_beam(youngs_modulus=-70e9)
    with pytest.raises(ValueError, match="poisson_ratio"):
        make_beam(poisson_ratio=0.6)
    with pytest.raises(ValueError, match="elements_per_section must be an int >= 1"):
        make_beam(elements_per_section=0)
    broken = eqx.tree_at(lambda b: b.polar_inertia, beam, -beam.polar_inertia)
    with pytest.raises(ValueError, match="FrameBeam.polar_inertia"):
        frame_modes(good, broken)
    n_el = beam.n_elements
    with pytest.raises(
        ValueError, match=f"n_bending_y = {2 * n_el + 1} exceeds the {2 * n_el} free"
    ):
        frame_modes(good, beam, n_bending_y=2 * n_el + 1)
    with pytest.raises(ValueError, match=f"n_axial = {n_el + 1} exceeds the {n_el} free"):
        frame_modes(good, beam, n_axial=n_el + 1)
    with pytest.raises(ValueError, match="n_torsion must be an int >= 0"):
        frame_modes(good, beam, n_torsion=-1)
    with pytest.raises(ValueError, match="n_bending_z must be an int"):
        frame_modes(good, beam, n_bending_z=1.5)
    # Under jit the values are unknown at trace time: the check fires at run time.
    with pytest.raises(Exception, match="finite and positive"):
        jax.block_until_ready(jax.jit(frame_modes)(good.at[0].set(-1.0), beam))
