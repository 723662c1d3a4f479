"""Running tasks on Dask: an embedded `LocalCluster` by default, or any existing scheduler
(`dask scheduler` / `dask worker`, dask-jobqueue on SLURM or PBS).

[`run_all`][] runs [`Run`][experiments.engine.tasks.Run]s, the sweep's cases and the studies'
optimizations alike: each is one task; a run that starts from another's result (the
sweep's 9 and 11 from 5, a study's warm starts) takes that task's future as its argument,
so Dask orders them. Workers report every iteration as a Dask event; the client writes it
to the run's file (atomically) and shows it in the progress bar (on a terminal; otherwise
a line per finished run and a status line every minute), and writes each result as it
arrives. A run file that cannot be written (a full disk) ends the run at once with one
line, the files keeping their last good iteration. A worker that dies has its task rerun
on another worker by the scheduler (up to `distributed.scheduler.allowed-failures`
times), which is said in a line; the run then starts from where this command started it,
so its result is the same. [`compute`][] runs plain tasks (simulations) beside them,
keeping their values in a [`Values`][experiments.engine.results.Values] table.

An existing scheduler (`--scheduler`) is first asked who it is, within
[`CONNECT_TIMEOUT`][] seconds: an address that does not answer, or answers as something
other than a Dask scheduler, is refused with one line naming it.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import signal
import sys
import threading
import time
import traceback
import uuid
from pathlib import Path

import distributed.client
from distributed import Client, LocalCluster, get_worker, wait
from distributed.diagnostics.plugin import WorkerPlugin
from tqdm import tqdm

from . import tasks
from .results import ResultsError, Values
from .tasks import Run, RunResult, Store

PROGRESS_TOPIC = "csid-jax-iteration"
_FuturesCancelled = getattr(distributed.client, "FuturesCancelledError", ())
CONNECT_TIMEOUT = 10.0
"""Seconds an existing scheduler (`--scheduler`) has to answer before the sweep gives up."""
STATUS_INTERVAL = 60.0
"""Seconds between status lines of the running cases when stdout is not a terminal."""


class WorkerSetup(WorkerPlugin):
    """Before a worker's first task: `csid_jax.configure_cpu`, pinned when `pin` to the
    `int(worker name)`-th of the cores the process may use (the embedded cluster names
    its workers 0, 1, ...), and JAX's persistent compilation cache in `cache_dir`."""

    name = "csid-jax-worker-setup"

    def __init__(self, cache_dir: str | None = None, pin: bool = False):
        self.cache_dir, self.pin = cache_dir, pin

    def setup(self, worker):
        import csid_jax as cj

        core = None
        if self.pin and hasattr(os, "sched_getaffinity"):
            allowed = sorted(os.sched_getaffinity(0))  # the cores this process may use
            try:
                core = allowed[int(worker.name) % len(allowed)]
            except (TypeError, ValueError):
                core = None
        cj.configure_cpu(core=core)
        if self.cache_dir:
            use_compilation_cache(self.cache_dir)


def use_compilation_cache(folder) -> None:
    """Share compiled J and gradients between cases (and workers): the cases differ in
    array values (weights, mu, bounds) but mostly not in program, and loading a compiled
    program is far cheaper than compiling it again. The cache is `folder/.xla-cache`,
    unless the environment names one (`JAX_COMPILATION_CACHE_DIR`), which wins: a user's
    cache shared by every run, as the tests share theirs."""
    import jax

    if not os.environ.get("JAX_COMPILATION_CACHE_DIR"):
        jax.config.update("jax_compilation_cache_dir", str(Path(folder) / ".xla-cache"))


def _task(spec: dict, saved: dict | None, after: dict | None) -> dict:
    """The Dask task of one run (`tasks.run`): plain JSON in and out (any worker, any
    machine); each iteration is sent to the client as an event."""
    worker = get_worker()
    run = Run.from_json(spec)
    # One id per attempt: a second attempt of a run is Dask rerunning it (a lost worker).
    attempt = uuid.uuid4().hex

    def send(message: dict) -> None:
        # As JSON text: Dask's events travel as msgpack, which takes no str enums.
        worker.log_event(
            PROGRESS_TOPIC, json.dumps({"key": run.key, "attempt": attempt, **message})
        )

    send({"start": saved["iteration"] if saved is not None else 0})
    start = (
        RunResult.from_json(after, f"the result {run.after} passed to {run.key}")
        if after is not None
        else None
    )
    return tasks.run(
        run, saved, start, checkpoint=lambda result: send({"result": result.to_json()})
    ).to_json()


