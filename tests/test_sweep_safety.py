"""The sweep's command line and its data safety, without optimizing: what it runs, which
flags win, and what it refuses before computing (bad flags, a locked or full --out, a
stray case file, a scheduler that is not one); what it says while running (reruns,
lines off a terminal, the slew check); the benchmarks' flags and JSON."""

import errno
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from experiments import cli
from experiments.cases import RunOptions, case_run, store
from experiments.engine import cluster, results, tasks
from experiments.engine.results import ResultsError, lock_folder, write_text_atomic
from experiments.engine.tasks import RunResult, summary
from experiments.paper import ALL_IDS, LAYOUT

SHORT_OPTIONS = RunOptions(
    max_iter=5, overrides={"max_steps": 20_000, "t_final": 20.0, "slew_time": 20.0 / 3}
)
Z = [1.0] * LAYOUT.size


def _no_computing(monkeypatch):
    """Make any attempt to start Dask fail the test: the refusals come before it."""

    def refuse(*args, **kwargs):
        raise AssertionError("the sweep started computing")

    monkeypatch.setattr(cluster, "connect", refuse)


# --- which cases run -------------------------------------------------------------


def test_cases_runs_exactly_the_cases_named():
    assert cli.parse_args(["--cases", "1"]).order == ["1"]
    assert cli.parse_args(["--cases", "7,1-no-orbit"]).order == ["7", "1-no-orbit"]
    nine = cli.parse_args(["--cases", "9"])
    assert nine.order == ["5", "9"] and nine.added == [("9", "5")]  # announced by main
    assert cli.parse_args(["--cases", "5,9"]).added == []
    default = cli.parse_args([])
    assert sorted(default.order) == sorted(ALL_IDS) and len(ALL_IDS) == 15
    assert "1-no-orbit" not in cli.parse_args(["--no-headline"]).order
    assert (
        "7-mass" not in cli.parse_args(["--no-uu-mass"]).order
        and "7" in cli.parse_args(["--no-uu-mass"]).order
    )
    assert "10-no-orbit" not in cli.parse_args(["--no-orbit"]).order


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--cases", "1-no-orbit", "--no-headline"], "--no-headline leaves out"),
        (["--cases", "10-no-orbit", "--no-orbit"], "--no-orbit"),
        (["--cases", "12"], "Unknown case"),
        (["--cases", ","], "--cases is empty"),
    ],
)
def test_contradictory_or_unknown_cases_are_refused(argv, message, capsys):
    with pytest.raises(SystemExit):
        cli.parse_args(argv)
    assert message in capsys.readouterr().err


# --- flags ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--gtol", "nan"], "argument --gtol: must be a finite number, got 'nan'"),
        (["--t-final", "inf"], "argument --t-final: must be a finite number, got 'inf'"),
        (["--rtol", "inf"], "argument --rtol: must be a finite number, got 'inf'"),
        (["--slew-time=-inf"], "argument --slew-time: must be a finite number"),
        (["--rtol", "0"], "argument --rtol: must be > 0, got '0'"),
        (["--max-iter", "2.5"], "argument --max-iter: must be an integer, got '2.5'"),
        (["--max-iter=-1"], "argument --max-iter: must be >= 0, got '-1'"),
        (["--max-steps", "0"], "argument --max-steps: must be >= 1"),
        (["--jobs", "0"], "argument --jobs: must be >= 1"),
        (["--reference", "rigid"], "argument --reference: invalid choice"),
    ],
)
def test_bad_numbers_are_refused_by_the_parser_in_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        cli.parse_args(argv)
    assert exit_.value.code == 2
    error = capsys.readouterr().err.strip().splitlines()[-1]
    assert message in error


def test_the_paper_spacecraft_keeps_its_step_limit_and_flags_win_only_when_given():
    options, scenario = cli._options(cli.parse_args([]))
    assert options.overrides == {"max_steps": 20_000}  # as every earlier sweep recorded it
    assert options.scenario is None and options.start_gains is None
    assert scenario.max_steps == 20_000 and scenario.reference == "nominal"
    options, _ = cli._options(
        cli.parse_args(["--max-steps", "7000", "--t-final", "30", "--slew-time", "10"])
    )
    assert options.overrides == {"max_steps": 7000, "t_final": 30.0, "slew_time": 10.0}
    options, _ = cli._options(cli.parse_args(["--reference", "nominal"]))
    assert "reference" not in options.overrides  # the paper's own: nothing changes


