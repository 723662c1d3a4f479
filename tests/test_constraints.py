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
