"""The orbit study on a tiny plan, run as the studies run (Dask tasks, then outputs):
its worlds, weights and cross-flights must be consistent, whatever its tiny numbers."""

import json
from pathlib import Path

import numpy as np
import pytest

import csid_jax as cj
from experiments.engine.tasks import Store
from experiments.studies import orbit

from .helpers import run_study

pytestmark = pytest.mark.slow  # the study on a Dask client

# Two short slews, both cases, two iterations: every code path, numbers that mean nothing.
PLAN = orbit.Plan("test", slew_times=(4.0, 8.0), cases=("1", "10"), max_iter=2)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("orbit")
    settings, written = run_study(orbit, folder, PLAN)
    return settings, written, json.loads((folder / "orbit.json").read_text())


def test_outputs_exist_and_name_every_slew_time(study):
    settings, written, data = study
    assert settings.failures == [] and data["failures"] == []
    names = {p.name for p in written}
    assert {"orbit.json", "orbit.md", "orbit_design_difference.png"} <= names
    assert (settings.folder / "orbit_design_difference.png").stat().st_size > 1000
    markdown = (settings.folder / "orbit.md").read_text()
    assert data["slew_times"] == list(PLAN.slew_times) and data["mode"] == "test"
    for t_m in data["slew_times"]:
        assert f"| {t_m:g} |" in markdown
    assert "recalibrated on the uniform start in orbit" in markdown
    # Every (t_m, case) pair is compared; 2 cases x 2 worlds optimized at each t_m.
    assert len(data["comparisons"]) == 2 * len(data["slew_times"])
    assert len(data["runs"]) == 4 * len(data["slew_times"])


def test_worlds_share_the_weights_and_differ_only_in_mu(study):
    settings, _, data = study
    runs = Store(settings.folder / "runs")
    for t_m in data["slew_times"]:
        for case, a in orbit.CASES.items():
            with_orbit = runs.read(f"case{case}-tm{t_m:g}-orbit").run.scenario
            without = runs.read(f"case{case}-tm{t_m:g}-no-orbit").run.scenario
            assert without["mu"] == 0.0 and with_orbit["mu"] == pytest.approx(
                float(cj.Scenario().mu)
            )
            assert {k for k in with_orbit if with_orbit[k] != without[k]} == {"mu"}
            assert with_orbit["slew_time"] == t_m and with_orbit["t_final"] == 3 * t_m
            assert with_orbit["mass_weight"] == a


def test_weights_recalibrated_on_the_uniform_start(study):
    _, _, data = study
    for p in data["physics"]:
        # J0 of case 1 in orbit is the calibration target (uniform start, inside the box);
        # case 10 adds a M_B of the uniform beam.
        j0 = data["runs"][f"case1-tm{p['t_m']:g}-orbit"]["J0"]
        assert j0 == pytest.approx(111.73, rel=1e-6)
        uniform_mass = float(cj.beam_mass(np.ones(cj.Scenario().n_sections), cj.Scenario()))
        assert data["runs"][f"case10-tm{p['t_m']:g}-orbit"]["J0"] == pytest.approx(
            111.73 + 0.1 * uniform_mass, rel=1e-6
        )
        # T* ~ 1/t_m^2, the gravity-gradient scale independent of t_m.
        t_star = float(
            cj.reference_torque_amplitude(cj.Scenario(slew_time=p["t_m"], t_final=3 * p["t_m"]))
        )
        assert p["T_star"] == pytest.approx(t_star)
        n2 = float(cj.Scenario().mu) / float(cj.Scenario().orbit_radius) ** 3
        assert p["T_gg"] == pytest.approx(1.5 * n2 * (p["I_star"] - 130.0))
    ratios = [p["T_gg_over_T_star"] for p in data["physics"]]
    assert ratios[1] == pytest.approx(
        ratios[0] * (data["slew_times"][1] / data["slew_times"][0]) ** 2
    )