@pytest.mark.slow
def test_a_scenario_file_keeps_its_max_steps_rtol_and_t_final_unless_a_flag_is_given(tmp_path):
    craft = tmp_path / "craft.toml"
    craft.write_text(
        "hub_mass = 150.0\nmax_steps = 5000\nrtol = 1e-7\natol = 1e-7\nt_final = 40.0\nslew_time = 20.0\n"
    )
    options, scenario = cli._options(cli.parse_args(["--scenario", str(craft)]))
    assert options.overrides == {}
    assert (scenario.max_steps, float(scenario.rtol), float(scenario.t_final)) == (5000, 1e-7, 40.0)
    assert options.scenario["max_steps"] == 5000 and options.scenario["slew_time"] == 20.0
    options, scenario = cli._options(
        cli.parse_args(["--scenario", str(craft), "--max-steps", "9000", "--t-final", "30"])
    )
    assert options.overrides == {"max_steps": 9000, "t_final": 30.0}
    assert (scenario.max_steps, float(scenario.t_final), float(scenario.slew_time)) == (
        9000,
        30.0,
        20.0,
    )
    assert options.scenario["max_steps"] == 9000


def test_t_final_shorter_than_the_slew_is_refused_not_reset(tmp_path, capsys, monkeypatch):
    _no_computing(monkeypatch)
    assert cli.main(["--cases", "1", "--t-final", "30", "--out", str(tmp_path)]) == 2
    said = capsys.readouterr().out
    assert "--t-final 30 s is shorter than the slew time, 60 s" in said and "--slew-time" in said
    assert "shorter slew_time" in said
    assert (
        cli.main(["--cases", "1", "--t-final", "30", "--slew-time", "40", "--out", str(tmp_path)])
        == 2
    )
    assert "--slew-time 40 s is longer than t_final, 30 s" in capsys.readouterr().out
    craft = tmp_path / "short_slew.toml"
    craft.write_text("slew_time = 10.0\n")
    options, scenario = cli._options(cli.parse_args(["--scenario", str(craft), "--t-final", "30"]))
    assert (
        float(scenario.slew_time) == 10.0 and float(scenario.t_final) == 30.0
    )  # the file's slew kept


def test_reference_is_set_for_every_case_and_resume_refuses_a_change(tmp_path):
    options, scenario = cli._options(cli.parse_args(["--reference", "design"]))
    assert options.overrides["reference"] == "design" and scenario.reference == "design"
    assert get_reference(options, "1") == get_reference(options, "10-no-orbit") == "design"
    paper, _ = cli._options(cli.parse_args([]))
    assert case_run("1", paper).differences(case_run("1", options)) == [
        "scenario.reference: 'nominal' (saved) != 'design' (this command)"
    ]
    # A file's spacecraft: "design" unless the file says otherwise; the flag wins.
    craft = tmp_path / "craft.toml"
    craft.write_text("hub_mass = 150.0\n")
    own, sc = cli._options(cli.parse_args(["--scenario", str(craft)]))
    assert (
        sc.reference == own.scenario["reference"] == "design" and "reference" not in own.overrides
    )
    nominal, sc = cli._options(cli.parse_args(["--scenario", str(craft), "--reference", "nominal"]))
    assert sc.reference == nominal.scenario["reference"] == "nominal"
    assert case_run("1", own).differences(case_run("1", nominal))


def get_reference(options, case_id):
    return case_run(case_id, options).scenario["reference"]


@pytest.mark.slow
def test_importing_the_commands_starts_no_jax_so_each_workers_xla_flags_apply():
    # Dask's spawned workers import the command's module before WorkerSetup runs
    # configure_cpu, which warns (here: fails) once JAX's CPU client has started.
    for module in ("experiments.sweep", "experiments.studies.cli"):
        code = f"import {module}, csid_jax as cj; cj.configure_cpu()"
        run = subprocess.run(
            [sys.executable, "-W", "error", "-c", code], capture_output=True, text=True, timeout=120
        )
        assert run.returncode == 0, run.stderr


