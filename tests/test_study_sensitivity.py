"""The sensitivity study: its implicit-function-theorem derivatives on a box-constrained
quadratic whose optimum is known in closed form, checked against re-optimizing it with the
study's optimizer; and the whole study on a small plan on an in-process Dask client."""

import json

import numpy as np
import pytest

import csid_jax as cj
from experiments.studies import sensitivity as study

from .helpers import run_study
from .problems import ACTIVE, C0, C1, FREE, SENSITIVITY_LAYOUT, Z_STAR, A
from .problems import sensitivity_quadratic as quadratic_problem

pytestmark = pytest.mark.slow  # the study on a Dask client


def closed_form_dz_ds():
    """The free part solves A_FF (z_F - c_F) + A_FA (z_A - c_A) = 0 with z_A fixed."""
    dz = np.zeros(len(Z_STAR))
    dz[FREE] = C1[FREE] + np.linalg.solve(
        A[np.ix_(FREE, FREE)], A[np.ix_(FREE, ACTIVE)] @ C1[ACTIVE]
    )
    return dz


def test_ift_matches_closed_form_and_reoptimization():
    g = A @ (Z_STAR - C0)
    sets = study.free_set(Z_STAR, g, SENSITIVITY_LAYOUT.n_sections, 0.5, 1.5)
    assert sets["free"] == FREE and sets["active"] == ACTIVE
    assert sets["margin"] == pytest.approx(2.0)
    ift = study.implicit_derivatives(A[:, FREE], (-A @ C1)[:, None], sets["free"], sets["active"])
    dz = ift["dz_ds"][:, 0]
    np.testing.assert_allclose(dz, closed_form_dz_ds(), rtol=1e-12, atol=1e-14)
    assert ift["h_symmetry"] < 1e-14
    # Re-optimize at s = +-h from z* with the study's optimizer; central difference.
    h = study.STEP
    optima = []
    for s in (h, -h):
        record = cj.minimize(
            quadratic_problem(s), cj.ProjectedGaussNewton(), Z_STAR, gtol=1e-12, max_iter=50
        )
        assert record["reason"] == cj.StopReason.GRADIENT_TOLERANCE
        optima.append(np.asarray(record["state"]["z"]))
    fd = (optima[0] - optima[1]) / (2 * h)
    rows = study.compare(dz[FREE], fd[FREE], np.full(len(FREE), 1e-9))
    assert [r["verdict"] for r in rows] == ["agree"] * len(FREE)
    assert max(r["rel_diff"] for r in rows) < 1e-6  # J is quadratic: the difference is exact
    np.testing.assert_array_equal(optima[0][ACTIVE], Z_STAR[ACTIVE])  # the active set holds
    # The verdicts can fail: a 10 % error disagrees, a tiny value is below resolution, a
    # 20 % difference smaller than the resolution is only "within resolution".
    bad = study.compare([1.0, 1e-8, 1e-3], [1.1, -1e-8, 1.2e-3], [1e-6, 1e-6, 5e-4])
    assert [r["verdict"] for r in bad] == ["DISAGREE", "below resolution", "within resolution"]


# The tests' plan: a 40 s horizon, a cheaper solver, loose tolerances, a one-mode model;
# case 1 and one parameter. Its numbers mean nothing; it runs every code path.
SMALL = {
    "t_final": 40.0,
    "slew_time": 30.0,
    "solver": "tsit5",
    "rtol": 1e-6,
    "atol": 1e-6,
    "n_modes": 1,
    "elements_per_section": 1,
    "geometric_stiffening": False,
    "eta0": [0.0],
    "eta_rate0": [0.0],
}
PLAN = study.Plan(
    "test",
    ("1",),
    ("slew_time",),
    gtol=1e-4,
    reopt_gtol=1e-4,
    max_iter=10,
    reopt_max_iter=3,
    overrides=SMALL,
)


def test_the_study_on_a_small_plan_writes_its_outputs(tmp_path):
    settings, written = run_study(study, tmp_path / "sensitivity", PLAN)
    names = sorted(p.name for p in written)
    assert names == ["sensitivity.json", "sensitivity.md", "sensitivity_normalized.png"]
    data = json.loads((settings.folder / "sensitivity.json").read_text())
    case = data["cases"]["1"]
    gains = list(cj.Scenario().design.gain_names)
    assert case["free"][-len(gains) :] == gains
    assert case["h_symmetry"] < 1e-6  # forward over the discrete adjoint: a symmetric Hessian
    # (The smoke optimum is not converged: H_FF need not be positive definite there.)
    np.testing.assert_allclose(
        case["h_ff_eigenvalues"], np.linalg.eigvalsh(case["h_ff"]), rtol=1e-10
    )
    entry = case["parameters"]["slew_time"]
    assert np.all(np.isfinite(entry["normalized"])) and entry["check"] is not None
    verdicts = {"agree", "DISAGREE", "within resolution", "below resolution"}
    assert [r["variable"] for r in entry["check"]["rows"]] == case["free"]
    assert all(r["verdict"] in verdicts and np.isfinite(r["fd"]) for r in entry["check"]["rows"])
    assert (
        "### Sensitivity of the optimal design" in (settings.folder / "sensitivity.md").read_text()
    )
