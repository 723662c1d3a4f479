"""The pareto study on a tiny plan, run as the studies run (Dask tasks, then outputs):
its chains, mass weights and front must be consistent, whatever its tiny numbers; and its
outputs from a front with unconverged points."""

import json
from pathlib import Path

import numpy as np
import pytest

import csid_jax as cj
from experiments.engine.tasks import Store
from experiments.studies import pareto
from experiments.studies._common import StudySettings

from .helpers import run_study

pytestmark = pytest.mark.slow  # the study on a Dask client

# A 4 s slew with its weights calibrated on the uniform start (J0 = 111.73, as
# `csid_jax.calibrate_weights` gives them), so the mass term weighs as in the study; two
# mass weights, two iterations.
SHORT = {"slew_time": 4.0, "t_final": 12.0, "w_q": 0.0330794, "w_r": 0.000853963, "w_s": 18.7015}
PLAN = pareto.Plan("test", (100.0, 0.01), max_iter=2, overrides=SHORT)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    folder = tmp_path_factory.mktemp("pareto")
    settings, written = run_study(pareto, folder, PLAN)
    return settings, written, json.loads((folder / "pareto.json").read_text())


def test_outputs_exist_and_name_every_mass_weight(study):
    settings, written, data = study
    assert settings.failures == [] and data["failures"] == []
    assert {p.name for p in written} == {
        "pareto.json",
        "pareto.md",
        "pareto_front.png",
        "pareto_mass.png",
    }
    for name in ("pareto_front.png", "pareto_mass.png"):
        assert (settings.folder / name).stat().st_size > 1000
    markdown = (settings.folder / "pareto.md").read_text()
    for a in data["weights"] + [0.0]:
        assert f"| {a:.3g} |" in markdown
    assert "from the largest a" in markdown


def test_chains_run_from_the_largest_a_down_with_each_sets_optimizer(study):
    settings, _, data = study
    files = Store(settings.folder / "runs")
    runs = {key: files.read(key).run for key in files.keys()}
    weights = data["weights"]
    assert weights == sorted(weights, reverse=True)
    for constraints, optimizer in (("CU", "gauss-newton"), ("UU", "bfgs")):
        first = runs[pareto.key(constraints, weights[0])]
        assert (
            first.gamma0 == pytest.approx([float(v) for v in cj.initial_design("uniform")])
            and first.after is None
        )
        for larger, smaller in zip(weights, weights[1:]):
            run = runs[pareto.key(constraints, smaller)]
            assert (
                run.after == pareto.key(constraints, larger)
                and run.gamma0 is None
                and run.warm == "design"
            )
        for a in weights:
            run = runs[pareto.key(constraints, a)]
            assert run.constraints == constraints and run.optimizer == optimizer
            assert run.scenario["mass_weight"] == a and not run.mass_ray_stop
            assert run.scenario["slew_time"] == SHORT["slew_time"]  # the plan's overrides
    # a = 0: UU with the mass-ray stop from the uniform start; CU continues its chain.
    uu0 = runs[pareto.key("UU", 0.0)]
    assert uu0.mass_ray_stop and uu0.scenario["mass_weight"] == 0.0 and uu0.after is None
    assert runs[pareto.key("CU", 0.0)].after == pareto.key("CU", weights[-1])
    # The warm start is the previous optimum: each chain's second run starts where the first ended.
    second = files.read(pareto.key("CU", weights[1]))
    start = cj.Scenario().design.to_scaled(files.read(pareto.key("CU", weights[0])).gamma)
    np.testing.assert_allclose(second.record["history"][0]["z"], start, rtol=1e-12)


def test_front_is_consistent(study):
    settings, _, data = study
    for constraints in pareto.SETS:
        front = data["fronts"][constraints]
        assert [p["a"] for p in front] == data["weights"]
        for p in front:
            assert p["integral"] == pytest.approx(p["J"] - p["a"] * p["beam_mass"])
            assert p["J"] >= p["a"] * p["beam_mass"] and p["integral"] > 0
            assert p["beam_mass"] == pytest.approx(
                float(cj.beam_mass(np.asarray(p["xi"]), settings.scenario))
            )
            lo = 0.5 if constraints == "CU" else pareto.FLOOR
            assert min(p["xi"]) >= lo - 1e-12
            if constraints == "CU":
                assert max(p["xi"]) <= 1.5 + 1e-12
        # The study's monotonicity verdict rests on the converged points alone (2
        # iterations: few or none), and is not given with fewer than 2.
        masses = [p["beam_mass"] for p in front if p["reason"] == "gradient tolerance"]
        monotone = (
            all(m2 >= m1 * (1 - 1e-3) for m1, m2 in zip(masses, masses[1:]))
            if len(masses) >= 2
            else None
        )
        assert data["monotone"][constraints]["non_increasing_in_a"] == monotone
        assert data["unconverged"][constraints] == [
            p["a"] for p in front if p["reason"] != "gradient tolerance"
        ]
    markdown = (settings.folder / "pareto.md").read_text()
    if data["unconverged"]["UU"]:
        assert (
            "finite minimizer at every a > 0" not in markdown
            and "**UU did not converge** at a = " in markdown
        )
    assert data["a_zero"]["UU"]["J"] == pytest.approx(data["a_zero"]["UU"]["integral"])


def test_power_law_fit_recovers_an_exponent():
    a = np.array([0.01, 0.1, 1.0])
    fit = pareto.power_law(a, 7.0 * a**-0.4)
    assert fit["exponent"] == pytest.approx(-0.4) and fit["coefficient"] == pytest.approx(7.0)
    assert fit["max_log_residual"] < 1e-12 and fit["local_exponents"] == pytest.approx([-0.4, -0.4])
    assert (
        pareto.power_law([1.0], [2.0]) is None and pareto.power_law([1.0, 2.0], [2.0, 3.0]) is None
    )  # 2 points fit exactly