class _Progress:
    """Each running run's latest iteration, J and projected-gradient norm: a bar over
    runs on a terminal, else (unless `enabled` is False) a status line every `interval` s;
    a line per failed trial, per rerun and per finished run, each naming it "<noun> <key>".
    Writes each checkpoint to its file in `store` (never over a finished one); the first
    write that fails is kept in `error` and nothing more is written."""

    def __init__(
        self,
        store: Store,
        total: int,
        enabled: bool,
        noun: str = "case",
        interval: float = STATUS_INTERVAL,
    ):
        self.store, self.noun, self.lock = store, noun, threading.Lock()
        self.latest: dict[str, tuple[int, float, float]] = {}
        self.closed: set[str] = set()
        self.failures_shown: dict[str, int] = {}
        self.attempts: dict[str, str] = {}
        self.error: str | None = None
        # On a pipe or a file, a bar is one line of carriage returns: print lines instead.
        terminal = sys.stdout.isatty()
        self.interval = interval if enabled and not terminal else None
        self.shown = time.monotonic() if self.interval else 0.0
        self.bar = tqdm(
            total=total,
            desc=f"{noun}s",
            unit=noun,
            disable=not (enabled and terminal),
            dynamic_ncols=True,
        )

    def checkpoint(self, event) -> None:
        """A worker's event (`(time, JSON text)`): a run's start, or its latest iteration."""
        message = json.loads(event[1])
        with self.lock:
            if self.error is not None:
                return
            self._attempt(message)
            if "result" not in message:
                return
            result = RunResult.from_json(message["result"], "a worker's checkpoint")
            record = result.record
            previous = self.latest.get(result.key, (-1, 0.0, 0.0))[0]
            if result.key in self.closed or record["iteration"] < previous:
                return  # late: the run has finished (or a rerun restarted it behind)
            try:
                self.store.write(result)
            except OSError as error:  # a full disk, say: the run ends (run_all reads it)
                self.error = (
                    f"cannot write {self.store.path(result.key)} ({error.strerror or error})"
                )
                return
            failures = record.get("failures", [])
            for failure in failures[self.failures_shown.get(result.key, 0) :]:
                tqdm.write(
                    f"{self.noun} {result.key}: failed trial in iteration {failure['iteration']}: {failure['why']}"
                )
            self.failures_shown[result.key] = len(failures)
            last = record["history"][-1]
            self.latest[result.key] = (record["iteration"], last["f"], last["pg_norm"])
            self._show()

    def _attempt(self, message: dict) -> None:
        """Say so when a run starts a second time: Dask reruns it after losing its worker."""
        key, attempt = message.get("key"), message.get("attempt")
        if attempt is None or key in self.closed:
            return
        seen = self.attempts.setdefault(key, attempt)
        if seen != attempt:
            self.attempts[key] = attempt
            saved = self.latest.get(key, (None,))[0]
            kept = (
                f"; its file keeps iteration {saved} until the rerun passes it"
                if saved is not None
                else ""
            )
            start = message.get("start")
            where = (
                f" from iteration {start}, where this command started it"
                if start is not None
                else ""
            )
            tqdm.write(
                f"{self.noun} {key}: its worker was lost; Dask reruns it on another worker{where}{kept}"
            )

    def finish(self, key: str, line: str) -> None:
        with self.lock:
            self.closed.add(key)
            self.latest.pop(key, None)
            self.bar.update(1)
            tqdm.write(line)
            self._show(force=True)

    def _show(self, force: bool = False) -> None:
        running = "; ".join(
            f"{c}: it {i} J {f:.5g} pg {g:.1e}" for c, (i, f, g) in sorted(self.latest.items())
        )
        now = time.monotonic()
        if self.interval is not None:
            if running and now - self.shown >= self.interval:
                done = f"{len(self.closed)}/{self.bar.total} {self.noun}s done"  # a disabled bar counts nothing
                print(f"{time.strftime('%H:%M:%S')} {done}; running: {running}", flush=True)
                self.shown = now
            return
        self.bar.set_postfix_str(running, refresh=False)
        if force or now - self.shown > 0.5:  # at most two redraws a second
            self.bar.refresh()
            self.shown = now

    def close(self) -> None:
        self.bar.close()


def line(result: RunResult, noun: str = "case") -> str:
    """The finished run in a line, and where its rigid reference ends against the
    commanded attitude in a second (with a warning past a 2 % miss)."""
    name = f"{noun} {result.key}"
    if result.failure is not None:
        return f"{name}: FAILED: {result.failure['error']}"
    r, f = result.record, result.final
    text = (
        f"{name}: J {f['J0']:.4g} -> {f['Jf']:.4g}, {r['iteration']} it, "
        f"{r['n_gradients']} gradients + {r['n_values']} values, {r.get('n_failures', 0)} failed trials, "
        f"{r['reason']}, {r.get('elapsed', 0.0):.0f} s"
    )
    if f.get("slew") is not None:
        import csid_jax as cj

        text += f"\n{name}: {cj.SlewCheck.from_dict(f['slew'])}"
    return text


