"""Running many cases on Dask: an embedded `LocalCluster` by default, or any existing
scheduler (`dask scheduler` / `dask worker`, dask-jobqueue on SLURM or PBS).

Each case is one task; a case that starts from another's result (9 and 11 from 5) takes
that task's future as its argument, so Dask orders them. Workers report every iteration
as a Dask event; the client writes it to the case file (atomically) and shows it in the
progress bar (on a terminal; otherwise a line per finished case and a status line every
minute), and writes each result as it arrives. A case file that cannot be written (a full
disk) ends the run at once with one line, the files keeping their last good iteration.
A worker that dies has its case rerun on another worker by the scheduler (up to
`distributed.scheduler.allowed-failures` times), which is said in a line; the case then
starts from where this sweep started it, so its result is the same.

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

from .cases import get_case, run_order
from .evaluations import evaluate
from .results import CaseResult, ResultsError, case_path, read_case, write_case
from .runner import RunOptions, run_case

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
    array values (weights, mu, bounds) but mostly not in program, and one compile costs
    5-20 s against ~0.1 s to load it."""
    import jax

    jax.config.update("jax_compilation_cache_dir", str(Path(folder) / ".xla-cache"))


def _case_task(case_id: str, options: RunOptions, saved: dict | None, start: dict | None) -> dict:
    """The Dask task of one case: plain JSON in and out (any worker, any machine)."""
    try:
        worker = get_worker()
    except ValueError:  # run outside a worker (tests): no events
        worker = None

    # One id per attempt: a second attempt of a case is Dask rerunning it (a lost worker).
    attempt = uuid.uuid4().hex
    start_iteration = (saved.get("record") or {}).get("iteration", 0) if saved is not None else 0

    def send(message: dict) -> None:
        if worker is not None:
            # As JSON text: Dask's events travel as msgpack, which takes no str enums.
            worker.log_event(PROGRESS_TOPIC, json.dumps({"case": case_id, "attempt": attempt, **message}))

    def checkpoint(result: CaseResult) -> None:
        send({"result": result.to_json()})

    send({"start": start_iteration})
    saved_result = CaseResult.from_json(saved) if saved is not None else None
    start_xi = start["final"]["xi"] if start is not None else None
    return run_case(case_id, options, saved=saved_result, start_xi=start_xi, checkpoint=checkpoint).to_json()