FULL = Path(__file__).parent.parent / "docs" / "studies" / "pareto" / "pareto.json"


@pytest.mark.skipif(not FULL.exists(), reason="no full pareto run in docs/studies/pareto/")
def test_the_full_runs_front_in_the_docs():
    """The converged front the README reports: less weight on mass, no less mass (for
    minimizers a > b: (a - b)(M_a - M_b) <= 0), each set within its bounds, UU without a
    mass term stopped on the mass ray."""
    data = json.loads(FULL.read_text())
    assert data["mode"] == "full" and data["failures"] == []
    assert (
        len(data["weights"]) >= 8 and max(data["weights"]) >= 100 and min(data["weights"]) <= 0.01
    )
    for constraints in pareto.SETS:
        front = data["fronts"][constraints]
        masses = [p["beam_mass"] for p in front]
        assert all(m2 >= m1 * (1 - 1e-3) for m1, m2 in zip(masses, masses[1:])), (
            constraints,
            masses,
        )
        for p in front:
            assert p["reason"] == "gradient tolerance"
            assert p["integral"] == pytest.approx(p["J"] - p["a"] * p["beam_mass"])
    assert data["a_zero"]["UU"]["reason"] == "no finite minimizer: J falls along the mass ray"
    markdown = (FULL.parent / "pareto.md").read_text()
    for a in data["weights"]:
        assert f"| {a:.3g} |" in markdown


def quick_like(converged_uu, uu_zero=None):
    """A quick run's data (a = 100, 1, 0.01) made from the full run's points: CU
    converged, UU stopped on the iteration limit except at the a in `converged_uu`; UU at
    a = 0 also on the iteration limit, unless `uu_zero` (a stop reason) is given."""
    full = json.loads(FULL.read_text())
    weights = [100.0, 1.0, 0.01]
    data = {**full, "mode": "quick", "weights": weights, "max_iter": 60, "failures": []}
    for c in pareto.SETS:
        data["fronts"][c] = [p for p in full["fronts"][c] if p["a"] in weights]
    for p in data["fronts"]["UU"]:
        if p["a"] not in converged_uu:
            p.update(reason="iteration limit", iterations=60)
    if uu_zero is None:
        data["a_zero"]["UU"].update(reason="iteration limit", iterations=60)
    else:
        data["a_zero"]["UU"]["reason"] = uu_zero
    return data


@pytest.mark.skipif(not FULL.exists(), reason="no full pareto run in docs/studies/pareto/")
def test_unconverged_points_are_marked_and_support_no_finding(tmp_path, monkeypatch):
    import matplotlib.pyplot as plt

    figures = {}
    save = pareto.save_figure

    def keep(fig, settings, name):
        ax = fig.axes[0]
        open_ = [
            line
            for line in ax.get_lines()
            if line.get_markerfacecolor() == "none" and line.get_xdata().size
        ]
        figures[name] = ([t.get_text() for t in ax.get_legend().get_texts()], open_)
        return save(fig, settings, name)

    monkeypatch.setattr(pareto, "save_figure", keep)
    settings = StudySettings(folder=tmp_path, scenario=cj.Scenario(), progress=False)
    pareto.outputs(settings, quick_like(converged_uu=[1.0, 0.01]))
    markdown = (tmp_path / "pareto.md").read_text()
    for name in ("pareto_front.png", "pareto_mass.png"):
        legend, open_ = figures[name]
        assert "UU, a > 0: not converged (iteration limit)" in legend
        assert not any(t.startswith("CU, a > 0: not converged") for t in legend)
        # The open markers are exactly UU's unconverged a = 100 (and UU's a = 0 on the front figure).
        assert sorted(line.get_xdata().size for line in open_) == (
            [1, 1] if name == "pareto_front.png" else [1]
        )
    assert "UU, a = 0: stopped, no finite minimizer" not in figures["pareto_front.png"][0]
    assert "**UU did not converge** at a = 100 ('iteration limit' after 60 iterations)" in markdown
    assert "finite minimizer at every a > 0" not in markdown
    assert "UU converged to a minimizer only at a = 1, 0.01" in markdown
    # Two converged points: no power law through them, said plainly; no claim about a = 0.
    assert (
        "least squares" not in markdown
        and "No power law is fitted to UU's M_B*(a) over every a: 2" in markdown
    )
    assert "the mass-ray stop did not fire, so this run does not show" in markdown
    data = json.loads((tmp_path / "pareto.json").read_text())
    assert data["uu_power_law"] is None and data["unconverged"] == {"CU": [], "UU": [100.0]}
    assert (
        data["monotone"]["UU"]["non_increasing_in_a"] is True
        and data["monotone"]["CU"]["non_increasing_in_a"]
    )
    plt.close("all")

    # Every run converged: the findings are stated, the fit made through its 3 points.
    pareto.outputs(
        settings,
        quick_like(converged_uu=[100.0, 1.0, 0.01], uu_zero=cj.StopReason.NO_FINITE_MINIMIZER),
    )
    markdown = (tmp_path / "pareto.md").read_text()
    assert "UU has a finite minimizer at every a > 0 of the grid (3 values" in markdown
    assert "least squares in log-log" in markdown and "did not converge" not in markdown
    assert (
        "without a mass term it has no finite minimizer, while every a > 0 above converged to one"
        in markdown
    )
    for legend, open_ in figures.values():
        assert not open_ and "not converged" not in " ".join(legend)
    assert "UU, a = 0: stopped, no finite minimizer" in figures["pareto_front.png"][0]