# --- the results folder ------------------------------------------------------------


def test_a_stray_case_file_is_refused_before_computing(tmp_path, capsys, monkeypatch):
    _no_computing(monkeypatch)
    (tmp_path / "case_notes.json").write_text('{"todo": "look at case 3"}')
    assert cli.main(["--cases", "1", "--out", str(tmp_path)]) == 2
    said = capsys.readouterr().out
    assert str(tmp_path / "case_notes.json") in said and "no case 'notes'" in said
    (tmp_path / "case_notes.json").unlink()
    (tmp_path / "case_3.json").write_text("{")  # a known case, but not a case file
    assert cli.main(["--cases", "1", "--out", str(tmp_path)]) == 2
    assert str(tmp_path / "case_3.json") in capsys.readouterr().out


def test_check_writable_fails_early_on_a_full_disk(tmp_path, monkeypatch):
    results.check_writable(tmp_path)
    assert not list(tmp_path.iterdir())  # the probe is gone
    real_fsync = os.fsync

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(ResultsError, match="cannot write there .No space left on device") as error:
        results.check_writable(tmp_path)
    assert str(tmp_path) in str(error.value)
    monkeypatch.setattr(os, "fsync", real_fsync)
    usage = type(
        "Usage", (), {"total": 10 * 2**30, "used": 10 * 2**30 - 5 * 2**20, "free": 5 * 2**20}
    )
    monkeypatch.setattr(results.shutil, "disk_usage", lambda path: usage)
    with pytest.raises(ResultsError, match="has 5 MiB free; a sweep needs at least 100 MiB"):
        results.check_writable(tmp_path)
    assert not list(tmp_path.iterdir())


def test_an_atomic_write_that_fails_leaves_the_old_file_and_no_tmp(tmp_path, monkeypatch):
    path = tmp_path / "evaluations.json"
    path.write_text('{"old": 1}')

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError):
        write_text_atomic(path, '{"new": 2}')
    assert [p.name for p in tmp_path.iterdir()] == [
        "evaluations.json"
    ] and path.read_text() == '{"old": 1}'
    with pytest.raises(OSError):
        write_text_atomic(tmp_path / "report.md", "# report")
    assert not (tmp_path / "report.md").exists()  # never a 0-byte file


def test_a_checkpoint_that_cannot_be_written_stops_the_writes_without_a_traceback(
    tmp_path, monkeypatch, capsys
):
    progress = cluster._Progress(store(tmp_path), total=1, enabled=False)
    calls = []

    def full(self, result):
        calls.append(result.record["iteration"])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(tasks.Store, "write", full)
    for iteration in (1, 2):
        progress.checkpoint(_event(iteration))
    progress.close()
    assert calls == [1]  # nothing more is tried
    assert progress.error == f"cannot write {tmp_path / 'case_1.json'} (No space left on device)"
    assert "Traceback" not in capsys.readouterr().out
    error = cluster.write_error(progress.error)
    assert (
        "the run stops here" in str(error) and "--resume" in str(error) and "\n" not in str(error)
    )


def _holder(tmp_path, seconds=60):
    """A process that holds the lock of `tmp_path` (it prints `held` once it does)."""
    code = (
        "import sys, time; from experiments.engine.results import lock_folder\n"
        f"with lock_folder({str(tmp_path)!r}):\n    print('held', flush=True); time.sleep({seconds})\n"
    )
    process = subprocess.Popen(
        [sys.executable, "-c", code], stdout=subprocess.PIPE, text=True, cwd=os.getcwd()
    )
    assert process.stdout.readline().strip() == "held"
    return process