def write_error(what: str) -> ResultsError:
    return ResultsError(
        f"{what}: the run stops here; every file keeps its last saved iteration. "
        "Free some space, then continue with --resume."
    )


@contextlib.contextmanager
def connect(scheduler: str | None, jobs: int, out: Path):
    """A Dask client of `scheduler`, or of an embedded LocalCluster with `jobs` worker
    processes (one thread each, pinned one per core, compilation cache in `out`),
    closed (with the embedded cluster's processes) on leaving, Ctrl-C included.
    **Raises** `ResultsError` naming `scheduler` when it is not a Dask scheduler that
    answers within `CONNECT_TIMEOUT` s."""
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=jobs,
            threads_per_worker=1,
            processes=True,
            # ":0", not None (which still asks for 8787): a free port, so no warning when
            # another cluster's dashboard holds 8787.
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        )
        client = Client(cluster)
        cores = (
            len(os.sched_getaffinity(0))
            if hasattr(os, "sched_getaffinity")
            else os.cpu_count() or 1
        )
        client.register_plugin(WorkerSetup(cache_dir=str(out), pin=jobs <= cores))
    else:
        check_scheduler(scheduler)
        client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT:g}s")
        client.register_plugin(WorkerSetup(cache_dir=None, pin=False))
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            close_cluster(cluster)


def close_cluster(cluster) -> None:
    """Close an embedded cluster. A worker process that does not exit within Dask's
    timeout (starved of CPU on a loaded machine, or inside a long XLA call) is killed and
    said in one line on stderr, instead of a `TimeoutError` that would lose the finished
    run's report."""
    pids = []
    for nanny in dict(getattr(cluster, "workers", {})).values():
        pid = getattr(getattr(getattr(nanny, "process", None), "process", None), "pid", None)
        if pid is not None:
            pids.append(pid)
    try:
        cluster.close()
    except TimeoutError:  # asyncio.TimeoutError is this one on Python 3.11
        for pid in pids:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.kill(pid, signal.SIGKILL)
        print(
            f"note: the cluster's workers did not stop within Dask's timeout; killed {len(pids)} "
            "worker process(es). Every result was already written.",
            file=sys.stderr,
        )


def check_scheduler(address: str, timeout: float | None = None) -> None:
    """Ask `address` who it is, within `timeout` s (default `CONNECT_TIMEOUT`);
    **raises** `ResultsError` naming it unless a Dask scheduler answers (`Client` itself
    waits forever on a server that accepts the connection and says nothing, an HTTP
    server say)."""
    timeout = CONNECT_TIMEOUT if timeout is None else timeout
    from distributed.comm import connect as dask_connect
    from distributed.security import Security

    async def identity():
        comm = await asyncio.wait_for(
            dask_connect(address, timeout=timeout, **Security().get_connection_args("client")),
            timeout,
        )
        try:
            await asyncio.wait_for(comm.write({"op": "identity", "reply": True}), timeout)
            return await asyncio.wait_for(comm.read(), timeout)
        finally:
            comm.abort()

    try:
        reply = asyncio.run(identity())
    except TimeoutError:
        raise ResultsError(
            f"--scheduler {address}: no Dask scheduler answered within {timeout:g} s "
            "(is it a Dask scheduler's address, tcp://host:8786?)."
        ) from None
    except (OSError, ValueError, TypeError) as error:  # refused, unknown host, bad address
        raise ResultsError(f"--scheduler {address}: cannot connect ({_one_line(error)}).") from None
    except Exception as error:  # something answered, not in Dask's protocol
        raise ResultsError(
            f"--scheduler {address}: not a Dask scheduler ({type(error).__name__})."
        ) from None
    kind = reply.get("type") if isinstance(reply, dict) else None
    if kind != "Scheduler":
        raise ResultsError(
            f"--scheduler {address}: that is a Dask {kind or 'service'}, not a scheduler; give the scheduler's address."
        )


