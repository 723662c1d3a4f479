"""The 3-D own-spacecraft guide and what it shows: every SpatialScenario field in its
table with its default, the worked example (`--quick`), the SpatialTrajectory plot helper,
and the sweep's figures and report on a 3-D scenario (hand-made inputs, nothing simulated
except in the example)."""

import ast
import dataclasses
import importlib.util
import inspect
import math
import os
import re
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import matplotlib

matplotlib.use("Agg")
import matplotlib.axes
import numpy as np
import pytest

import csid_jax as cj
from experiments.engine.results import Values, spec_key
from experiments.engine.tasks import mapping
from experiments.evaluations import needed
from experiments.figures import draw

from .test_report import case, written

ROOT = Path(__file__).resolve().parents[1]
GUIDE = ROOT / "docs" / "own-spacecraft-3d.md"
# The 3-D file's own fields (examples/scenarios/eigenaxis_3d.toml), built without calibrating.
SPATIAL = mapping(
    cj.SpatialScenario(
        hub_inertia_1=70.0, hub_inertia_2=90.0, slew_axis=(0.3, -0.5, 1.0), roll0=0.1
    )
)


def _guide_table() -> dict[str, str]:
    """Field -> the default cell of the guide's table of fields."""
    rows = re.findall(r"^\| `(\w+)`(?: \(static\))? \| ([^|]+) \|", GUIDE.read_text(), flags=re.M)
    return {name: cell.strip() for name, cell in rows}


def test_the_guide_lists_every_spatial_field_with_its_default():
    table = _guide_table()
    fields = {
        n: p.default
        for n, p in inspect.signature(cj.SpatialScenario).parameters.items()
        if n != "self"
    }
    assert sorted(table) == sorted(fields), "the guide's table and SpatialScenario's fields differ"
    for name, default in fields.items():
        cell = table[name]
        if default is None and cell.startswith("zeros"):  # the modal states: zeros of their length
            continue
        shown = ast.literal_eval(re.search(r"`([^`]+)`", cell).group(1))
        if isinstance(default, float):
            assert shown == pytest.approx(default, rel=1e-9), (name, cell)
        else:
            assert shown == default and type(shown) is type(default), (name, cell)
    # ... and the text around the table names the fields too (the table cannot be the only mention).
    assert 'model = "spatial"' in GUIDE.read_text()


