"""The case file and the sweep's refusals: corrupt files, mismatched resumes, existing
results, empty case lists, unwritable folders, permissions. No optimization runs here."""

import json
import os
import stat

import pytest

from experiments import cli
from experiments.results import (
    CaseResult,
    ResultsError,
    check_json_target,
    read_case,
    read_folder,
    write_case,
)
from experiments.runner import RunOptions, case_settings, resumable

OPTIONS = RunOptions(max_iter=5, overrides={"max_steps": 20_000, "t_final": 20.0, "slew_time": 20.0 / 3})


def _saved(tmp_path, options=OPTIONS, case="1"):
    settings = case_settings(case, options)
    record = {"iteration": 1, "state": {"z": [1.0] * 14}, "history": [{"f": 2.0, "pg_norm": 1.0, "z": [1.0] * 14}],
              "reason": None, "n_values": 1, "n_gradients": 1}
    write_case(tmp_path, CaseResult(case, settings, record))
    return read_case(tmp_path / f"case_{case}.json")


def test_a_case_file_round_trips_with_normal_permissions(tmp_path):
    saved = _saved(tmp_path)
    assert saved.settings == case_settings("1", OPTIONS) and saved.record["iteration"] == 1
    mode = stat.S_IMODE(os.stat(tmp_path / "case_1.json").st_mode)
    assert mode == 0o644
    assert list(read_folder(tmp_path)) == ["1"]


@pytest.mark.parametrize(
    "text, message",
    [('{"case": "1", "rec', "is not a readable case file"), ('[1, 2]', "not a csid_jax case file"),
     ('{"case": "1", "optimizer": "bfgs"}', "not a complete csid_jax case file"),
     ('{"case": "2", "failure": {"error": "x", "traceback": ""}}', "not the case its name says")],
)
def test_corrupt_or_foreign_files_are_named(tmp_path, text, message):
    path = tmp_path / "case_1.json"
    path.write_text(text)
    with pytest.raises(ResultsError, match=message) as error:
        read_case(path)
    assert str(path) in str(error.value)


@pytest.mark.parametrize(
    "changed",
    [dict(optimizer="spg"), dict(gtol=1e-4), dict(overrides={"max_steps": 20_000, "t_final": 30.0, "slew_time": 10.0}),
     dict(orbit=False)],
)
def test_resume_refuses_other_settings(tmp_path, changed):
    saved = _saved(tmp_path)
    other = RunOptions(**{**OPTIONS.__dict__, **changed})
    with pytest.raises(ResultsError, match="other settings"):
        resumable(saved, case_settings("1", other))
    # A larger iteration budget is the one change --resume accepts.
    assert resumable(saved, case_settings("1", RunOptions(**{**OPTIONS.__dict__, "max_iter": 50}))) is saved


def test_sweep_refuses_existing_results_without_resume_or_force(tmp_path, capsys):
    _saved(tmp_path)
    assert cli.main(["--cases", "1", "--no-headline", "--out", str(tmp_path)]) == 2
    out = capsys.readouterr().out
    assert str(tmp_path) in out and "--resume" in out and "--force" in out
    assert json.loads((tmp_path / "case_1.json").read_text())["record"]["iteration"] == 1  # untouched


def test_sweep_resume_refuses_a_changed_command(tmp_path, capsys):
    _saved(tmp_path)
    argv = ["--cases", "1", "--out", str(tmp_path), "--resume", "--max-iter", "5", "--t-final", "20", "--slew-time", str(20 / 3)]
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
    assert str(tmp_path / "case_1.json") in out and "not a readable case file" in out


def test_the_progress_output_shows_each_failed_trial_once(tmp_path, capsys):
    from experiments.cluster import _Progress

    settings = case_settings("1", OPTIONS)
    failure = {"iteration": 2, "why": "step budget: the solve needed more than 3140 steps"}

    def event(iteration, failures):
        record = {"iteration": iteration, "state": {"z": [1.0] * 14}, "reason": None, "n_values": 3,
                  "n_gradients": 2, "n_failures": len(failures), "failures": failures,
                  "history": [{"f": 2.0, "pg_norm": 1.0, "z": [1.0] * 14}] * (iteration + 1)}
        return None, json.dumps(CaseResult("1", settings, record).to_json())

    progress = _Progress(tmp_path, total=1, enabled=False)
    progress.checkpoint(event(1, []))
    progress.checkpoint(event(2, [failure]))
    progress.checkpoint(event(3, [failure]))  # the same failure again: not shown twice
    progress.close()
    shown = [line for line in capsys.readouterr().out.splitlines() if "failed trial" in line]
    assert shown == ["case 1: failed trial in iteration 2: step budget: the solve needed more than 3140 steps"]
    assert read_case(tmp_path / "case_1.json").record["failures"] == [failure]
