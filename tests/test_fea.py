import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

pytestmark = pytest.mark.loop  # the development loop (docs/tests.md)

BETA_L = np.array([1.875104068711961, 4.694091132974175, 7.854757438237613])


def analytic_omega(sc):
    ei = float(sc.youngs_modulus * sc.inertia_ref)
    rho_a = float(sc.density * sc.area_ref)
    return BETA_L**2 * np.sqrt(ei / (rho_a * float(sc.beam_length) ** 4))


def test_uniform_cantilever_matches_euler_bernoulli(nominal):
    omega, _ = cj.beam_modes(jnp.ones(nominal.n_sections), nominal)
    np.testing.assert_allclose(omega, analytic_omega(nominal), rtol=2e-5)
    np.testing.assert_allclose(omega, [0.6215, 3.895, 10.907], rtol=1e-3)


def test_frequency_error_converges_at_fourth_order():
    sizes, errors = [], []
    for per_section in (1, 2, 4, 8):
        sc = cj.Scenario(elements_per_section=per_section)
        omega, _ = cj.beam_modes(jnp.ones(sc.n_sections), sc)
        errors.append(np.abs(np.asarray(omega) / analytic_omega(sc) - 1))
        sizes.append(1.0 / sc.n_elements)
    errors = np.array(errors)
    for mode in range(3):
        # Mode 1 on the finest mesh sits at the eigensolver's round-off (~1e-8), skip it.
        keep = slice(0, 3) if mode == 0 else slice(0, 4)
        slope = np.polyfit(np.log(sizes[keep]), np.log(errors[keep, mode]), 1)[0]
        assert 3.7 < slope < 4.3, (mode, slope, errors[:, mode])
    assert np.all(np.diff(errors[:, 2]) < 0)


@pytest.mark.parametrize("seed", [0, 1])
def test_matrices_symmetric_positive_definite_with_right_mass(nominal, seed):
    xi = jax.random.uniform(jax.random.PRNGKey(seed), (10,), minval=0.5, maxval=1.5)
    k, m = cj.assemble(xi, nominal)
    for a in (k, m):
        np.testing.assert_allclose(a, a.T, atol=1e-12 * float(jnp.max(jnp.abs(a))))
        assert float(jnp.min(jnp.linalg.eigvalsh(a))) > 0
    expected = float(nominal.density * nominal.area_ref * nominal.beam_length * jnp.sum(xi) / 10)
    _, m_free = cj.assemble(xi, nominal, clamped=False)
    translation = jnp.zeros(m_free.shape[0]).at[::2].set(1.0)  # w = 1, w' = 0 everywhere
    np.testing.assert_allclose(translation @ m_free @ translation, expected, rtol=1e-12)
    np.testing.assert_allclose(cj.beam_mass(xi, nominal), expected, rtol=1e-12)
    model = cj.beam_model(xi, nominal)
    np.testing.assert_allclose(model.mass, expected, rtol=1e-12)
    # The quadrature keeps the modes mass-orthonormal.
    gram = jnp.einsum("p,pi,pj->ij", model.point_mass, model.point_shape, model.point_shape)
    np.testing.assert_allclose(gram, np.eye(3), atol=1e-10)
    assert np.all(np.asarray(model.tip_shape) > 0)


def test_uniform_stiffening_matches_independent_integral(nominal):
    """G(L)_11 = int (dPsi_1/dx)^2 dx, here by a fine midpoint rule on the Hermite field."""
    _, shapes = cj.beam_modes(jnp.ones(nominal.n_sections), nominal)
    model = cj.beam_model(jnp.ones(nominal.n_sections), nominal)
    full = np.concatenate([np.zeros((2, 3)), np.asarray(shapes)])
    h = 1.0
    s = (np.arange(2000) + 0.5) / 2000
    dn = np.stack(
        [(-6 * s + 6 * s**2) / h, 1 - 4 * s + 3 * s**2, (6 * s - 6 * s**2) / h, -2 * s + 3 * s**2],
        -1,
    )
    total = np.zeros((3, 3))
    for e in range(20):
        slope = dn @ full[2 * e : 2 * e + 4]
        total += slope.T @ slope * h / 2000
    np.testing.assert_allclose(model.tip_stiffening, total, rtol=1e-6)


def test_modes_depend_on_areas_and_are_differentiable(nominal):
    xi = jnp.linspace(1.4, 0.6, nominal.n_sections)

    def omega_fn(x):
        return cj.beam_modes(x, nominal)[0]

    jac = jax.jacrev(omega_fn)(xi)
    for i in (0, nominal.n_sections // 2 - 1, nominal.n_sections - 1):
        # The eigensolver's round-off (~1e-13 rad/s) limits the step: Richardson-
        # extrapolated central differences at h = 2e-3 and 1e-3 instead.
        d = [
            (omega_fn(xi.at[i].add(h)) - omega_fn(xi.at[i].add(-h))) / (2 * h) for h in (2e-3, 1e-3)
        ]
        fd = (4 * d[1] - d[0]) / 3
        np.testing.assert_allclose(jac[:, i], fd, rtol=1e-6, atol=1e-9)
    # Stiffness and mass scale together: uniform xi leaves omega unchanged.
    uniform = jnp.ones(nominal.n_sections)
    np.testing.assert_allclose(omega_fn(2 * uniform), omega_fn(uniform), rtol=1e-11)
    assert float(jnp.abs(jac).max()) > 1e-3


def test_bad_areas_shape_raises(nominal):
    with pytest.raises(ValueError, match="xi must have shape"):
        cj.beam_modes(jnp.ones(nominal.n_sections - 1), nominal)
