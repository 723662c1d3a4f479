"""paper-check: the published points, the weight fit and the ordering test."""

import numpy as np
import pytest

from experiments.studies import paper_check

from .helpers import run_study

pytestmark = pytest.mark.slow  # the study on a Dask client

# The first four published points on a short horizon: every code path, quickly.
PLAN = paper_check.Plan("test", points=4, overrides={"t_final": 30.0, "slew_time": 20.0})


def test_the_fit_recovers_known_weights_and_flags_an_impossible_ordering():
    # Synthetic integrals: the published J made from known weights are fitted back exactly.
    weights = np.array([800.0, 50.0, 2700.0])
    rng = np.random.default_rng(0)
    values = [
        {"Q": q, "R": r, "S": s, "beam_mass": 4.0, "succeeded": True}
        for q, r, s in rng.uniform(0.01, 1.0, (6, 3))
    ]
    points = [
        {
            "label": str(i),
            "a": 0.1,
            "integrals": True,
            "J": 0.4 + 0.5 * float(weights @ [v["Q"], v["R"], v["S"]]),
        }
        for i, v in enumerate(values)
    ]
    fit = paper_check.fit_weights(points, values)
    np.testing.assert_allclose([fit["w_q"], fit["w_r"], fit["w_s"]], weights, rtol=1e-9)
    assert fit["rms_relative_residual"] < 1e-12
    # A point published above another whose every term it undercuts cannot be reached.
    smaller = {"Q": 0.01, "R": 0.01, "S": 0.01, "beam_mass": 4.0, "succeeded": True}
    points.append(
        {"label": "impossible", "a": 0.1, "integrals": True, "J": 10 * max(p["J"] for p in points)}
    )
    values.append(smaller)
    both = {"feedback": values, "total": values}
    conflicts = paper_check.ordering_conflicts(points, both)
    assert conflicts and all(i == len(points) - 1 for i, _ in conflicts)
    assert not paper_check.ordering_conflicts(
        points[:-1], {"feedback": values[:-1], "total": values[:-1]}
    )


def test_the_study_on_a_small_plan_writes_its_outputs(tmp_path):
    settings, written = run_study(paper_check, tmp_path, PLAN)
    assert {p.name for p in written} == {
        "paper_check.json",
        "paper_check.md",
        "paper_check_fit.png",
    }
    text = (tmp_path / "paper_check.md").read_text()
    assert "Table 2 uniform (case 1 J0)" in text and "**Verdict:**" in text
    assert settings.failures == []