def test_a_second_sweep_into_a_locked_folder_is_refused(tmp_path, capsys, monkeypatch):
    _no_computing(monkeypatch)
    holder = _holder(tmp_path)
    try:
        assert cli.main(["--cases", "1", "--out", str(tmp_path)]) == 2
        said = capsys.readouterr().out
        assert (
            f"--out {tmp_path} is in use by another sweep: pid {holder.pid} on host {socket.gethostname()}"
            in said
        )
        assert ".sweep.lock" in said
    finally:
        holder.kill()
        holder.wait()
    # Killed: its lock file is left behind, and taken over with a note.
    notes = []
    with lock_folder(tmp_path, note=notes.append) as path:
        assert json.loads(path.read_text())["pid"] == os.getpid()
    assert len(notes) == 1 and f"took over the lock of pid {holder.pid}" in notes[0]
    assert not path.exists()  # released


def test_a_lock_left_on_another_host_is_not_taken_over(tmp_path):
    (tmp_path / ".sweep.lock").write_text(
        json.dumps({"pid": 1, "host": "elsewhere.example", "started": "then"})
    )
    with pytest.raises(ResultsError, match="names pid 1 on host elsewhere.example") as error:
        with lock_folder(tmp_path):
            pass
    assert "delete" in str(error.value) and str(tmp_path) in str(error.value)
    assert (tmp_path / ".sweep.lock").exists()  # left as it was


def test_two_locks_in_one_process_exclude_each_other(tmp_path):
    with lock_folder(tmp_path):
        with pytest.raises(ResultsError, match="is in use by another sweep"):
            with lock_folder(tmp_path):
                pass
    with lock_folder(tmp_path):  # free again
        pass


# --- the scheduler ---------------------------------------------------------------


@pytest.fixture
def silent_server():
    """A local TCP server that accepts connections and never says a word."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    accepted = []
    stop = threading.Event()

    def serve():
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                accepted.append(server.accept()[0])
            except OSError:
                pass

    thread = threading.Thread(target=serve, daemon=True)
    thread.start()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    stop.set()
    thread.join()
    for c in accepted:
        c.close()
    server.close()


def test_a_silent_service_as_scheduler_is_refused_after_the_timeout(
    silent_server, tmp_path, capsys, monkeypatch
):
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    start = time.monotonic()
    assert cli.main(["--cases", "1", "--scheduler", silent_server, "--out", str(tmp_path)]) == 2
    assert time.monotonic() - start < 30
    said = capsys.readouterr().out.strip().splitlines()[-1]
    assert said == (
        f"error: --scheduler {silent_server}: no Dask scheduler answered within 1 s "
        "(is it a Dask scheduler's address, tcp://host:8786?)."
    )
    assert not (tmp_path / ".sweep.lock").exists()  # released on the way out


def test_an_unused_port_as_scheduler_is_refused_in_one_line():
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    address = f"tcp://127.0.0.1:{probe.getsockname()[1]}"
    probe.close()  # nothing listens there now
    with pytest.raises(ResultsError) as error:
        cluster.check_scheduler(address, timeout=1.0)
    assert str(error.value).startswith(f"--scheduler {address}: ") and "\n" not in str(error.value)
    with pytest.raises(ResultsError, match="unknown address scheme 'http'"):
        cluster.check_scheduler("http://127.0.0.1:8000", timeout=1.0)


# --- what the sweep says while running ---------------------------------------------


def _event(iteration, attempt="a", failures=(), case="1"):
    """A worker's event: case `case` at `iteration`, in the run attempt `attempt`."""
    record = {
        "iteration": iteration,
        "state": {"z": Z},
        "reason": None,
        "n_values": 3,
        "n_gradients": 2,
        "n_failures": len(failures),
        "failures": list(failures),
        "history": [{"f": float(iteration), "pg_norm": 1.0, "z": Z}] * (iteration + 1),
    }
    result = RunResult(case_run(case, SHORT_OPTIONS), record).to_json()
    return None, json.dumps({"key": case, "attempt": attempt, "result": result})


