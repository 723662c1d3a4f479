"""The sweep on an existing Dask cluster (a scheduler and two workers started here as
subprocesses) gives the embedded cluster's results, also when a worker is killed in the
middle of a case (Dask reruns the case on another worker)."""

import os
import signal
import subprocess
import sys
import threading
import time

import pytest
from distributed import Client

from experiments import sweep
from experiments.cases import store

pytestmark = pytest.mark.slow  # Dask clusters and the sweep on them

ARGV = [
    "--cases",
    "1",
    "--no-figures",
    "--no-progress",
    "--t-final",
    "20",
    "--slew-time",
    str(20 / 3),
    "--rtol",
    "1e-7",
]


@pytest.fixture(scope="module")
def scheduler(tmp_path_factory):
    folder = tmp_path_factory.mktemp("dask")
    address_file = folder / "scheduler.json"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL, "cwd": folder}
    processes = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_scheduler",
                "--scheduler-file",
                str(address_file),
                "--port",
                "0",
                "--no-dashboard",
            ],
            **quiet,
        )
    ]
    deadline = time.monotonic() + 60
    while not address_file.exists() and time.monotonic() < deadline:
        time.sleep(0.2)
    for _ in range(2):
        processes.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_worker",
                    "--scheduler-file",
                    str(address_file),
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                ],
                **quiet,
            )
        )
    try:
        with Client(scheduler_file=str(address_file), timeout="60s") as client:
            client.wait_for_workers(2, timeout=120)
            address = client.scheduler.address
        yield address
    finally:
        for process in processes:
            process.terminate()
        for process in processes:
            process.wait(timeout=60)


@pytest.fixture(scope="module")
def embedded_result(tmp_path_factory):
    out = tmp_path_factory.mktemp("embedded")
    assert sweep.main([*ARGV, "--max-iter", "6", "--jobs", "1", "--out", str(out)]) == 0
    return store(out).read("1")


def _assert_same(a, b):
    assert (
        a.record["iteration"] == b.record["iteration"] and a.record["reason"] == b.record["reason"]
    )
    assert [h["f"] for h in a.record["history"]] == [h["f"] for h in b.record["history"]]
    assert [h["z"] for h in a.record["history"]] == [h["z"] for h in b.record["history"]]
    assert (a.record["n_values"], a.record["n_gradients"]) == (
        b.record["n_values"],
        b.record["n_gradients"],
    )
    assert a.final == b.final


def test_sweep_on_an_existing_cluster_matches_the_embedded_one(
    scheduler, embedded_result, tmp_path
):
    assert (
        sweep.main([*ARGV, "--max-iter", "6", "--scheduler", scheduler, "--out", str(tmp_path)])
        == 0
    )
    _assert_same(store(tmp_path).read("1"), embedded_result)


def test_a_worker_killed_mid_case_changes_nothing(scheduler, embedded_result, tmp_path, capsys):
    status = {}
    argv = [*ARGV, "--max-iter", "6", "--scheduler", scheduler, "--out", str(tmp_path)]
    # A daemon: should the sweep hang, the test fails and pytest can still exit.
    run = threading.Thread(target=lambda: status.update(code=sweep.main(argv)), daemon=True)
    run.start()
    path = tmp_path / "case_1.json"
    killed = None
    with Client(scheduler) as client:
        deadline = time.monotonic() + 300
        while killed is None and time.monotonic() < deadline and run.is_alive():
            if path.exists():
                busy = [
                    w
                    for w, keys in client.processing().items()
                    if any("run-1-" in str(k) for k in keys)
                ]
                record = store(tmp_path).read("1").record
                # Mid-case (iteration 1 or 2 of 6), far from the task's end: a kill while
                # the result is in transfer can leave the future stuck (dask/distributed#3196).
                if busy and record["reason"] is None and 1 <= record["iteration"] <= 2:
                    killed = client.run(os.getpid, workers=busy)[busy[0]]
                    os.kill(killed, signal.SIGKILL)
            time.sleep(0.05)
    run.join(timeout=600)
    assert killed is not None, "the case finished before a worker could be killed"
    assert status["code"] == 0
    _assert_same(store(tmp_path).read("1"), embedded_result)
    # Said, not silent: the case is rerun from where this sweep started it.
    reruns = [line for line in capsys.readouterr().out.splitlines() if "worker was lost" in line]
    assert len(reruns) == 1 and reruns[0].startswith(
        "case 1: its worker was lost; Dask reruns it"
    ), reruns


def test_ctrl_c_cancels_the_sweep_and_leaves_no_process(tmp_path):
    import psutil

    command = [
        sys.executable,
        "-m",
        "experiments.sweep",
        *ARGV,
        "--max-iter",
        "200",
        "--gtol",
        "0",
        "--jobs",
        "2",
        "--out",
        str(tmp_path),
    ]
    # SIGINT as a terminal's Ctrl-C delivers it (a shell's background job inherits it ignored).
    sweep_process = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    path = tmp_path / "case_1.json"
    deadline = time.monotonic() + 300
    while not path.exists() and time.monotonic() < deadline and sweep_process.poll() is None:
        time.sleep(0.1)
    assert path.exists() and sweep_process.poll() is None, "the case did not start"
    children = psutil.Process(sweep_process.pid).children(recursive=True)
    assert children  # the embedded cluster's worker processes
    sweep_process.send_signal(signal.SIGINT)
    output, _ = sweep_process.communicate(timeout=120)
    assert sweep_process.returncode == 130, output
    assert "--resume" in output
    gone, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, [p.pid for p in alive]
    assert store(tmp_path).read("1").record["reason"] is None  # the last checkpoint, for --resume


def test_the_scheduler_probe_knows_a_scheduler_from_a_worker(scheduler):
    from experiments.engine.cluster import check_scheduler
    from experiments.engine.results import ResultsError

    check_scheduler(scheduler)  # answers as a scheduler
    with Client(scheduler) as client:
        worker = next(iter(client.scheduler_info()["workers"]))
    with pytest.raises(ResultsError, match="that is a Dask Worker, not a scheduler"):
        check_scheduler(worker)
