"""The two examples of docs/extending.md, run as they stand there, on their quadratic
stand-in for J (no simulation): a custom optimizer reaches the known constrained minimum,
a custom constraint set keeps every iterate feasible and holds at the minimum."""

import json
import re
from pathlib import Path

import equinox as eqx
import numpy as np
import pytest

import csid_jax

pytestmark = pytest.mark.loop  # the development loop (docs/tests.md)

PAGE = Path(__file__).resolve().parents[1] / "docs" / "extending.md"


def _examples() -> list[str]:
    blocks = re.findall(r"^```python\n(.*?)^```", PAGE.read_text(), re.S | re.M)
    assert len(blocks) == 2, f"expected the optimizer and the constraint examples in {PAGE}"
    return blocks


def _run(code: str) -> dict:
    namespace = {"__name__": "extending_example"}
    exec(compile(code, str(PAGE), "exec"), namespace)
    return namespace


@pytest.fixture(scope="module")
def optimizer_example():
    return _run(_examples()[0])


@pytest.fixture(scope="module")
def constraint_example():
    return _run(_examples()[1])


def test_custom_optimizer_reaches_the_constrained_minimum(optimizer_example):
    ns = optimizer_example
    record, problem, c = ns["record"], ns["problem"], ns["c"]
    assert record["reason"] == csid_jax.StopReason.GRADIENT_TOLERANCE
    assert record["optimizer"] == "halving-projected-gradient"
    # 1/2 |z - c|^2 over a convex set is least at the projection of c.
    optimum = problem.project(c)
    z = np.array(record["state"]["z"])
    np.testing.assert_allclose(z, optimum, atol=1e-7)
    assert record["state"]["f"] == pytest.approx(0.5 * np.sum((optimum - c) ** 2), abs=1e-12)
    xi = z[: problem.n_sections]
    assert xi.sum() == pytest.approx(10.0, abs=1e-9)
    assert xi.min() >= 0.5 - 1e-12 and xi.max() <= 1.5 + 1e-12
    # The record is plain JSON and resumes: a larger budget from a saved mid-run record.
    partial = csid_jax.minimize(
        problem, ns["HalvingProjectedGradient"](), ns["z0"], max_iter=5, gtol=1e-8
    )
    assert partial["reason"] == csid_jax.StopReason.ITERATION_LIMIT
    resumed = csid_jax.minimize(
        problem,
        ns["HalvingProjectedGradient"](),
        state=json.loads(json.dumps(partial)),
        max_iter=100,
        gtol=1e-8,
    )
    assert resumed["reason"] == csid_jax.StopReason.GRADIENT_TOLERANCE
    assert resumed["state"]["z"] == record["state"]["z"]


def test_custom_constraint_is_an_exact_projection_and_stays_feasible(constraint_example):
    ns = constraint_example
    record, problem, c = ns["record"], ns["problem"], ns["c"]
    ceiling = problem.constraint
    n = problem.n_sections

    def feasible(xi, tol=1e-9):
        return xi.min() >= 0.5 - tol and xi.max() <= 1.5 + tol and xi.sum() <= ceiling.budget + tol

    assert record["reason"] == csid_jax.StopReason.GRADIENT_TOLERANCE
    assert all(feasible(np.array(h["z"])[:n]) for h in record["history"])
    optimum = problem.project(c)
    np.testing.assert_allclose(np.array(record["state"]["z"]), optimum, atol=1e-7)
    assert optimum[:n].sum() == pytest.approx(ceiling.budget, abs=1e-9)  # the ceiling is active
    # Exact Euclidean projection: idempotent, and (x - P x).(y - P x) <= 0 for feasible y.
    project = eqx.filter_jit(lambda constraint, xi: constraint.project(xi))
    rng = np.random.default_rng(0)
    for _ in range(20):
        x = rng.uniform(0.0, 2.5, n)
        px = np.asarray(project(ceiling, x))
        assert feasible(px)
        np.testing.assert_allclose(np.asarray(project(ceiling, px)), px, atol=1e-12)
        for y in (np.full(n, 0.5), np.clip(rng.uniform(0.5, 1.5, n), 0.5, 1.5)):
            y = y if y.sum() <= ceiling.budget else np.asarray(project(ceiling, y))
            assert float((x - px) @ (y - px)) <= 1e-10
    # Within the budget it is just the box.
    inside = np.linspace(0.4, 1.6, n)
    np.testing.assert_allclose(np.asarray(project(ceiling, inside)), np.clip(inside, 0.5, 1.5))
    # The same problem with an optimizer that uses project() alone.
    spg = csid_jax.minimize(
        problem, csid_jax.SpectralProjectedGradient(), ns["z0"], max_iter=100, gtol=1e-8
    )
    assert spg["reason"] == csid_jax.StopReason.GRADIENT_TOLERANCE
    assert all(feasible(np.array(h["z"])[:n]) for h in spg["history"])
    np.testing.assert_allclose(np.array(spg["state"]["z"]), optimum, atol=1e-7)