def test_a_rerun_of_a_case_is_said_in_a_line(tmp_path, capsys):
    progress = cluster._Progress(store(tmp_path), total=1, enabled=False)
    progress.checkpoint((None, json.dumps({"key": "1", "attempt": "a", "start": 0})))
    progress.checkpoint(_event(1, "a"))
    progress.checkpoint(_event(2, "a"))
    assert "worker was lost" not in capsys.readouterr().out
    progress.checkpoint(
        (None, json.dumps({"key": "1", "attempt": "b", "start": 0}))
    )  # the worker died
    progress.checkpoint(_event(1, "b"))
    progress.close()
    lines = [line for line in capsys.readouterr().out.splitlines() if "worker was lost" in line]
    assert lines == [
        "case 1: its worker was lost; Dask reruns it on another worker from iteration 0, where this command "
        "started it; its file keeps iteration 2 until the rerun passes it"
    ]
    assert store(tmp_path).read("1").record["iteration"] == 2


def test_off_a_terminal_there_is_no_bar_but_status_lines(tmp_path, capsys):
    progress = cluster._Progress(
        store(tmp_path), total=2, enabled=True, interval=0.0
    )  # capsys: not a terminal
    assert progress.bar.disable
    progress.checkpoint(_event(1))
    progress.checkpoint(_event(2))
    progress.finish("1", "case 1: done")
    progress.checkpoint(_event(1, case="2"))
    progress.close()
    out = capsys.readouterr()
    assert "\r" not in out.out + out.err
    lines = out.out.splitlines()
    assert any(
        line.endswith("0/2 cases done; running: 1: it 2 J 2 pg 1.0e+00") for line in lines
    ), lines
    assert any(
        line.endswith("1/2 cases done; running: 2: it 1 J 1 pg 1.0e+00") for line in lines
    ), lines
    assert "case 1: done" in lines


def test_the_case_line_states_the_slew_and_warns_past_two_percent():
    import math

    import csid_jax as cj

    scenario = cj.Scenario()
    gamma = cj.initial_design("uniform")
    z = list(scenario.design.to_scaled(gamma))
    record = cj.OptimizationRecord(
        iteration=3,
        state={"z": z, "f": 111.73},
        history=[{"f": 111.73, "pg_norm": 1.0, "z": z}],
        gamma=[float(g) for g in gamma],
        J=111.73,
        beam_mass=float(cj.beam_mass(scenario.design.areas(gamma), scenario)),
        reason=cj.StopReason.ITERATION_LIMIT,
        n_values=4,
        n_gradients=4,
        n_failures=0,
        elapsed=3.0,
    )
    for end, warned in ((-0.01 * math.pi / 4, False), (-0.1 * math.pi / 4, True)):
        record["slew"] = {"commanded": 0.0, "reference_end": end, "slew_angle": -math.pi / 4}
        final = summary(record, scenario)
        assert final["slew"] == record["slew"]  # for the report
        assert (
            final["xi"] == list(scenario.design.areas(gamma))
            and final["beam_mass"] == final["beam_mass_initial"]
        )
        line = cluster.line(RunResult(case_run("1", SHORT_OPTIONS), record, final))
        first, second = line.splitlines()
        assert first.startswith("case 1: J 111.7 -> 111.7, 3 it")
        assert (
            second.startswith("case 1: rigid reference ends at ")
            and ("WARNING" in second) is warned
        )
    del record["slew"]
    assert "slew" not in summary(record, scenario)  # a record without a slew check


# --- benchmarks ----------------------------------------------------------------------


@pytest.mark.parametrize(
    "module, argv",
    [
        ("benchmarks.optimizers", ["--max-iter", "-1"]),
        ("benchmarks.optimizers", ["--max-iter", "0"]),
        ("benchmarks.optimizers", ["--max-steps", "1.5"]),
        ("benchmarks.optimizers", ["--gtol", "nan"]),
        ("benchmarks.casadi_peer", ["--repeats", "0"]),
        ("benchmarks.casadi_peer", ["--ipopt-tol", "inf"]),
        ("benchmarks.casadi_peer", ["--max-iter", "-5"]),
    ],
)
def test_benchmark_counts_are_refused_at_parse_time(module, argv):
    import importlib

    with pytest.raises(SystemExit) as exit_:
        importlib.import_module(module).make_parser().parse_args(argv)
    assert exit_.value.code == 2


