"""The run file and the sweep's refusals: corrupt, foreign and old-format files,
mismatched resumes, existing results, empty case lists, unwritable folders, permissions.
No optimization runs here."""

import argparse
import json
import os
import stat

import pytest

from experiments import cli
from experiments.cases import RunOptions, case_run, read_folder, store
from experiments.engine.results import ResultsError, check_json_target
from experiments.engine.tasks import RunResult
from experiments.paper import LAYOUT

pytestmark = pytest.mark.loop  # the development loop (docs/tests.md)

OPTIONS = RunOptions(
    max_iter=5, overrides={"max_steps": 20_000, "t_final": 20.0, "slew_time": 20.0 / 3}
)
Z = [1.0] * LAYOUT.size


def _saved(tmp_path, options=OPTIONS, case="1"):
    record = {
        "iteration": 1,
        "state": {"z": Z},
        "history": [{"f": 2.0, "pg_norm": 1.0, "z": Z}],
        "reason": None,
        "n_values": 1,
        "n_gradients": 1,
    }
    store(tmp_path).write(RunResult(case_run(case, options), record))
    return store(tmp_path).read(case)


def test_a_case_file_round_trips_with_normal_permissions(tmp_path):
    saved = _saved(tmp_path)
    assert saved.run == case_run("1", OPTIONS) and saved.record["iteration"] == 1
    mode = stat.S_IMODE(os.stat(tmp_path / "case_1.json").st_mode)
    assert mode == 0o644
    assert list(read_folder(tmp_path)) == ["1"]
    # The fields docs/sweep.md documents, beside the record.
    data = json.loads((tmp_path / "case_1.json").read_text())
    documented = (
        "case",
        "constraints",
        "initial",
        "index",
        "orbit",
        "optimizer",
        "gtol",
        "max_iter",
        "scenario_overrides",
        "mass_weight",
        "area_sum",
        "scenario",
        "record",
    )
    assert all(k in data for k in documented) and data["format"] == "csid_jax.run/1"


def _other_case(tmp_path):
    """A complete case file of case 2, as case_1.json."""
    _saved(tmp_path, case="2")
    return (tmp_path / "case_2.json").read_text()


@pytest.mark.parametrize(
    "text, message",
    [
        (lambda _: '{"key": "1", "rec', "is not a readable run file"),
        (lambda _: "[1, 2]", "not a csid_jax run file"),
        (
            lambda _: '{"key": "1", "format": "csid_jax.run/1", "optimizer": "bfgs"}',
            "not a complete csid_jax run file",
        ),
        (lambda _: '{"key": "1", "format": "csid_jax.run/0"}', "has format 'csid_jax.run/0'"),
        (_other_case, "holds '2', not the run its name says"),
        (
            lambda _: '{"format": "csid_jax.case/1", "case": "1"}',
            "written by an earlier version .format 'csid_jax.case/1'",
        ),
    ],
)
def test_corrupt_foreign_or_old_files_are_named(tmp_path, text, message):
    content = text(tmp_path)
    path = tmp_path / "case_1.json"
    path.write_text(content)
    with pytest.raises(ResultsError, match=message) as error:
        store(tmp_path).read("1")
    assert str(path) in str(error.value)


@pytest.mark.parametrize(
    "changed, named",
    [
        (dict(optimizer="spg"), "optimizer: 'gauss-newton' (saved) != 'spg'"),
        (dict(gtol=1e-4), "gtol: 0.001 (saved)"),
        (
            dict(overrides={"max_steps": 20_000, "t_final": 30.0, "slew_time": 10.0}),
            "scenario.slew_time: ",
        ),
        (dict(orbit=False), "scenario.mu: 398600441800000.0 (saved) != 0.0 (this command)"),
    ],
)
def test_resume_refuses_other_settings(tmp_path, changed, named):
    saved = _saved(tmp_path)
    resume = argparse.Namespace(resume=True, force=False)
    other = RunOptions(**{**OPTIONS.__dict__, **changed})
    with pytest.raises(
        ResultsError, match="case 1: the saved case was run with other settings"
    ) as error:
        cli._saved_cases(tmp_path, [case_run("1", other)], resume)
    assert named in str(error.value)
    # A larger iteration budget is the one change --resume accepts.
    more = RunOptions(**{**OPTIONS.__dict__, "max_iter": 50})
    assert cli._saved_cases(tmp_path, [case_run("1", more)], resume) == {"1": saved}


