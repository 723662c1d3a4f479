"""The sweep's report from hand-made case files (nothing is simulated): the paper's
spacecraft against another one, the slew check per case, and `python -m experiments.report`."""

import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import csid_jax as cj
from experiments import report
from experiments.cases import RunOptions, case_run, store
from experiments.engine.results import Values, lock_folder, spec_key
from experiments.engine.tasks import RunResult, mapping
from experiments.evaluations import FILE, needed
from experiments.figures import draw
from experiments.findings import all_findings, paper_spacecraft
from experiments.paper import LAYOUT

OWN = mapping(cj.Scenario(hub_mass=500.0, hub_inertia=800.0))


def slew(miss_fraction, angle=math.radians(30.0)):
    """A `SlewCheck.to_dict()` whose reference misses by `miss_fraction` of the slew."""
    commanded = 0.0
    end = commanded - miss_fraction * angle
    return {
        "commanded": commanded,
        "reference_end": end,
        "slew_angle": angle,
        "miss": end - commanded,
        "fraction": abs(miss_fraction),
        "ok": abs(miss_fraction) <= cj.SLEW_MISS_TOLERANCE,
    }


def case(cid, scenario=None, slew_check=None, xi=None):
    """A finished case file's content: two iterations, the final design `xi`."""
    run = case_run(cid, RunOptions(max_iter=2, scenario=scenario))
    xi = list(np.linspace(1.4, 0.6, LAYOUT.n_sections)) if xi is None else xi
    gamma = [*xi, 1.5, 15.0, 0.035, 0.35]
    z = [float(v) for v in LAYOUT.to_scaled(np.asarray(gamma))]
    history = [
        {"f": 111.73, "pg_norm": 1.0, "z": z, "time": 0.0},
        {"f": 42.0, "pg_norm": 1e-4, "z": z, "time": 1.0},
    ]
    record = {
        "iteration": 1,
        "state": {"z": z},
        "history": history,
        "reason": "gradient tolerance",
        "n_values": 3,
        "n_gradients": 2,
        "n_failures": 0,
        "elapsed": 5.0,
    }
    final = {
        "xi": xi,
        "gains": list(LAYOUT.gains(np.asarray(gamma))),
        "beam_mass": 4.0,
        "beam_mass_initial": 4.0,
        "J0": 111.73,
        "Jf": 42.0,
        "pg_norm": 1e-4,
        "iterations": 1,
        "reason": "gradient tolerance",
    }
    if slew_check is not None:
        final["slew"] = slew_check
    return RunResult(run, record, final)


def cases(scenario=None):
    return {
        "1": case("1", scenario, slew(0.001)),
        "2": case("2", scenario, slew(0.1)),
        "7": case("7", scenario),  # an old case file: no slew entry
        "9": case("9", scenario, slew(0.0), xi=[0.5] * LAYOUT.n_sections),
    }


def written(tmp_path, results, **kwargs):
    path = report.write_report(
        results, tmp_path, findings=all_findings(results, Values()), figures=[], **kwargs
    )
    return path.read_text()


def test_the_papers_report_keeps_the_papers_columns_and_findings(tmp_path):
    results = cases()
    assert paper_spacecraft(results)
    text = written(tmp_path, results)
    assert text.startswith("# csid_jax: the paper's Section V redone\n")
    assert "### Table 4: cases 1-2" in text and "| case 1 paper | case 1 model |" in text
    assert "## Findings of the paper, checked with this model" in text
    assert "(paper 80.00)" in text and "J0(case 1) = 111.73" in text


def test_another_spacecraft_drops_the_papers_values_and_names_its_file(tmp_path):
    results = cases(OWN)
    assert not paper_spacecraft(results)
    text = written(tmp_path, results, scenario_source="craft.toml")
    title, _, first = text.splitlines()[:3]
    assert "Section V" not in title and "craft.toml" in title and "`craft.toml`" in first
    assert "not the paper's spacecraft" in first
    assert (
        "paper |" not in text
        and "### Table 4: cases 1-2" not in text
        and "(paper 80.00)" not in text
    )
    assert "| case 1 | case 2 |" in text
    assert "## The paper's findings, checked on this spacecraft" in text
    assert "Findings of the paper, checked with this model" not in text
    assert "starts from the gains" not in first  # these hand-made cases record none
    gains = [2.0, 20.0, 0.05, 0.5]
    with_gains = {
        c: dataclasses.replace(
            r, run=dataclasses.replace(r.run, labels={**r.run.labels, "start_gains": gains})
        )
        for c, r in results.items()
    }
    first = written(tmp_path, with_gains, scenario_source="craft.toml").splitlines()[2]
    assert "G1 = 2 N m/rad, G2 = 20 N m s/rad, G3 = 0.05 N/m, G4 = 0.5 N s/m" in first
    # Rebuilt without the file's name, the report still says it is another spacecraft.
    text = written(tmp_path, results)
    assert "Section V" not in text.splitlines()[0] and "file it came from is not recorded" in text