class _Progress:
    """Each running case's latest iteration, J and projected-gradient norm: a bar over
    cases on a terminal, else (unless `enabled` is False) a status line every
    `interval` s; a line per failed trial, per rerun and per finished case. Writes each
    checkpoint to its case file (never over a finished one); the first write that fails
    is kept in `error` and nothing more is written."""

    def __init__(self, out: Path, total: int, enabled: bool, interval: float = STATUS_INTERVAL):
        self.out, self.lock = out, threading.Lock()
        self.latest: dict[str, tuple[int, float, float]] = {}
        self.closed: set[str] = set()
        self.failures_shown: dict[str, int] = {}
        self.attempts: dict[str, str] = {}
        self.error: str | None = None
        # On a pipe or a file, a bar is one line of carriage returns: print lines instead.
        terminal = sys.stdout.isatty()
        self.interval = interval if enabled and not terminal else None
        self.shown = time.monotonic() if self.interval else 0.0
        self.bar = tqdm(total=total, desc="cases", unit="case", disable=not (enabled and terminal), dynamic_ncols=True)

    def checkpoint(self, event) -> None:
        _, text = event
        message = json.loads(text)
        if "format" in message:  # a bare case, as tests send it
            message = {"case": message["case"], "result": message}
        with self.lock:
            if self.error is not None:
                return
            self._attempt(message)
            if "result" not in message:
                return
            result = CaseResult.from_json(message["result"], "a worker's checkpoint")
            record = result.record
            previous = self.latest.get(result.case, (-1, 0.0, 0.0))[0]
            if result.case in self.closed or record["iteration"] < previous:
                return  # late: the case has finished (or a rerun restarted it behind)
            try:
                write_case(self.out, result)
            except OSError as error:  # a full disk, say: the run ends (run_cases reads it)
                self.error = f"cannot write {case_path(self.out, result.case)} ({error.strerror or error})"
                return
            failures = record.get("failures", [])
            for failure in failures[self.failures_shown.get(result.case, 0) :]:
                tqdm.write(f"case {result.case}: failed trial in iteration {failure['iteration']}: {failure['why']}")
            self.failures_shown[result.case] = len(failures)
            last = record["history"][-1]
            self.latest[result.case] = (record["iteration"], last["f"], last["pg_norm"])
            self._show()

    def _attempt(self, message: dict) -> None:
        """Say so when a case starts a second time: Dask reruns it after losing its worker."""
        case, attempt = message.get("case"), message.get("attempt")
        if attempt is None or case in self.closed:
            return
        seen = self.attempts.setdefault(case, attempt)
        if seen != attempt:
            self.attempts[case] = attempt
            saved = self.latest.get(case, (None,))[0]
            kept = f"; its case file keeps iteration {saved} until the rerun passes it" if saved is not None else ""
            start = message.get("start")
            where = f" from iteration {start}, where this sweep started it" if start is not None else ""
            tqdm.write(f"case {case}: its worker was lost; Dask reruns the case on another worker{where}{kept}")

    def finish(self, case_id: str, line: str) -> None:
        with self.lock:
            self.closed.add(case_id)
            self.latest.pop(case_id, None)
            self.bar.update(1)
            tqdm.write(line)
            self._show(force=True)

    def _show(self, force: bool = False) -> None:
        running = "; ".join(f"{c}: it {i} J {f:.5g} pg {g:.1e}" for c, (i, f, g) in sorted(self.latest.items()))
        now = time.monotonic()
        if self.interval is not None:
            if running and now - self.shown >= self.interval:
                done = f"{len(self.closed)}/{self.bar.total} cases done"  # a disabled bar counts nothing
                print(f"{time.strftime('%H:%M:%S')} {done}; running: {running}", flush=True)
                self.shown = now
            return
        self.bar.set_postfix_str(running, refresh=False)
        if force or now - self.shown > 0.5:  # at most two redraws a second
            self.bar.refresh()
            self.shown = now

    def close(self) -> None:
        self.bar.close()


def _line(result: CaseResult) -> str:
    """The finished case in a line, and where its rigid reference ends against the
    commanded attitude in a second (with a warning past a 2 % miss)."""
    if result.failure is not None:
        return f"case {result.case}: FAILED: {result.failure['error']}"
    r, f = result.record, result.final
    line = (
        f"case {result.case}: J {f['J0']:.4g} -> {f['Jf']:.4g}, {r['iteration']} it, "
        f"{r['n_gradients']} gradients + {r['n_values']} values, {r.get('n_failures', 0)} failed trials, "
        f"{r['reason']}, {r.get('elapsed', 0.0):.0f} s"
    )
    if f.get("slew") is not None:
        import csid_jax as cj

        line += f"\ncase {result.case}: {cj.SlewCheck.from_dict(f['slew'])}"
    return line


def _collect(future, cid: str, futures: dict, out: Path, bar: _Progress) -> CaseResult:
    """The finished (or failed) case of `future`, written to its case file."""
    if future.status == "finished":
        result = CaseResult.from_json(future.result(), f"case {cid}'s result")
        bar.finish(cid, _line(result))  # close it to late checkpoints first
        write_case(out, result)
        return result
    error = future.exception()
    dep = get_case(cid).depends_on
    if dep is not None and futures[dep].status == "error":
        message, trace = f"starts from case {dep}, which failed", ""
    else:
        message = f"{type(error).__name__}: {error}"
        trace = "".join(traceback.format_exception(error))
    bar.finish(cid, f"case {cid}: FAILED: {message}")
    return _failure(out, cid, message, trace)


def _write_error(what: str) -> ResultsError:
    return ResultsError(
        f"{what}: the run stops here; every case file keeps its last saved iteration. "
        "Free some space, then continue with --resume."
    )