@pytest.mark.parametrize(
    "module, argv, named",
    [
        ("benchmarks.optimizers", ["--methods", "bfgs,nope"], "--methods: unknown ['nope']"),
        ("benchmarks.casadi_peer", ["--methods", "typo"], "--methods: unknown ['typo']"),
        (
            "benchmarks.stiffness_trap",
            ["--manoeuvres", "in-plane,sideways"],
            "--manoeuvres: unknown ['sideways']",
        ),
    ],
)
def test_benchmark_lists_with_an_unknown_entry_are_refused_before_measuring(
    module, argv, named, capsys
):
    import importlib

    with pytest.raises(SystemExit) as exit_:
        importlib.import_module(module).main(argv)
    assert exit_.value.code == 2 and named in capsys.readouterr().err


def test_benchmark_json_is_written_atomically(tmp_path, monkeypatch):
    from benchmarks._timing import write_json

    path = tmp_path / "bench.json"
    write_json(path, {"J": 1.0})
    assert json.loads(path.read_text()) == {"J": 1.0}

    def full(fd):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", full)
    with pytest.raises(OSError):
        write_json(path, {"J": 2.0})
    assert json.loads(path.read_text()) == {"J": 1.0} and [p.name for p in tmp_path.iterdir()] == [
        "bench.json"
    ]


# --- a full disk mid-run (one short sweep) -----------------------------------------


@pytest.mark.slow
def test_a_disk_that_fills_mid_run_ends_it_in_one_line_keeping_what_was_written(
    tmp_path, capsys, monkeypatch
):
    real_write, written = tasks.Store.write, []

    def filling(self, result):  # the first checkpoint fits, then the disk is full
        if written:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        written.append(result.record["iteration"])
        return real_write(self, result)

    monkeypatch.setattr(tasks.Store, "write", filling)
    argv = [
        "--cases",
        "1",
        "--max-iter",
        "3",
        "--jobs",
        "1",
        "--no-figures",
        "--no-progress",
        "--t-final",
        "20",
        "--slew-time",
        str(20 / 3),
        "--rtol",
        "1e-7",
        "--out",
        str(tmp_path),
    ]
    assert cli.main(argv) == 2
    captured = capsys.readouterr()
    errors = [line for line in captured.out.splitlines() if line.startswith("error:")]
    assert errors == [
        f"error: cannot write {tmp_path / 'case_1.json'} (No space left on device): the run stops here; every "
        "file keeps its last saved iteration. Free some space, then continue with --resume."
    ]
    assert "Traceback" not in captured.out + captured.err
    assert store(tmp_path).read("1").record["iteration"] == written[0]  # valid, as last saved
    assert not (tmp_path / ".sweep.lock").exists() and not (tmp_path / "report.md").exists()

    # Space for the case files again, but not for evaluations.json: the report is still written.
    monkeypatch.setattr(tasks.Store, "write", real_write)

    def full(self):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(results.Values, "save", full)
    assert cli.main([*argv, "--resume"]) == 2
    said = capsys.readouterr().out
    assert f"error: cannot write {tmp_path / 'evaluations.json'} (No space left on device)" in said
    assert store(tmp_path).read("1").finished
    assert (tmp_path / "report.md").stat().st_size > 0 and not (
        tmp_path / "evaluations.json"
    ).exists()
    assert all(
        p.stat().st_size > 0 for p in tmp_path.iterdir() if p.is_file()
    )  # never a 0-byte file


@pytest.mark.loop
def test_a_cluster_whose_workers_outlive_dasks_timeout_is_closed_by_killing_them(capsys):
    """A sweep on a loaded machine lost its finished report to Dask's TimeoutError when a
    starved worker did not exit in time: now the worker process is killed and the close
    says so in one line."""
    worker = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])

    class Process:
        pid = worker.pid

    class Nanny:
        process = type("WorkerProcess", (), {"process": Process})()

    class StuckCluster:
        workers = {0: Nanny()}

        def close(self):
            raise TimeoutError

    try:
        cluster.close_cluster(StuckCluster())
        assert worker.wait(timeout=10) == -signal.SIGKILL
    finally:
        worker.kill()
    assert "killed 1 worker process(es)" in capsys.readouterr().err
