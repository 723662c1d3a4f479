"""The appendages study's pieces, without its optimizations (their end-to-end run costs CI
five minutes; `python -m experiments.studies appendages --quick` runs it): its two
spacecraft carry the same beam mass, its mass shares sum to it, it states a finding only
from converged runs, and it refuses a scenario file."""

import numpy as np
import pytest

import csid_jax as cj
from experiments.studies import appendages

pytestmark = pytest.mark.loop

PLAN = appendages.Plan(
    "test", max_iter=1, points=11, scale=0.1, modes=(1, 1), elements_per_section=1
)


def test_both_spacecraft_carry_the_same_beam_mass():
    craft = appendages.spacecraft(PLAN)
    assert isinstance(craft["appendages"], cj.AppendageScenario)
    assert [a.name for a in craft["appendages"].appendages] == ["wing+", "wing-", "boom"]
    # 2 x 8 m + 12 m, and one 28 m beam, of the paper's section (rho A0 = 0.2 kg/m).
    expected = 2800.0 * 7.143e-5 * 28.0
    for name, scenario in craft.items():
        shares = appendages.mass_shares(scenario, np.ones(scenario.design.n_sections))
        np.testing.assert_allclose(sum(shares.values()), expected, rtol=1e-12)
    shares = appendages.mass_shares(craft["appendages"], np.ones(9))
    np.testing.assert_allclose(shares["wings"] / shares["boom"], 16.0 / 12.0, rtol=1e-12)


def test_a_finding_only_from_converged_runs():
    design = {
        "Jf": 2.0,
        "mass": {"wings": 3.0, "boom": 2.6},
        "mass_uniform": {"wings": 3.2, "boom": 2.4},
    }
    data = {
        "designs": {
            "appendages": {**design, "converged": True},
            "one-beam": {"Jf": 2.5, "mass": {"beam": 5.6}, "converged": False},
        }
    }
    assert appendages._finding(data) is None
    data["designs"]["one-beam"]["converged"] = True
    finding = appendages._finding(data)
    assert "53.6 %" in finding and "-20.0%" in finding


def test_the_study_refuses_a_scenario_file(tmp_path):
    from experiments.studies._common import StudySettings

    settings = StudySettings(
        folder=tmp_path, scenario=cj.Scenario(), scenario_path=tmp_path / "x.toml"
    )
    with pytest.raises(ValueError, match="takes no --scenario"):
        appendages.check(settings, PLAN)