def test_slew_physics_of_a_design_reference_scenario(monkeypatch):
    """reference = "design" (a scenario file's default) takes T* of the uniform beam's own
    rigid spacecraft; the calibration, not under test here, is skipped."""
    monkeypatch.setattr(cj, "calibrate_weights", lambda scenario, gamma: scenario)
    scenario = cj.Scenario(reference="design")
    p = orbit.slew_physics({"scenario": cj.scenario_to_mapping(scenario)})
    assert p["T_star"] == pytest.approx(
        4 * float(scenario.slew_angle) * p["I_star"] / 60.0**2, rel=1e-12
    )


def test_cross_flights_are_consistent(study):
    _, _, data = study
    for r in data["comparisons"]:
        # A design flown in its own world gives its optimizer's J back.
        assert r["own_J_mismatch_rel"] < 1e-8
        assert r["cost_of_ignoring_orbit"] == pytest.approx(
            r["J_orbit_of_no_orbit_design"] - r["J_orbit_of_orbit_design"]
        )
        assert r["differs"] == (r["largest_relative_difference"] > orbit.THRESHOLD)
        for flights in r["flights"].values():
            for flight in flights.values():
                assert flight["succeeded"]


def test_a_rerun_reuses_every_run_and_simulation(study):
    settings, _, data = study
    saved = [*(settings.folder / "runs").glob("*.json"), settings.folder / "values.json"]
    before = {p: p.stat().st_mtime_ns for p in saved}
    assert len(before) == 4 * len(PLAN.slew_times) + 1
    run_study(orbit, settings.folder, PLAN)
    assert {p: p.stat().st_mtime_ns for p in saved} == before  # nothing computed, nothing written
    again = json.loads((settings.folder / "orbit.json").read_text())
    assert again["comparisons"] == data["comparisons"] and again["runs"] == data["runs"]


def test_compare_measures_areas_absolute_and_gains_relative():
    xi = np.ones(cj.Scenario().n_sections)
    gains = np.array([1.5, 15.0, 0.035, 0.35])
    moved = xi.copy()
    moved[3] = 1.004
    row = orbit.compare(xi, gains, moved, gains * [1, 1, 1.02, 1])
    assert row["max_dxi_abs"] == pytest.approx(0.004) and row["max_dxi_abs_section"] == 4
    assert row["max_dG_rel"] == pytest.approx(0.02) and row["max_dG_rel_gain"] == "G3"
    assert row["differs"]
    assert not orbit.compare(xi, gains, moved, gains)["differs"]


FULL = Path(__file__).parent.parent / "docs" / "studies" / "orbit" / "orbit.json"


@pytest.mark.skipif(not FULL.exists(), reason="no full orbit run in docs/studies/orbit/")
def test_the_full_runs_comparisons_in_the_docs():
    """The converged comparisons the README reports: each world's optimum is at least as
    good there as the other world's (to the optimizer's tolerance), the orbit matters more
    at the longest slew than at the shortest, and the gravity-gradient ratio grows as t_m^2."""
    data = json.loads(FULL.read_text())
    assert data["mode"] == "full" and data["failures"] == [] and data["slew_times"][-1] == 1200.0
    for r in data["comparisons"]:
        assert r["cost_of_ignoring_orbit_rel"] > -1e-6
        assert r["J_no_orbit_of_orbit_design"] >= r["J_no_orbit_of_no_orbit_design"] * (1 - 1e-6)
        assert r["own_J_mismatch_rel"] < 1e-8
    for case in data["cases"]:
        rows = sorted((r for r in data["comparisons"] if r["case"] == case), key=lambda r: r["t_m"])
        assert rows[-1]["largest_relative_difference"] > 10 * rows[0]["largest_relative_difference"]
        assert rows[-1]["cost_of_ignoring_orbit_rel"] > rows[0]["cost_of_ignoring_orbit_rel"]
    ratios = [p["T_gg_over_T_star"] / p["t_m"] ** 2 for p in data["physics"]]
    assert ratios == pytest.approx([ratios[0]] * len(ratios))
    markdown = (FULL.parent / "orbit.md").read_text()
    for t_m in data["slew_times"]:
        assert f"| {t_m:g} |" in markdown
