"""The slew3d study on a tiny plan, run as the studies run (Dask tasks, then outputs): its
manoeuvres, cross-flights and tables must be consistent, whatever its tiny numbers."""

import json

import numpy as np
import pytest

import csid_jax as cj
from experiments.engine.tasks import Store
from experiments.studies import slew3d

from .helpers import SHORT_MANOEUVRE, run_study

pytestmark = pytest.mark.slow  # the study on a Dask client

# Two manoeuvres, one iteration each, short trajectories: every code path.
PLAN = slew3d.Plan("test", manoeuvres=("in-plane", "out-of-plane"), max_iter=1, points=11)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("slew3d")
    settings, written = run_study(slew3d, folder, PLAN, cj.Scenario(**SHORT_MANOEUVRE))
    return settings, written, json.loads((folder / "slew3d.json").read_text())


def test_outputs_name_every_manoeuvre_and_the_planar_case(study):
    settings, written, data = study
    assert settings.failures == [] and data["failures"] == []
    names = {p.name for p in written}
    assert {"slew3d.json", "slew3d.md", "slew3d_areas.png", "slew3d_tip_out-of-plane.png"} <= names
    assert set(data["designs"]) == {"in-plane", "out-of-plane", "planar"}
    markdown = (settings.folder / "slew3d.md").read_text()
    for name in data["designs"]:
        assert f"| {name} |" in markdown


def test_the_runs_fly_the_3d_model_with_their_axes(study):
    settings, _, data = study
    runs = Store(settings.folder / "runs")
    for name in PLAN.manoeuvres:
        scenario = runs.read(f"case1-{name}").run.scenario
        assert scenario["model"] == "spatial"
        assert scenario["slew_axis"] == slew3d.MANOEUVRES[name]["slew_axis"]
    assert "model" not in runs.read("case1-planar").run.scenario


def test_the_in_plane_slew_starts_where_the_planar_case_starts(study):
    """At the same start design the in-plane slew's J in the 3-D model is the planar J
    (the 3-D model's planar reduction, to the integrator's tolerance)."""
    _, _, data = study
    assert data["designs"]["in-plane"]["J0"] == pytest.approx(
        data["designs"]["planar"]["J0"], rel=1e-8
    )


def test_the_out_of_plane_slew_bends_the_beam_out_of_plane(study):
    _, _, data = study
    tr = data["trajectories"]["out-of-plane"]
    assert np.max(np.abs(tr["w"])) > 10 * np.max(np.abs(tr["v"]))
    tr = data["trajectories"]["in-plane"]
    assert np.max(np.abs(tr["w"])) < 1e-12 < np.max(np.abs(tr["v"]))
    # the planar optimum is flown on both manoeuvres
    assert set(data["planar_design_penalty"]) == set(PLAN.manoeuvres)
