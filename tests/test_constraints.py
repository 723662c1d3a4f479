import jax
import jax.numpy as jnp
import numpy as np
import pytest

import csid_jax as cj

pytestmark = pytest.mark.loop  # the development loop (docs/tests.md)


def kkt_residual(y, p, cs):
    """Check the KKT conditions of min |p - y|^2 over the set; returns the worst violation."""
    lower, upper = (float(b) for b in cs.bounds())
    tol = 1e-10
    viol = [max(0.0, lower - p.min()), max(0.0, p.max() - upper)]
    if cs.mass_fixed:
        viol.append(abs(p.sum() - float(cs.area_sum)))
    r = y - p  # = lam * 1 + (multipliers of the active bounds)
    free = (p > lower + tol) & (p < upper - tol)
    lam = r[free].mean() if (cs.mass_fixed and free.any()) else 0.0
    if cs.mass_fixed and free.any():
        viol.append(np.abs(r[free] - lam).max())
    elif not cs.mass_fixed:
        viol.append(np.abs(r[free]).max() if free.any() else 0.0)
    at_low = np.abs(p - lower) <= tol
    at_up = np.abs(p - upper) <= tol
    viol.append(max(0.0, (r[at_low] - lam).max()) if at_low.any() else 0.0)  # pushes below
    viol.append(max(0.0, (lam - r[at_up]).max()) if at_up.any() else 0.0)  # pushes above
    return max(viol)


@pytest.mark.parametrize("label", ["CU", "UC", "CC", "UU"])
def test_projection_satisfies_kkt_on_random_points(label):
    key = jax.random.PRNGKey(42)
    for trial in range(25):
        key, k1, k2 = jax.random.split(key, 3)
        y = jax.random.normal(k1, (10,)) * 0.8 + 1.0
        total = float(jax.random.uniform(k2, (), minval=6.0, maxval=14.0))
        cs = cj.ConstraintSet(label, area_sum=total)
        p = np.asarray(cs.project(y))
        assert kkt_residual(np.asarray(y), p, cs) < 1e-9, (label, trial)
        # Projection is idempotent.
        np.testing.assert_allclose(cs.project(jnp.asarray(p)), p, atol=1e-12)


def test_projection_is_jit_and_vmap_safe():
    cs = cj.ConstraintSet("CC", area_sum=10.0)
    ys = jax.random.normal(jax.random.PRNGKey(0), (7, 10)) + 1.0
    batched = jax.jit(jax.vmap(cs.project))(ys)
    np.testing.assert_allclose(batched.sum(-1), 10.0, atol=1e-12)
    assert float(batched.min()) >= 0.5 and float(batched.max()) <= 1.5


def test_bad_constraint_sets_raise():
    with pytest.raises(ValueError, match="label"):
        cj.ConstraintSet("XX")
    with pytest.raises(ValueError, match="infeasible"):
        cj.ConstraintSet("CC", area_sum=16.0).project(jnp.ones(10))


def weighted_kkt_residual(y, p, cs):
    """The KKT conditions of min |p - y|^2 over l <= p <= u, w . p = area_sum: feasible,
    and y - p = lam w + the active bounds' multipliers (pushing outward); the worst
    violation."""
    lower, upper = (float(b) for b in cs.bounds())
    w = np.asarray(cs.weights)
    tol = 1e-10
    viol = [max(0.0, lower - p.min()), max(0.0, p.max() - upper), abs(w @ p - float(cs.area_sum))]
    r = y - p
    free = (p > lower + tol) & (p < upper - tol)
    assert free.any()
    lam = (r[free] @ w[free]) / (w[free] @ w[free])
    viol.append(np.abs(r[free] - lam * w[free]).max())
    at_low, at_up = np.abs(p - lower) <= tol, np.abs(p - upper) <= tol
    viol.append(max(0.0, (r[at_low] - lam * w[at_low]).max()) if at_low.any() else 0.0)
    viol.append(max(0.0, (lam * w[at_up] - r[at_up]).max()) if at_up.any() else 0.0)
    return max(viol)


@pytest.mark.parametrize("label", ["UC", "CC"])
def test_a_weighted_mass_target_is_an_exact_projection(label):
    """Areas of unequal mass (two appendages' sections): the projection onto the box and
    sum(w xi) = target satisfies the KKT conditions to 1e-10 on random points."""
    rng = np.random.default_rng(7)
    weights = np.concatenate([np.full(5, 0.4), np.full(3, 1.3)])  # kg per unit xi
    for _ in range(25):
        y = rng.normal(1.0, 0.8, 8)
        target = rng.uniform(0.7, 1.3) * weights.sum()
        cs = cj.ConstraintSet(label, area_sum=target, weights=weights)
        p = np.asarray(cs.project(jnp.asarray(y)))
        assert weighted_kkt_residual(y, p, cs) < 1e-10