def _one_line(error: Exception) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def compute(client: Client, function, specs: list[dict], values: Values | None = None) -> list:
    """`function(spec)` of each of `specs` as Dask tasks, but for those whose value
    `values` already holds; new values go into `values` (saved by the caller). **Returns:**
    the values in order; a task that failed gives its exception instead (nothing kept)."""
    values = Values() if values is None else values
    missing = [s for s in specs if values.get(s) is None]
    futures = client.map(function, missing, pure=False)
    try:
        wait(futures)
    except KeyboardInterrupt:
        client.cancel(futures, force=True)
        raise
    errors = {}
    for spec, future in zip(missing, futures):
        if future.status == "finished":
            values.put(spec, future.result())
        else:
            errors[id(spec)] = future.exception()
    return [errors.get(id(s)) or values.get(s) for s in specs]


def run_all(
    client: Client,
    runs: list[Run],
    store: Store,
    *,
    saved: dict[str, RunResult] | None = None,
    progress: bool = True,
    noun: str = "case",
) -> dict[str, RunResult]:
    """Run `runs` on Dask, each after the run it starts from, continuing the `saved`
    results (by key; one that already answers its run is used as it is), writing every
    checkpoint and result into `store`.

    **Returns:** every result by key, in dependency order; a failed run (and every run
    that starts from it) has its `failure` set, the others still run. Ctrl-C cancels
    every task. **Raises** `ResultsError` at the first file that cannot be written.
    """
    by_key = {r.key: r for r in runs}
    if len(by_key) != len(runs):
        raise ValueError("Run keys must be unique.")
    for r in runs:
        if r.after is not None and r.after not in by_key:
            raise ValueError(f"Run {r.key!r} starts from {r.after!r}, which is not among the runs.")
    order = tasks.dependency_order(list(by_key), lambda key: by_key[key].after)
    saved = saved or {}
    bar = _Progress(store, len(order), progress, noun)
    results: dict[str, RunResult] = {}
    futures = {}
    client.subscribe_topic(PROGRESS_TOPIC, bar.checkpoint)
    try:
        for key in order:
            run, previous = by_key[key], saved.get(key)
            if previous is not None and previous.answers(run):
                results[key] = previous
                bar.finish(key, line(previous, noun))
                continue
            start = None if run.after is None else futures.get(run.after, results.get(run.after))
            futures[key] = client.submit(
                _task,
                run.to_json(),
                None if previous is None else previous.record,
                start.to_json() if isinstance(start, RunResult) else start,
                key=f"run-{key}-{os.getpid()}-{id(futures)}",
                pure=False,
            )
        _collect(futures, by_key, order, store, bar, results, noun)
    except (KeyboardInterrupt, ResultsError):
        client.cancel(list(futures.values()), force=True)
        raise
    finally:
        bar.close()
        with contextlib.suppress(Exception):  # the client may already be gone
            client.unsubscribe_topic(PROGRESS_TOPIC)
    return {key: results[key] for key in order}


def _collect(futures, by_key, order, store, bar, results, noun) -> None:
    """Write each result as it arrives; **raises** `ResultsError` at the first file that
    cannot be written (checked every second)."""
    names = {future.key: key for key, future in futures.items()}
    pending = set(futures.values())
    while pending:
        with contextlib.suppress(
            TimeoutError, _FuturesCancelled
        ):  # cancelled: collected as such below
            wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
        done = {f for f in pending if f.status != "pending"}
        pending -= done
        if bar.error is not None:
            raise write_error(bar.error)
        for future in sorted(done, key=lambda f: order.index(names[f.key])):
            key = names[future.key]
            try:
                results[key] = _result(future, by_key[key], results, store, bar, noun)
            except OSError as error:
                raise write_error(
                    f"cannot write {store.path(key)} ({error.strerror or error})"
                ) from None


def _result(future, run: Run, results: dict, store: Store, bar: _Progress, noun: str) -> RunResult:
    """The finished (or failed) run of `future`, written to its file; a failure keeps the
    file's last checkpoint, for --resume."""
    if future.status == "finished":
        result = RunResult.from_json(future.result(), f"{noun} {run.key}'s result")
        bar.finish(run.key, line(result, noun))  # close it to late checkpoints first
        store.write(result)
        return result
    error = future.exception()
    if run.after is not None and results.get(run.after, RunResult(run)).failure is not None:
        message, trace = f"starts from {noun} {run.after}, which failed", ""
    else:
        message, trace = (
            f"{type(error).__name__}: {error}",
            "".join(traceback.format_exception(error)),
        )
    bar.finish(run.key, f"{noun} {run.key}: FAILED: {message}")
    failure = {"error": message, "traceback": trace}
    try:
        base = store.read(run.key) or RunResult(run)
    except ResultsError:
        return RunResult(run, failure=failure)  # an unreadable file is left for inspection
    result = RunResult(run, base.record, None, failure)
    store.write(result)
    return result
