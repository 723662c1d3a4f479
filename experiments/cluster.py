"""Running many cases on Dask: an embedded `LocalCluster` by default, or any existing
scheduler (`dask scheduler` / `dask worker`, dask-jobqueue on SLURM or PBS).

Each case is one task; a case that starts from another's result (9 and 11 from 5) takes
that task's future as its argument, so Dask orders them. Workers report every iteration
as a Dask event; the client writes it to the case file (atomically) and shows it in the
progress bar, and writes each result as it arrives. A worker that dies has its case
rerun on another worker by the scheduler (up to `distributed.scheduler.allowed-failures`
times); the case then starts from its beginning, so its result is the same.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import threading
import time
import traceback
from pathlib import Path

from distributed import Client, LocalCluster, as_completed, get_worker
from distributed.diagnostics.plugin import WorkerPlugin
from tqdm import tqdm

from .cases import get_case, run_order
from .evaluations import evaluate
from .results import CaseResult, case_path, read_case, write_case
from .runner import RunOptions, run_case

PROGRESS_TOPIC = "csid-jax-iteration"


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

    def checkpoint(result: CaseResult) -> None:
        if worker is not None:
            # As JSON text: Dask's events travel as msgpack, which takes no str enums.
            worker.log_event(PROGRESS_TOPIC, json.dumps(result.to_json()))

    saved_result = CaseResult.from_json(saved) if saved is not None else None
    start_xi = start["final"]["xi"] if start is not None else None
    return run_case(case_id, options, saved=saved_result, start_xi=start_xi, checkpoint=checkpoint).to_json()


class _Progress:
    """A bar over cases, and each running case's latest iteration, J and projected-
    gradient norm; a line per failed trial; writes each checkpoint to its case file
    (never over a finished one)."""

    def __init__(self, out: Path, total: int, enabled: bool):
        self.out, self.lock = out, threading.Lock()
        self.latest: dict[str, tuple[int, float, float]] = {}
        self.closed: set[str] = set()
        self.failures_shown: dict[str, int] = {}
        self.shown = 0.0
        self.bar = tqdm(total=total, desc="cases", unit="case", disable=not enabled, dynamic_ncols=True)

    def checkpoint(self, event) -> None:
        _, text = event
        result = CaseResult.from_json(json.loads(text), "a worker's checkpoint")
        record = result.record
        with self.lock:
            previous = self.latest.get(result.case, (-1, 0.0, 0.0))[0]
            if result.case in self.closed or record["iteration"] < previous:
                return  # late: the case has finished (or a rerun restarted it behind)
            write_case(self.out, result)
            failures = record.get("failures", [])
            for failure in failures[self.failures_shown.get(result.case, 0) :]:
                tqdm.write(f"case {result.case}: failed trial in iteration {failure['iteration']}: {failure['why']}")
            self.failures_shown[result.case] = len(failures)
            last = record["history"][-1]
            self.latest[result.case] = (record["iteration"], last["f"], last["pg_norm"])
            self._show()

    def finish(self, case_id: str, line: str) -> None:
        with self.lock:
            self.closed.add(case_id)
            self.latest.pop(case_id, None)
            self.bar.update(1)
            tqdm.write(line)
            self._show(force=True)

    def _show(self, force: bool = False) -> None:
        running = "; ".join(f"{c}: it {i} J {f:.5g} pg {g:.1e}" for c, (i, f, g) in sorted(self.latest.items()))
        self.bar.set_postfix_str(running, refresh=False)
        now = time.monotonic()
        if force or now - self.shown > 0.5:  # at most two redraws a second
            self.bar.refresh()
            self.shown = now

    def close(self) -> None:
        self.bar.close()


def _line(result: CaseResult) -> str:
    if result.failure is not None:
        return f"case {result.case}: FAILED: {result.failure['error']}"
    r, f = result.record, result.final
    return (
        f"case {result.case}: J {f['J0']:.4g} -> {f['Jf']:.4g}, {r['iteration']} it, "
        f"{r['n_gradients']} gradients + {r['n_values']} values, {r['n_failures']} failed trials, "
        f"{r['reason']}, {r['elapsed']:.0f} s"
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
    closed (with the embedded cluster's processes) on leaving, Ctrl-C included."""
    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=jobs,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.ERROR,
        )
        client = Client(cluster)
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
        client.register_plugin(WorkerSetup(cache_dir=str(out), pin=jobs <= cores))
    else:
        client = Client(scheduler, timeout="30s")
        client.register_plugin(WorkerSetup(cache_dir=None, pin=False))
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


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
        for future in as_completed(list(futures.values())):
            cid = names[future.key]
            if future.status == "finished":
                result = CaseResult.from_json(future.result(), f"case {cid}'s result")
                bar.finish(cid, _line(result))  # close it to late checkpoints first
                write_case(out, result)
            else:
                error = future.exception()
                dep = get_case(cid).depends_on
                if dep is not None and futures[dep].status == "error":
                    message, trace = f"starts from case {dep}, which failed", ""
                else:
                    message = f"{type(error).__name__}: {error}"
                    trace = "".join(traceback.format_exception(error))
                bar.finish(cid, f"case {cid}: FAILED: {message}")
                result = _failure(out, cid, message, trace)
            results[cid] = result
    except KeyboardInterrupt:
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