def test_a_mass_target_in_kg_on_several_appendages():
    beam = cj.Appendage("boom", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), n_sections=2)
    wing = cj.Appendage("wing", mount=(0.0, 1.0, 0.0), axis=(0.0, 1.0, 0.0), beam_length=5.0)
    scenario = cj.AppendageScenario((beam, wing), n_sections=3)
    cs = cj.ConstraintSet.mass_target(scenario, 4.0)
    xi = np.asarray(cs.project(jnp.full(5, 1.4)))
    np.testing.assert_allclose(float(cj.beam_mass(xi, scenario)), 4.0, rtol=1e-13)
    assert np.all((xi >= 0.5) & (xi <= 1.5))
    with pytest.raises(ValueError, match="infeasible"):
        cj.ConstraintSet.mass_target(scenario, 100.0).project(jnp.ones(5))
    with pytest.raises(ValueError, match="weights must be finite and positive"):
        cj.ConstraintSet("CC", weights=[1.0, -1.0])
    with pytest.raises(ValueError, match="'CC' or 'UC'"):
        cj.ConstraintSet.mass_target(scenario, 4.0, label="CU")


def test_a_mass_target_per_block_is_met_by_the_optimizers():
    """Two blocks of areas with their own weighted mass targets (a mass target per
    appendage): the projection meets each block's target, and the two-metric optimizer
    (Gauss-Newton) finds the minimum of |xi - c|^2 over it, which is that projection of c
    (the objective is isotropic in xi)."""
    from .problems import JaxObjective

    weights = (np.full(3, 0.4), np.full(2, 1.3))
    blocks = cj.BlockConstraint(
        [
            cj.ConstraintSet("CC", area_sum=1.1, weights=weights[0]),
            cj.ConstraintSet("CC", area_sum=3.0, weights=weights[1]),
        ],
        (3, 2),
    )
    center = jnp.array([1.4, 0.6, 1.2, 0.7, 1.45])
    expected = np.asarray(blocks.project(center))
    assert (
        abs(weights[0] @ expected[:3] - 1.1) < 1e-12
        and abs(weights[1] @ expected[3:] - 3.0) < 1e-12
    )
    layout = cj.DesignLayout(5, gain_names=("G",), gain_units=("-",))
    objective = JaxObjective(
        lambda z: jnp.sum((z[:5] - center) ** 2) + (z[5] - 0.3) ** 2, layout, "block quadratic"
    )
    problem = cj.Problem(objective, blocks)
    record = cj.minimize(
        problem, cj.ProjectedGaussNewton(), np.concatenate([np.ones(5), [0.0]]), gtol=1e-10
    )
    xi = record.xi
    np.testing.assert_allclose(xi, expected, atol=1e-8)
    assert abs(weights[0] @ xi[:3] - 1.1) < 1e-10 and abs(weights[1] @ xi[3:] - 3.0) < 1e-10
    with pytest.raises(ValueError, match="same box"):
        cj.BlockConstraint([cj.ConstraintSet("CC"), cj.ConstraintSet("UC")], (3, 2))


def test_mass_targets_of_an_appendage_scenario():
    wing = dict(mount=(0.0, 1.0, 0.0), axis=(0.0, 1.0, 0.0), areas="wings", beam_length=5.0)
    scenario = cj.AppendageScenario(
        (
            cj.Appendage("w+", **wing),
            cj.Appendage("w-", **{**wing, "mount": (0.0, -1.0, 0.0), "axis": (0.0, -1.0, 0.0)}),
            cj.Appendage("boom", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0), n_sections=2),
        ),
        n_sections=3,
    )
    constraint = cj.mass_targets(scenario, {"wings": 2.2, "boom": 3.5})
    xi = np.asarray(constraint.project(jnp.full(5, 1.2)))
    rho_a = 2800.0 * 7.143e-5
    np.testing.assert_allclose(2 * rho_a * 5.0 / 3 * xi[:3].sum(), 2.2, rtol=1e-12)
    np.testing.assert_allclose(rho_a * 20.0 / 2 * xi[3:].sum(), 3.5, rtol=1e-12)
    free_boom = cj.mass_targets(scenario, {"wings": 2.2})
    np.testing.assert_allclose(np.asarray(free_boom.project(jnp.full(5, 1.2)))[3:], 1.2)
    with pytest.raises(ValueError, match="unknown area set"):
        cj.mass_targets(scenario, {"wing": 1.0})
