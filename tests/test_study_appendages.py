"""The appendages study on a tiny plan (one mode a plane, one element a section, a tenth of
the manoeuvre, one iteration), run as the studies run: both spacecraft optimized under
their mass targets, flown, and reported, whatever its tiny numbers."""

import json

import numpy as np
import pytest

from experiments.studies import appendages

from .helpers import run_study

pytestmark = pytest.mark.slow  # the study on a Dask client

PLAN = appendages.Plan(
    "test", max_iter=1, points=11, scale=0.1, modes=(1, 1), elements_per_section=1
)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("appendages")
    settings, written = run_study(appendages, folder, PLAN)
    return settings, written, json.loads((folder / "appendages.json").read_text())


def test_both_spacecraft_are_optimized_at_the_same_beam_mass_and_reported(study):
    settings, written, data = study
    assert settings.failures == [] and data["failures"] == []
    names = {p.name for p in written}
    assert {"appendages.json", "appendages.md", "appendages_tips.png"} <= names
    assert set(data["designs"]) == {"appendages", "one-beam"}
    target = data["beam_mass_target"]
    # 2 x 8 m + 12 m of the paper's section (rho A0 = 0.2 kg/m) at the uniform design.
    np.testing.assert_allclose(target, 2800.0 * 7.143e-5 * 28.0, rtol=1e-12)
    for design in data["designs"].values():
        np.testing.assert_allclose(sum(design["mass"].values()), target, rtol=1e-9)
        np.testing.assert_allclose(design["beam_mass"], target, rtol=1e-9)
    assert set(data["designs"]["appendages"]["mass"]) == {"wings", "boom"}
    # One iteration converges nothing: the study states no finding.
    assert data["finding"] is None
    assert "No finding" in (settings.folder / "appendages.md").read_text()
    tips = data["trajectories"]["appendages"]["tip"]
    assert len(tips) == 3 and len(tips[0]) == PLAN.points
    assert min(max(t) for t in tips) > 0  # every appendage's tip moves


def test_the_study_refuses_a_scenario_file(tmp_path):
    import csid_jax as cj
    from experiments.studies._common import StudySettings

    settings = StudySettings(
        folder=tmp_path, scenario=cj.Scenario(), scenario_path=tmp_path / "x.toml"
    )
    with pytest.raises(ValueError, match="takes no --scenario"):
        appendages.check(settings, PLAN)
