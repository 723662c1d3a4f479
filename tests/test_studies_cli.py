"""The studies' entry point: its help and its refusals (nothing is computed)."""

import re

import pytest

from experiments.studies import STUDIES, cli

pytestmark = pytest.mark.slow  # the studies' command in subprocesses


def test_help_lists_every_study_with_the_defaults(capsys):
    with pytest.raises(SystemExit) as exit:
        cli.main(["--help"])
    assert exit.value.code == 0
    text = capsys.readouterr().out
    assert text.startswith("usage: python -m experiments.studies")
    assert all(name in text for name in STUDIES) and "(default: results/studies)" in text


@pytest.mark.parametrize(
    "argv, message",
    [
        (["nonsense"], "invalid choice"),
        (["orbit", "--jobs", "0"], "--jobs must be at least 1"),
        (
            ["paper-check", "--scenario", "x.toml"],
            "paper-check evaluates the paper's own spacecraft",
        ),
    ],
)
def test_refusals_exit_2_naming_why(argv, message, capsys):
    with pytest.raises(SystemExit) as exit:
        cli.main(argv)
    assert exit.value.code == 2 and message in capsys.readouterr().err


def test_a_bad_scenario_file_is_refused_before_any_cluster(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("hub_mass = 'heavy'\n")
    assert cli.main(["orbit", "--scenario", str(bad), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "bad.toml" in err and "hub_mass" in err


def test_a_scenario_that_designs_positions_is_refused_by_the_studies(tmp_path, capsys):
    placed = tmp_path / "placed.toml"
    placed.write_text('design_positions = "both"\ncalibrate_weights = false\n')
    assert cli.main(["pareto", "--scenario", str(placed), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "placed.toml" in err and "design_positions = 'both'" in err
    assert not (tmp_path / "out").exists()


def test_a_bad_uncertain_table_is_refused_before_any_cluster(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(
        'hub_mass = 150.0\n[uncertain.density]\ndistribution = "normal"\nspread = 0.03\nrelative = true\n'
    )
    assert (
        cli.main(["robust", "--quick", "--scenario", str(bad), "--out", str(tmp_path / "out")]) == 2
    )
    err = capsys.readouterr().err
    assert (
        "bad.toml" in err
        and "[uncertain]" in err
        and "density" in err
        and "without truncation" in err
    )
    assert not (tmp_path / "out").exists()


@pytest.fixture
def no_cluster(monkeypatch):
    """`connect` fails the test: what is refused is refused before any cluster starts."""
    from experiments.engine import cluster

    def connect(*args, **kwargs):
        raise AssertionError("a cluster was started")

    monkeypatch.setattr(cluster, "connect", connect)


def _one_line(err: str) -> str:
    assert err.count("\n") == 1 and err.startswith("experiments.studies: "), err
    return err


def test_a_second_study_into_the_same_folder_is_refused(tmp_path, capsys, no_cluster):
    from experiments.engine.results import lock_folder

    (tmp_path / "orbit").mkdir()
    with lock_folder(tmp_path / "orbit", what="study"):
        assert cli.main(["orbit", "--quick", "--out", str(tmp_path)]) == 2
    err = _one_line(capsys.readouterr().err)
    assert f"--out {tmp_path / 'orbit'} is in use by another study: pid" in err


@pytest.mark.parametrize("address", ["foo", "http://x"])
def test_a_scheduler_that_is_not_dask_is_refused_in_one_line(address, tmp_path, capsys):
    assert cli.main(["orbit", "--quick", "--scheduler", address, "--out", str(tmp_path)]) == 2
    assert _one_line(capsys.readouterr().err).startswith(
        f"experiments.studies: --scheduler {address}: cannot connect"
    )


@pytest.mark.parametrize(
    "fields, field, bound",
    [
        # planar: a slew time drawn past t_final
        (
            "t_final = 61.0\n[uncertain.slew_time]\ndistribution = 'uniform'\nspread = 0.1\nrelative = true\n",
            "slew_time",
            "t_final",
        ),
        # 3-D: a Poisson ratio drawn above 0.5
        (
            "model = 'spatial'\n[uncertain.poisson_ratio]\ndistribution = 'uniform'\nspread = 0.3\n",
            "poisson_ratio",
            "0.5",
        ),
    ],
)
def test_robust_refuses_samples_that_break_a_bound_before_any_cluster(
    fields, field, bound, tmp_path, capsys, no_cluster
):
    bad = tmp_path / "bad.toml"
    bad.write_text("calibrate_weights = false\n" + fields)
    assert (
        cli.main(["robust", "--quick", "--scenario", str(bad), "--out", str(tmp_path / "out")]) == 2
    )
    err = _one_line(capsys.readouterr().err)
    assert f"Scenario file {bad}: [uncertain]:" in err and bound in err
    assert re.search(rf"{field} = [0-9.]+", err), err  # the field and the value it was drawn at
    assert not (tmp_path / "out").exists()


def test_ctrl_c_says_what_is_kept_and_the_command_that_continues(tmp_path, capsys, monkeypatch):
    import contextlib

    from experiments.engine import cluster
    from experiments.engine.results import Values
    from experiments.engine.tasks import Run, RunResult, Store
    from experiments.studies import slew3d

    record = {
        "iteration": 1,
        "state": {},
        "history": [{"f": 1.0}],
        "reason": None,
        "n_values": 1,
        "n_gradients": 1,
    }
    final = {"xi": [1.0], "gains": [1.0], "J0": 2.0, "Jf": 1.0}

    def interrupted(client, settings, plan):
        runs = Store(settings.folder / "runs")
        for key, done in (("a", final), ("b", None)):
            runs.write(RunResult(Run(key, {}, "CU", tuple(range(14))), record, done))
        Values(settings.folder / "values.json", {"{}": 1.0}).save()
        raise KeyboardInterrupt

    monkeypatch.setattr(cluster, "connect", lambda *args: contextlib.nullcontext())
    monkeypatch.setattr(slew3d, "run", interrupted)
    argv = ["slew3d", "--quick", "--out", str(tmp_path)]
    assert cli.main(argv) == 130
    err = capsys.readouterr().err
    assert err.count("\n") == 2 and "Traceback" not in err, err
    assert (
        f"{tmp_path / 'slew3d'} keeps 1 finished run(s) and 1 saved at their last iteration" in err
    )
    assert "1 simulation value(s)" in err
    assert f"`python -m experiments.studies slew3d --quick --out {tmp_path}` continues" in err
    assert not (tmp_path / "slew3d" / ".sweep.lock").exists()  # the lock is given back