def test_fig5_overlays_the_papers_design_only_on_the_papers_spacecraft(tmp_path, monkeypatch):
    import matplotlib.axes

    labels = []
    step = matplotlib.axes.Axes.step
    monkeypatch.setattr(
        matplotlib.axes.Axes,
        "step",
        lambda ax, *a, **k: labels.append(k.get("label")) or step(ax, *a, **k),
    )
    for scenario, paper in ((None, True), (OWN, False)):
        labels.clear()
        made = dict(draw(cases(scenario), Values(), tmp_path))
        caption = made["fig05_areas_cases_1_2.png"]
        assert ("case 1 paper" in labels) == paper and "case 1 model" in labels
        assert ("model against paper" in caption) == paper


def test_each_case_states_where_its_reference_ends_and_warns_past_2_percent(tmp_path):
    text = written(tmp_path, cases())
    section = text[
        text.index("## Where the rigid reference ends") : text.index("## Tables side by side")
    ]
    lines = {
        line.split(" | ")[0][2:]: line for line in section.splitlines() if line.startswith("| ")
    }
    assert lines["1"] == "| 1 | 0.00 | -0.03 | -0.03 | 0.1 % | ok |"
    assert lines["2"].startswith("| 2 | 0.00 | -3.00 | -3.00 | 10.0 % | **WARNING**")
    assert "not recorded" in lines["7"] and "WARNING" not in lines["7"]
    assert lines["9"].endswith("| 0.0 % | ok |")
    # The warning is also at the top, naming only the case that misses.
    top = text[: text.index("## Convergence")]
    assert "**WARNING**: in case(s) 2 the rigid reference misses" in top
    ok = {c: case(c, None, slew(0.01)) for c in ("1", "2")}
    assert "**WARNING**" not in written(tmp_path, ok)


def test_report_command_rebuilds_the_report_from_a_folder(tmp_path, capsys):
    results = cases()
    for r in results.values():
        store(tmp_path).write(r)
    five = case_run("5", RunOptions(max_iter=2))
    store(tmp_path).write(RunResult(five, failure={"error": "KeyError: 'z'", "traceback": ""}))
    # evaluations.json: case 7's mass ray for its design, and one for another design.
    ray = [s for s in needed(results) if s["kind"] == "mass_ray"]
    stale = {**ray[0], "gamma": [1.0] * LAYOUT.size}  # read first, it would make the ray's J rise
    values = {spec_key(stale): {"beam_mass": 1.0, "J": 1.0, "theta_ref": [0.0, 0.0]}}
    values.update(
        {
            spec_key(s): {"beam_mass": 4.0 * s["k"], "J": 42.0 / s["k"], "theta_ref": [0.0, 0.0]}
            for s in ray
        }
    )
    Values(tmp_path / FILE, values).save()
    with lock_folder(tmp_path):  # a sweep writing into the folder: no report now
        assert report.main([str(tmp_path), "--no-figures"]) == 2
    assert (
        "in use by another sweep" in capsys.readouterr().out
        and not (tmp_path / "report.md").exists()
    )
    assert report.main([str(tmp_path), "--no-figures"]) == 0
    said = capsys.readouterr().out
    assert "4 finished case(s), 1 failed, 0 figure(s)" in said
    assert (
        "note: 4 of the 11 evaluations" in said
    )  # the trajectories of cases 1 and 9 (the stale one is not used)
    text = (tmp_path / "report.md").read_text()
    assert text.startswith("# csid_jax: the paper's Section V redone")
    assert "**case 5**: KeyError: 'z'" in text and "| 9 | 0.00 |" in text
    assert (
        "J keeps falling as mass is added*: **holds**. (case 7" in text
        and "k = 1: M_B = 4 kg, J = 42" in text
    )
    # Another spacecraft's folder, named by --scenario-source; without evaluations.json.
    own = tmp_path / "own"
    for r in cases(OWN).values():
        store(own).write(r)
    assert report.main([str(own), "--no-figures", "--scenario-source", "craft.toml"]) == 0
    assert "not in" in capsys.readouterr().out  # the mass ray's evaluations are missing: said
    text = (own / "report.md").read_text()
    assert "craft.toml" in text.splitlines()[0] and "J keeps falling" not in text


def test_report_command_refuses_a_folder_without_case_files(tmp_path, capsys):
    assert report.main([str(tmp_path)]) == 2
    said = capsys.readouterr().out
    assert said.count("\n") == 1 and f"{tmp_path} holds no case_*.json files" in said
    assert report.main([str(tmp_path / "absent")]) == 2
    assert "is not a folder" in capsys.readouterr().out
    (tmp_path / "case_notes.json").write_text("{}")
    assert report.main([str(tmp_path)]) == 2
    assert "case_notes.json is not a csid_jax run file" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_:
        report.main(["--help"])
    assert (
        exit_.value.code == 0 and "usage: python -m experiments.report" in capsys.readouterr().out
    )
    # The module is a command: `python -m experiments.report` runs main().
    run = subprocess.run(
        [sys.executable, "-m", "experiments.report", str(tmp_path / "absent")],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=Path(__file__).parents[1],
    )
    assert run.returncode == 2 and "is not a folder" in run.stdout


def test_a_design_reference_is_named_as_another_problem(tmp_path):
    results = cases()
    results["1"].run = dataclasses.replace(
        results["1"].run, scenario={**results["1"].run.scenario, "reference": "design"}
    )
    text = written(tmp_path, results)
    assert "Reference torque of case(s) 1: each design's own (reference = 'design')" in text
    assert "Reference torque of" not in written(tmp_path, cases())