def _failure(out: Path, case_id: str, error: str, trace: str) -> CaseResult:
    """Record a failure in the case file, keeping its last checkpoint for --resume."""
    path = case_path(out, case_id)
    base = CaseResult(case_id)
    if path.exists():
        try:
            base = read_case(path)
        except ValueError:
            return CaseResult(case_id, failure={"error": error, "traceback": trace})  # left for inspection
    base.failure = {"error": error, "traceback": trace}
    base.final = None
    write_case(out, base)
    return base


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
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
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
            cluster.close()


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
            dask_connect(address, timeout=timeout, **Security().get_connection_args("client")), timeout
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
        raise ResultsError(f"--scheduler {address}: not a Dask scheduler ({type(error).__name__}).") from None
    kind = reply.get("type") if isinstance(reply, dict) else None
    if kind != "Scheduler":
        raise ResultsError(
            f"--scheduler {address}: that is a Dask {kind or 'service'}, not a scheduler; give the scheduler's address."
        )


def _one_line(error: Exception) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def evaluate_all(client: Client, specs: list[dict]) -> list[dict]:
    """Run the [`experiments.evaluations.evaluate`][] specs as tasks; **returns** their
    values in order."""
    futures = client.map(evaluate, specs, pure=False)
    try:
        return client.gather(futures)
    except KeyboardInterrupt:
        client.cancel(futures, force=True)
        raise


def run_cases(
    client: Client,
    case_ids: list[str],
    options: RunOptions,
    out: Path,
    *,
    saved: dict[str, CaseResult] | None = None,
    progress: bool = True,
) -> tuple[dict[str, CaseResult], dict[str, CaseResult]]:
    """Run `case_ids` (and the cases they start from) on Dask, continuing `saved` ones.

    **Returns:** `(finished, failed)` by case id, in run order. Ctrl-C cancels every
    task and closes the embedded cluster (no process is left behind).
    """
    saved = saved or {}
    order = run_order(case_ids)
    bar = _Progress(out, len(order), progress)
    results: dict[str, CaseResult] = {}
    futures = {}
    try:
        _submit_and_collect(client, order, options, out, saved, bar, futures, results)
    except (KeyboardInterrupt, ResultsError):
        client.cancel(list(futures.values()), force=True)
        raise
    finally:
        bar.close()
        try:
            client.unsubscribe_topic(PROGRESS_TOPIC)
        except Exception:  # the client may already be gone
            pass
    ordered = {cid: results[cid] for cid in order}
    finished = {c: r for c, r in ordered.items() if r.failure is None}
    failed = {c: r for c, r in ordered.items() if r.failure is not None}
    return finished, failed


def _submit_and_collect(client, order, options, out, saved, bar, futures, results) -> None:
    """Submit every case, then write each result as it arrives; **raises** `ResultsError`
    at the first case file that cannot be written (checked every second)."""
    client.subscribe_topic(PROGRESS_TOPIC, bar.checkpoint)
    for cid in order:
        dep = get_case(cid).depends_on
        previous = saved.get(cid)
        futures[cid] = client.submit(
            _case_task,
            cid,
            options,
            previous.to_json() if previous is not None else None,
            futures[dep] if dep is not None else None,
            key=f"case-{cid}-{os.getpid()}-{id(futures)}",
            pure=False,
        )
    names = {future.key: cid for cid, future in futures.items()}
    pending = set(futures.values())
    while pending:
        with contextlib.suppress(TimeoutError, _FuturesCancelled):  # cancelled: collected as such below
            wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
        done = {f for f in pending if f.status != "pending"}
        pending -= done
        if bar.error is not None:
            raise _write_error(bar.error)
        for future in sorted(done, key=lambda f: order.index(names[f.key])):
            cid = names[future.key]
            try:
                results[cid] = _collect(future, cid, futures, out, bar)
            except OSError as error:
                raise _write_error(f"cannot write {case_path(out, cid)} ({error.strerror or error})") from None
