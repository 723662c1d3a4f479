"""The sweep's worker processes die with the sweep."""

import os
import signal
import subprocess
import sys
import time

PARENT = """
import multiprocessing, os, sys, tempfile, time
from concurrent.futures import ProcessPoolExecutor
from experiments.sweep import _init_worker

if __name__ == "__main__":
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(2, mp_context=ctx, initializer=_init_worker, initargs=(ctx.Value("i", 0), os.getpid(), tempfile.mkdtemp())) as pool:
        futures = [pool.submit(time.sleep, 60) for _ in range(2)]
        time.sleep(3)
        print(" ".join(str(p.pid) for p in pool._processes.values()), flush=True)
        time.sleep(60)
"""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie has exited; it only waits to be reaped.
    with open(f"/proc/{pid}/stat") as f:
        return f.read().split()[2] != "Z"


def test_workers_exit_when_the_sweep_is_killed():
    parent = subprocess.Popen([sys.executable, "-c", PARENT], stdout=subprocess.PIPE, text=True)
    workers = [int(p) for p in parent.stdout.readline().split()]
    assert len(workers) == 2 and all(_alive(p) for p in workers)
    parent.send_signal(signal.SIGKILL)
    parent.wait()
    deadline = time.monotonic() + 10
    while any(_alive(p) for p in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_alive(p) for p in workers)