def _plot_spatial():
    spec = importlib.util.spec_from_file_location(
        "plot_spatial", ROOT / "examples" / "plot_spatial.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def fake_trajectory(n=20, scale=1.0):
    """The fields of a SpatialTrajectory that the plots read, on `n` times."""
    t = np.linspace(0.0, 10.0, n)
    wave = scale * np.sin(t)[:, None] * np.array([[0.1, -0.2, 0.5]])
    return SimpleNamespace(
        t=t,
        attitude=wave,
        attitude_ref=0.9 * wave,
        attitude_error=0.1 * wave,
        tip_deflection=0.01 * wave[:, :2],
    )


def test_plot_spatial_trajectory_labels_every_line():
    import matplotlib.pyplot as plt

    fields = {f.name for f in dataclasses.fields(cj.SpatialTrajectory)}
    assert set(vars(fake_trajectory())) <= fields  # the fake holds real field names
    fig, axes = _plot_spatial().plot_spatial_trajectory(
        fake_trajectory(),
        reference=fake_trajectory(scale=2.0),
        label="after",
        reference_label="start",
    )
    attitude, error, tip = (ax.get_legend_handles_labels()[1] for ax in axes)
    assert {"roll, after", "pitch, after", "yaw, after", "yaw, start", "rigid reference"} <= set(
        attitude
    )
    assert {"phi about a1, after", "phi about a3, start", "|phi|, after"} <= set(error)
    assert tip == [
        "v(L), in orbit plane, after",
        "w(L), out of plane, after",
        "v(L), in orbit plane, start",
        "w(L), out of plane, start",
    ]
    assert [ax.get_ylabel() for ax in axes] == [
        "roll, pitch, yaw (deg)",
        "attitude error phi (deg)",
        "tip deflection (m)",
    ]
    plt.close(fig)


def _legends(monkeypatch):
    """(ylabel, legend labels) of every figure `draw` makes, recorded as it makes them."""
    seen = []
    legend = matplotlib.axes.Axes.legend

    def record(ax, *args, **kwargs):
        seen.append((ax.get_ylabel(), ax.get_legend_handles_labels()[1]))
        return legend(ax, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "legend", record)
    return seen


def _evaluations(results, trajectory):
    """Values holding `trajectory(which)` for every trajectory spec of `results`."""
    specs = [s for s in needed(results) if s["kind"] == "trajectory"]
    return Values(values={spec_key(s): trajectory(s["which"]) for s in specs})


def _saved(tr) -> dict:
    """A trajectory as `experiments.engine.tasks.evaluate` saves it (plain lists), the 3-D
    attitude fields included."""
    return {
        "t": tr.t.tolist(),
        "tip_deflection": tr.tip_deflection.tolist(),
        "theta": tr.attitude[:, 2].tolist(),
        "theta_ref": tr.attitude_ref[:, 2].tolist(),
        "attitude": tr.attitude.tolist(),
        "attitude_ref": tr.attitude_ref.tolist(),
        "attitude_error": tr.attitude_error.tolist(),
    }


def test_the_sweep_figures_of_a_3d_file_name_every_component(tmp_path, monkeypatch):
    results = {"1": case("1", SPATIAL)}
    seen = _legends(monkeypatch)
    draw(
        results,
        _evaluations(
            results, lambda which: _saved(fake_trajectory(scale=1.0 if which == "initial" else 0.5))
        ),
        tmp_path,
    )
    figures = {ylabel: labels for ylabel, labels in seen}
    assert figures["tip deflection (m)"] == [
        "initial design, in orbit plane",
        "initial design, out of plane",
        "final design, in orbit plane",
        "final design, out of plane",
    ]
    attitude = figures["roll, pitch, yaw (deg)"]
    assert {
        "initial design, roll",
        "initial design, pitch",
        "final design, yaw",
        "initial reference, roll",
    } <= set(attitude)
    assert {
        "initial design, phi about a1",
        "final design, phi about a3",
        "final design, |phi|",
    } <= set(figures["attitude error phi (deg, rotation vector)"])
    assert (tmp_path / "fig08_attitude_case1.png").stat().st_size > 1000
    # An evaluation saved without the 3-D attitude fields: the yaw, said to be the yaw.
    seen.clear()
    draw(
        results,
        _evaluations(
            results,
            lambda which: {
                k: v for k, v in _saved(fake_trajectory()).items() if not k.startswith("attitude")
            },
        ),
        tmp_path,
    )
    figures = {ylabel: labels for ylabel, labels in seen}
    assert figures["yaw (deg)"] == [
        "initial design, yaw",
        "initial reference, yaw",
        "final design, yaw",
        "final reference, yaw",
    ]


def test_the_planar_sweep_figures_are_unchanged(tmp_path, monkeypatch):
    results = {"1": case("1")}
    seen = _legends(monkeypatch)

    def planar(which):
        tr = fake_trajectory()
        return {
            "t": tr.t.tolist(),
            "tip_deflection": tr.tip_deflection[:, 0].tolist(),
            "theta": tr.attitude[:, 2].tolist(),
            "theta_ref": tr.attitude_ref[:, 2].tolist(),
        }

    draw(results, _evaluations(results, planar), tmp_path)
    figures = dict(seen)
    assert figures["tip deflection (m)"] == ["initial design", "final design"]
    assert figures["Theta (deg)"] == [
        "initial design",
        "initial reference",
        "final design",
        "final reference",
    ]
    assert figures["Theta - Theta_ref (deg)"] == ["initial design", "final design"]


def test_the_report_of_a_3d_file_gives_its_model_inertias_and_slew_axis(tmp_path):
    text = written(
        tmp_path,
        {"1": case("1", SPATIAL), "2": case("2", SPATIAL)},
        scenario_source="eigenaxis_3d.toml",
    )
    assert 'model = "spatial" (csid_jax.SpatialScenario, the 3-D model)' in text
    assert "hub_inertia_1 = 70, hub_inertia_2 = 90" in text and "slew_axis = [0.3, -0.5, 1]" in text
    section = text[text.index("## Scenario") :]
    rows = {
        line.split(" | ")[0][3:-1]: line for line in section.splitlines() if line.startswith("| `")
    }
    assert rows["hub_inertia_1"] == "| `hub_inertia_1` | **70** | kg m^2 | 130 |"
    assert rows["slew_axis"].startswith("| `slew_axis` | **[0.3, -0.5, 1]** | hub axes")
    assert rows["roll0"].startswith(f"| `roll0` | **0.1 ({math.degrees(0.1):.6g} deg)** | rad |")
    assert (
        rows["hub_inertia"] == "| `hub_inertia` | 130 | kg m^2 | 130 |"
    )  # J3 as the default: not bold
    assert set(rows) == set(SPATIAL) - {"model"}  # every field


def test_the_papers_report_keeps_its_tables_and_gives_the_scenario(tmp_path):
    from .test_report import cases

    text = written(tmp_path, cases())
    assert "### Table 4: cases 1-2" in text and "| case 1 paper | case 1 model |" in text
    assert '`model = "planar"` (csid_jax.Scenario, the planar model)' in text
    section = text[text.index("## Scenario") :]
    assert "| `hub_inertia` | 130 | kg m^2 | 130 |" in section
    assert "| `theta0` | 0.7853981634 (45 deg) | rad |" in section
    # Each case's own mass weight and the mass-only index's zero weights: per case.
    assert "| `mass_weight` | 0 (cases 1, 2, 7); 40 (case 9) | 1/kg | 0 |" in section
    assert "| `w_q` | 831.6683976 (cases 1, 2, 7); 0 (case 9) |" in section


@pytest.mark.slow  # minutes: every compile of the 3-D model, on 2 cores
def test_the_spatial_example_runs_quick(tmp_path):
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "examples" / "spatial_spacecraft.py"),
            "--quick",
            "--out",
            str(tmp_path),
        ],
        cwd=tmp_path,
        env={**os.environ, "MPLBACKEND": "Agg"},
        capture_output=True,
        text=True,
        timeout=1200,
    )
    out = done.stdout + done.stderr
    assert done.returncode == 0, out
    assert "hub inertias (J1, J2, J3): [150.0, 220.0, 260.0]" in out and "bfgs: 1 iterations" in out
    assert re.search(r"J = 111\.73; dJ/dz: xi_1 [-+]", out)  # calibrated at the start
    assert (tmp_path / "spatial_manoeuvre.png").stat().st_size > 10_000
