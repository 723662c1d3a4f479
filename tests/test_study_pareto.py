"""The pareto study's smoke version, run as the studies run (Dask tasks, then outputs):
its chains, mass weights and front must be consistent, whatever its tiny numbers."""

import json
from pathlib import Path

import numpy as np
import pytest

import csid_jax as cj
from experiments.studies import pareto

from .helpers import run_smoke_study


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pareto")
    settings, written = run_smoke_study(pareto, folder)
    return settings, written, json.loads((folder / "pareto.json").read_text())


def test_outputs_exist_and_name_every_mass_weight(study):
    settings, written, data = study
    assert settings.failures == [] and data["failures"] == []
    assert {p.name for p in written} == {"pareto.json", "pareto.md", "pareto_front.png", "pareto_mass.png"}
    for name in ("pareto_front.png", "pareto_mass.png"):
        assert (settings.folder / name).stat().st_size > 1000
    markdown = (settings.folder / "pareto.md").read_text()
    for a in data["weights"] + [0.0]:
        assert f"| {a:.3g} |" in markdown
    assert "from the largest a" in markdown


def test_chains_run_from_the_largest_a_down_with_each_sets_optimizer(study):
    settings, _, data = study
    specs = {p.stem: json.loads(p.read_text())["spec"] for p in (settings.folder / "runs").glob("*.json")}
    weights = data["weights"]
    assert weights == sorted(weights, reverse=True)
    for constraints, optimizer in (("CU", "gauss-newton"), ("UU", "bfgs")):
        first = specs[pareto.key(constraints, weights[0])]
        assert first["gamma0"] == pytest.approx([float(v) for v in cj.initial_design("uniform")]) and first["after"] is None
        for larger, smaller in zip(weights, weights[1:]):
            spec = specs[pareto.key(constraints, smaller)]
            assert spec["after"] == pareto.key(constraints, larger) and spec["gamma0"] is None
        for a in weights:
            spec = specs[pareto.key(constraints, a)]
            assert spec["constraints"] == constraints and spec["optimizer"] == optimizer
            assert spec["scenario"]["mass_weight"] == a and not spec["mass_ray_stop"]
    # a = 0: UU with the mass-ray stop from the uniform start; CU continues its chain.
    uu0 = specs[pareto.key("UU", 0.0)]
    assert uu0["mass_ray_stop"] and uu0["scenario"]["mass_weight"] == 0.0 and uu0["after"] is None
    assert specs[pareto.key("CU", 0.0)]["after"] == pareto.key("CU", weights[-1])


def test_front_is_consistent(study):
    settings, _, data = study
    for constraints in pareto.SETS:
        front = data["fronts"][constraints]
        assert [p["a"] for p in front] == data["weights"]
        for p in front:
            assert p["integral"] == pytest.approx(p["J"] - p["a"] * p["beam_mass"])
            assert p["J"] >= p["a"] * p["beam_mass"] and p["integral"] > 0
            assert p["beam_mass"] == pytest.approx(float(cj.beam_mass(np.asarray(p["xi"]), settings.scenario)))
            lo = 0.5 if constraints == "CU" else pareto.FLOOR
            assert min(p["xi"]) >= lo - 1e-12
            if constraints == "CU":
                assert max(p["xi"]) <= 1.5 + 1e-12
        # The study's monotonicity verdict is the data's (2 iterations: no optima yet).
        masses = [p["beam_mass"] for p in front]
        monotone = all(m2 >= m1 * (1 - 1e-3) for m1, m2 in zip(masses, masses[1:]))
        assert data["monotone"][constraints]["non_increasing_in_a"] == monotone
    assert data["a_zero"]["UU"]["J"] == pytest.approx(data["a_zero"]["UU"]["integral"])


def test_power_law_fit_recovers_an_exponent():
    a = np.array([0.01, 0.1, 1.0])
    fit = pareto.power_law(a, 7.0 * a**-0.4)
    assert fit["exponent"] == pytest.approx(-0.4) and fit["coefficient"] == pytest.approx(7.0)
    assert fit["max_log_residual"] < 1e-12 and fit["local_exponents"] == pytest.approx([-0.4, -0.4])
    assert pareto.power_law([1.0], [2.0]) is None


FULL = Path(__file__).parent.parent / "docs" / "studies" / "pareto" / "pareto.json"


@pytest.mark.skipif(not FULL.exists(), reason="no full pareto run in docs/studies/pareto/")
def test_the_full_runs_front_in_the_docs():
    """The converged front the README reports: less weight on mass, no less mass (for
    minimizers a > b: (a - b)(M_a - M_b) <= 0), each set within its bounds, UU without a
    mass term stopped on the mass ray."""
    data = json.loads(FULL.read_text())
    assert data["mode"] == "full" and data["failures"] == []
    assert len(data["weights"]) >= 8 and max(data["weights"]) >= 100 and min(data["weights"]) <= 0.01
    for constraints in pareto.SETS:
        front = data["fronts"][constraints]
        masses = [p["beam_mass"] for p in front]
        assert all(m2 >= m1 * (1 - 1e-3) for m1, m2 in zip(masses, masses[1:])), (constraints, masses)
        for p in front:
            assert p["reason"] == "gradient tolerance"
            assert p["integral"] == pytest.approx(p["J"] - p["a"] * p["beam_mass"])
    assert data["a_zero"]["UU"]["reason"] == "no finite minimizer: J falls along the mass ray"
    markdown = (FULL.parent / "pareto.md").read_text()
    for a in data["weights"]:
        assert f"| {a:.3g} |" in markdown