# A case file as the sweep wrote it before the one task layer (format csid_jax.case/1).
OLD_CASE_FILE = {
    "format": "csid_jax.case/1",
    "case": "1",
    "constraints": "CU",
    "initial": "uniform",
    "index": "no_mass",
    "orbit": True,
    "optimizer": "gauss-newton",
    "gtol": 0.001,
    "max_iter": 500,
    "scenario_overrides": {"max_steps": 20000},
    "mass_weight": 0.0,
    "area_sum": 10.0,
    "record": {
        "iteration": 1,
        "state": {"z": Z},
        "history": [{"f": 2.0, "pg_norm": 1.0, "z": Z}],
        "reason": None,
        "n_values": 1,
        "n_gradients": 1,
    },
}


def test_resume_of_a_folder_in_the_old_format_is_refused_saying_so(tmp_path, capsys, monkeypatch):
    from experiments.engine import cluster

    def refuse(*args, **kwargs):
        raise AssertionError("the sweep started computing")

    monkeypatch.setattr(cluster, "connect", refuse)
    (tmp_path / "case_1.json").write_text(json.dumps(OLD_CASE_FILE))
    for again in (
        "--resume",
        None,
    ):  # also a plain run into the folder: the report would read the file
        assert (
            cli.main(
                [
                    "--cases",
                    "1",
                    "--no-headline",
                    "--out",
                    str(tmp_path),
                    *([again] if again else []),
                ]
            )
            == 2
        )
        said = capsys.readouterr().out
        assert (
            str(tmp_path / "case_1.json") in said
            and "written by an earlier version (format 'csid_jax.case/1')" in said
        )
        assert "can neither continue nor report it: rerun it with --force" in said
    assert json.loads((tmp_path / "case_1.json").read_text()) == OLD_CASE_FILE  # untouched


def test_sweep_refuses_existing_results_without_resume_or_force(tmp_path, capsys):
    _saved(tmp_path)
    assert cli.main(["--cases", "1", "--no-headline", "--out", str(tmp_path)]) == 2
    out = capsys.readouterr().out
    assert str(tmp_path) in out and "--resume" in out and "--force" in out
    assert (
        json.loads((tmp_path / "case_1.json").read_text())["record"]["iteration"] == 1
    )  # untouched


def test_sweep_resume_refuses_a_changed_command(tmp_path, capsys):
    _saved(tmp_path)
    argv = [
        "--cases",
        "1",
        "--out",
        str(tmp_path),
        "--resume",
        "--max-iter",
        "5",
        "--t-final",
        "20",
        "--slew-time",
        str(20 / 3),
    ]
    assert cli.main([*argv, "--optimizer", "spg"]) == 2
    assert "optimizer" in capsys.readouterr().out


def test_sweep_rejects_empty_cases_and_unwritable_out(tmp_path, capsys):
    with pytest.raises(SystemExit):
        cli.parse_args(["--cases", " , "])
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert cli.main(["--cases", "1", "--out", str(blocker / "sub")]) == 2
    assert "cannot write there" in capsys.readouterr().out


def test_benchmark_json_target_checked_before_running(tmp_path):
    check_json_target(str(tmp_path / "ok.json"))
    with pytest.raises(ResultsError, match="cannot write"):
        check_json_target(str(tmp_path / "missing" / "x.json"))
    with pytest.raises(ResultsError, match="is a folder"):
        check_json_target(str(tmp_path))


def test_resume_names_a_corrupt_case_file_before_computing(tmp_path, capsys):
    (tmp_path / "case_1.json").write_text('{"case": "1", "rec')
    assert cli.main(["--cases", "1", "--no-headline", "--resume", "--out", str(tmp_path)]) == 2
    out = capsys.readouterr().out
    assert str(tmp_path / "case_1.json") in out and "not a readable run file" in out


def test_the_progress_output_shows_each_failed_trial_once(tmp_path, capsys):
    from experiments.engine.cluster import _Progress

    run = case_run("1", OPTIONS)
    failure = {"iteration": 2, "why": "step budget: the solve needed more than 3140 steps"}

    def event(iteration, failures):
        record = {
            "iteration": iteration,
            "state": {"z": Z},
            "reason": None,
            "n_values": 3,
            "n_gradients": 2,
            "n_failures": len(failures),
            "failures": failures,
            "history": [{"f": 2.0, "pg_norm": 1.0, "z": Z}] * (iteration + 1),
        }
        return None, json.dumps(
            {"key": "1", "attempt": "a", "result": RunResult(run, record).to_json()}
        )

    progress = _Progress(store(tmp_path), total=1, enabled=False)
    progress.checkpoint(event(1, []))
    progress.checkpoint(event(2, [failure]))
    progress.checkpoint(event(3, [failure]))  # the same failure again: not shown twice
    progress.close()
    shown = [line for line in capsys.readouterr().out.splitlines() if "failed trial" in line]
    assert shown == [
        "case 1: failed trial in iteration 2: step budget: the solve needed more than 3140 steps"
    ]
    assert store(tmp_path).read("1").record["failures"] == [failure]
