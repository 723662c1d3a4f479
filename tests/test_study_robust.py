"""The robust study on a tiny plan, run as the studies run (Dask tasks, then outputs): its
runs must optimize the objectives they name, and its statistics must be those of the
fresh samples it flew, whatever its tiny numbers."""

import json

import numpy as np
import pytest

import csid_jax as cj
from experiments.engine.tasks import Store, robust_objective
from experiments.studies import robust

from .helpers import SHORT_MANOEUVRE, run_study

pytestmark = pytest.mark.slow  # the study on a Dask client

# One case, 2 and 4 samples, one iteration, 6 fresh samples in two tasks, short trajectories.
PLAN = robust.Plan("test", cases=("1",), n_samples=2, n_fresh=6, batch=3, max_iter=1, points=21)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("robust")
    settings, written = run_study(robust, folder, PLAN, cj.Scenario(**SHORT_MANOEUVRE))
    return settings, written, json.loads((folder / "robust.json").read_text())


def test_outputs_name_every_design(study):
    settings, written, data = study
    assert settings.failures == [] and data["failures"] == []
    names = {p.name for p in written}
    assert {"robust.json", "robust.md", "robust_hist_case1.png", "robust_areas_case1.png"} <= names
    designs = data["cases"]["1"]["designs"]
    assert set(designs) == {
        "case1-nominal",
        "case1-mean-N2",
        "case1-mean-N4",
        "case1-mean-2std-N2",
        "case1-mean-2std-N4",
    }
    markdown = (settings.folder / "robust.md").read_text()
    assert "| mean + 2 std | 2 |" in markdown and "| nominal | - |" in markdown
    assert set(data["sample_size_check"]) == {"mean", "mean-2std"}


def test_the_runs_optimize_the_robust_objectives_they_name(study):
    """Each robust run's record starts at its statistic of J over its own samples."""
    settings, _, data = study
    runs = Store(settings.folder / "runs")
    nominal = runs.read("case1-nominal")
    assert nominal.run.robust is None
    for key, kind in (("case1-mean-N2", "mean"), ("case1-mean-2std-N4", "mean_std")):
        result = runs.read(key)
        assert result.run.robust["statistic"]["kind"] == kind
        scenario = cj.scenario_from_mapping(result.run.scenario)
        objective = robust_objective(scenario, result.run.robust)
        gamma0 = np.asarray(result.run.gamma0)
        values = [
            cj.performance_index(gamma0, objective.samples.scenario(scenario, row))
            for row in objective.samples.values
        ]
        expected = np.mean(values) + (2.0 * np.std(values, ddof=1) if kind == "mean_std" else 0.0)
        assert result.final["J0"] == pytest.approx(expected, rel=1e-10)
        assert objective.samples.n == int(key.rsplit("N", 1)[1])


def test_the_statistics_are_those_of_the_fresh_samples(study):
    _, _, data = study
    entry = data["cases"]["1"]
    for key, design in entry["designs"].items():
        J = np.array(data["fresh_J"][key])
        assert J.size == PLAN.n_fresh and design["fresh"]["failed"] == 0
        assert design["fresh"]["J_mean"] == pytest.approx(np.mean(J), rel=1e-12)
        assert design["fresh"]["J_p95"] == pytest.approx(np.percentile(J, 95), rel=1e-12)
        assert 0.0 <= design["fresh"]["exceedance_rate"] <= 1.0
        # The fresh samples are not the optimization's: the spacecraft differ, so J does.
        assert np.std(J) > 0
    nominal = entry["designs"]["case1-nominal"]
    assert entry["bound_m"] == pytest.approx(
        robust.BOUND_MARGIN * nominal["peak_nominal"], rel=1e-12
    )
    assert nominal["price_nominal_J"] == 0.0
