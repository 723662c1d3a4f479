"""Reproduce the paper's Section V: all eleven cases, tables side by side, figures.

    python -m experiments.sweep [--cases 1,2,...] [--optimizer gauss-newton|spg|bfgs|paper|adam]
        [--max-iter N] [--gtol TOL] [--out DIR] [--no-orbit] [--resume] [--jobs N]

--resume also continues a case that stopped on the iteration limit when --max-iter is
now larger.

Writes into --out: case_<id>.json per case (history of J and gamma, final design,
mass, stopping reason, timing, evaluation counts), report.md, and fig*.png. The
headline comparison reruns cases 1 and 10 with orbital dynamics unmodeled (mu = 0)
unless --no-headline; the well-posed UU reruns 7-mass and 8-mass (mass weight 0.1 per
kg) run with cases 7 and 8 unless --no-uu-mass. --jobs runs that many cases at once,
each in its own process. Every file is written atomically; after a crash or Ctrl-C,
--resume continues each case from its last completed iteration.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import threading
import time
import traceback
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
from tqdm import tqdm

import csid_jax as cj

from .cases import CASE_IDS, HEADLINE_IDS, WELL_POSED_UU_IDS, get_case, run_order


def write_atomic(path: Path, text: str) -> None:
    """Write `text` to `path` so that a reader sees the old or the new file, never half."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def make_optimizer(name: str):
    if name not in cj.OPTIMIZERS:
        raise SystemExit(f"--optimizer must be one of {sorted(cj.OPTIMIZERS)}, got {name!r}")
    return cj.OPTIMIZERS[name]()


def summarize(record: dict, case, scenario: cj.Scenario) -> dict:
    z = np.array(record["state"]["z"])
    gamma = cj.from_scaled(z, 10)
    z0 = np.array(record["history"][0]["z"])
    return {
        "xi": [float(v) for v in gamma[:10]],
        "gains": [float(v) for v in gamma[10:]],
        "beam_mass": float(cj.beam_mass(np.asarray(gamma[:10]), scenario)),
        "beam_mass_initial": float(cj.beam_mass(np.asarray(z0[:10]), scenario)),
        "J0": record["history"][0]["f"],
        "Jf": record["history"][-1]["f"],
        "pg_norm": record["history"][-1]["pg_norm"],
        "iterations": record["iteration"],
    }


def run_case(
    case_id: str,
    out: Path,
    *,
    optimizer: str | None = None,
    max_iter: int = 1000,
    gtol: float = 1e-3,
    orbit: bool = True,
    resume: bool = False,
    finished: dict | None = None,
    scenario_overrides: dict | None = None,
    interrupt_after: int | None = None,
    progress: bool = True,
    position: int | None = None,
) -> dict:
    """Optimise one case, checkpointing `out/case_<id>.json` after every iteration."""
    finished = {} if finished is None else finished
    case = get_case(case_id, orbit=orbit)
    optimizer = optimizer or case.default_optimizer
    overrides = scenario_overrides or {}
    scenario = case.scenario(**overrides)
    path = out / f"case_{case_id}.json"
    saved = None
    if resume and path.exists():
        try:
            saved = json.loads(path.read_text())
        except ValueError as error:
            raise ValueError(f"{path} is not a readable case file ({error}); move it away to rerun the case.") from None
    if saved is not None and "record" not in saved:
        saved = None  # it failed before its first iteration: start again
    if saved is not None:
        done = saved["record"]["reason"]
        if done is not None and not (done == "iteration limit" and saved["record"]["iteration"] < max_iter):
            return saved
        if saved["optimizer"] != optimizer:
            raise SystemExit(
                f"{path} was run with --optimizer {saved['optimizer']}; resume it with the same optimizer "
                "or use another --out."
            )
    gamma0 = case.initial_design(finished)
    constraint = case.constraint(gamma0)
    problem = cj.Problem(scenario, constraint)
    opt = make_optimizer(optimizer)
    bar = tqdm(total=max_iter, desc=f"case {case_id}", disable=not progress, leave=True, position=position)
    meta = {
        "case": case_id,
        "constraints": case.constraints,
        "initial": case.initial,
        "index": case.index,
        "orbit": case.orbit,
        "optimizer": optimizer,
        "max_iter": max_iter,
        "gtol": gtol,
        "scenario_overrides": overrides,
        "mass_weight": float(scenario.mass_weight),
        "area_sum": float(constraint.area_sum),
    }

    def checkpoint(record):
        h = record["history"][-1]
        bar.n = record["iteration"]
        bar.set_postfix(J=f"{h['f']:.5g}", pg=f"{h['pg_norm']:.2e}", t=f"{record['elapsed']:.0f}s")
        bar.refresh()
        write_atomic(path, json.dumps({**meta, "record": record}))
        if interrupt_after is not None and record["iteration"] >= interrupt_after and record["reason"] is None:
            raise KeyboardInterrupt

    state = saved["record"] if saved is not None else None
    # Cases 7-8 have no finite minimizer at any sensible mass: stop them when J still
    # falls along the mass ray (areas x4), checked every 20 iterations.
    stop = cj.MassRayStop(problem) if case.unbounded_mass else None
    record = cj.minimize(
        problem,
        opt,
        cj.to_scaled(gamma0, 10),
        max_iter=max_iter,
        gtol=gtol,
        state=state,
        callback=checkpoint,
        stop=stop,
    )
    bar.close()
    result = {**meta, "record": record, "final": summarize(record, case, scenario)}
    write_atomic(path, json.dumps(result))
    return result


def run_case_guarded(case_id: str, out: Path, **kwargs) -> dict:
    """[`run_case`][], but a case that fails comes back as `{"case", "failure": {"error",
    "traceback"}}` (plain strings, so it always crosses a process boundary) and is
    recorded in its case file beside the last completed iteration; Ctrl-C still stops."""
    try:
        return run_case(case_id, out, **kwargs)
    except (Exception, SystemExit) as error:
        return record_failure(out, case_id, f"{type(error).__name__}: {error}", traceback.format_exc())


def record_failure(out: Path, case_id: str, error: str, trace: str) -> dict:
    """Add `failure` to `out/case_<id>.json` (kept: `--resume` continues from its record)."""
    path = out / f"case_{case_id}.json"
    failure = {"error": error, "traceback": trace}
    if not path.exists():
        write_atomic(path, json.dumps({"case": case_id, "failure": failure}))
        return {"case": case_id, "failure": failure}
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {"case": case_id, "failure": failure}  # unreadable: left as it is, for inspection
    write_atomic(path, json.dumps({**data, "failure": failure}))
    return {"case": case_id, "failure": failure}


_WORKER_SLOT: int | None = None


def _exit_with_parent(parent: int) -> None:
    # A worker whose sweep was killed (not Ctrl-C'd) would go on writing case files.
    while os.getppid() == parent:
        time.sleep(0.5)
    os._exit(1)


def use_compilation_cache(out: Path) -> None:
    """Share compiled J and gradients between the cases (and workers) of a sweep: the
    cases differ in array values (weights, mu, bounds) but mostly not in program, and one
    compile costs 5-20 s against ~0.1 s to load it. The cache lives in the results folder,
    so each fresh folder starts cold."""
    import jax

    jax.config.update("jax_compilation_cache_dir", str(Path(out) / ".xla-cache"))


def _init_worker(counter, parent: int, out: str) -> None:
    # Each worker process draws its own progress-bar row and dies with the sweep
    # (`parent` is passed in: by the time this runs the sweep may already be gone).
    global _WORKER_SLOT
    with counter.get_lock():
        _WORKER_SLOT = counter.value
        counter.value += 1
    # One worker per core, each pinned to its own: XLA's threads never cross cores.
    cj.configure_cpu(core=_WORKER_SLOT)
    use_compilation_cache(Path(out))
    threading.Thread(target=_exit_with_parent, args=(parent,), daemon=True).start()


def _run_in_worker(case_id: str, kwargs: dict) -> dict:
    return run_case_guarded(case_id, position=_WORKER_SLOT, **kwargs)


def _report_line(cid: str, result: dict, wall: float) -> str:
    if "failure" in result:
        return f"case {cid}: FAILED after {wall:.0f} s: {result['failure']['error']}"
    r = result["record"]
    return (
        f"case {cid}: J {result['final']['J0']:.4g} -> {result['final']['Jf']:.4g}, "
        f"{r['iteration']} it, {r['n_gradients']} gradients + {r['n_values']} values, "
        f"{r['reason']}, {wall:.0f} s"
    )


def _dependency_failure(out: Path, cid: str, dep: str) -> dict:
    return record_failure(out, cid, f"starts from case {dep}, which failed", "")


def run_cases(case_ids: list[str], jobs: int = 1, **kwargs) -> tuple[dict[str, dict], dict[str, dict]]:
    """Run `case_ids` (dependencies first) with [`run_case_guarded`][], `jobs` at a time.

    With `jobs > 1` each case runs in its own spawned process (JAX does not survive a
    fork); a case that starts from another case's result waits for it. A case that
    fails (or whose worker dies) fails alone: the others finish.

    **Returns:** `(finished, failed)`, each by case id; `failed[cid]["failure"]` holds
    `error` and `traceback`.
    """
    results: dict[str, dict] = {}
    order = run_order(case_ids)

    def finish(cid: str, result: dict, wall: float) -> None:
        results[cid] = result
        tqdm.write(_report_line(cid, result, wall))

    def failed_dependency(cid: str) -> str | None:
        dep = get_case(cid).depends_on
        return dep if dep is not None and dep in results and "failure" in results[dep] else None

    if jobs <= 1:
        for cid in order:
            t0 = time.perf_counter()
            dep = failed_dependency(cid)
            if dep is not None:
                finish(cid, _dependency_failure(kwargs["out"], cid, dep), 0.0)
                continue
            finish(cid, run_case_guarded(cid, finished=results, **kwargs), time.perf_counter() - t0)
    else:
        _run_pool(order, jobs, kwargs, results, finish, failed_dependency)
    ordered = {cid: results[cid] for cid in run_order(case_ids)}
    finished = {c: r for c, r in ordered.items() if "failure" not in r}
    failed = {c: r for c, r in ordered.items() if "failure" in r}
    return finished, failed


def _run_pool(order, jobs, kwargs, results, finish, failed_dependency) -> None:
    # Slowest constraint sets first, so the short cases fill the gaps at the end.
    order = sorted(order, key=lambda cid: "UU UC CC CU".split().index(get_case(cid).constraints))
    ctx = multiprocessing.get_context("spawn")
    counter = ctx.Value("i", 0)

    def new_pool():
        return ProcessPoolExecutor(jobs, mp_context=ctx, initializer=_init_worker, initargs=(counter, os.getpid(), str(kwargs["out"])))

    pool = new_pool()
    running: dict = {}
    try:
        while order or running:
            for cid in list(order):
                dep = get_case(cid).depends_on
                if failed_dependency(cid) is not None:
                    order.remove(cid)
                    finish(cid, _dependency_failure(kwargs["out"], cid, dep), 0.0)
                elif len(running) < jobs and (dep is None or dep in results):
                    deps = {dep: results[dep]} if dep else {}
                    future = pool.submit(_run_in_worker, cid, {**kwargs, "finished": deps})
                    running[future] = (cid, time.perf_counter())
                    order.remove(cid)
            if not running:
                continue
            done, _ = wait(running, return_when=FIRST_COMPLETED)
            broken = False
            for future in done:
                cid, t0 = running.pop(future)
                error = future.exception()
                if error is None:
                    result = future.result()
                else:  # the worker died (killed, out of memory) or the result did not arrive
                    trace = "".join(traceback.format_exception(error))
                    result = record_failure(kwargs["out"], cid, f"{type(error).__name__}: {error}", trace)
                    broken |= isinstance(error, BrokenProcessPool)
                finish(cid, result, time.perf_counter() - t0)
            if broken:
                # Every case of a broken pool fails with it; the rest get a new pool.
                for future, (cid, t0) in list(running.items()):
                    running.pop(future)
                    error = "BrokenProcessPool: a worker process died while this case ran"
                    finish(cid, record_failure(kwargs["out"], cid, error, ""), time.perf_counter() - t0)
                pool.shutdown(wait=False, cancel_futures=True)
                pool = new_pool()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases", default=",".join(CASE_IDS), help="comma-separated case ids (default: 1..11)")
    p.add_argument(
        "--optimizer",
        default=None,
        choices=sorted(cj.OPTIMIZERS),
        help="for every case (default: gauss-newton on CU, CC, UC; bfgs on UU)",
    )
    p.add_argument("--max-iter", type=int, default=500, help="iteration limit per case")
    p.add_argument("--gtol", type=float, default=1e-3, help="projected-gradient norm tolerance")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--no-orbit", action="store_true", help="orbital dynamics unmodeled (mu = 0)")
    p.add_argument("--no-headline", action="store_true", help="skip the mu = 0 reruns of cases 1, 10")
    p.add_argument("--no-uu-mass", action="store_true", help="skip the well-posed UU reruns 7-mass, 8-mass")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--resume", action="store_true", help="continue from the files in --out")
    p.add_argument(
        "--jobs", type=int, default=os.cpu_count() or 1, help="cases run at once, ~1 GB memory each (default: CPU count)"
    )
    p.add_argument("--t-final", type=float, default=None, help="override t_f, s (smoke runs)")
    p.add_argument("--rtol", type=float, default=None, help="override the solver rtol and atol")
    p.add_argument(
        "--max-steps",
        type=int,
        default=20_000,
        help="solver step limit; a trial design that needs more is rejected as failed (default: 20000, "
        "13x the nominal 1570)",
    )
    args = p.parse_args(argv)
    if args.jobs < 1:
        p.error("--jobs must be at least 1")
    if args.max_iter < 0 or args.gtol < 0:
        p.error("--max-iter and --gtol must be non-negative")
    if args.max_steps < 1:
        p.error("--max-steps must be at least 1")
    return args


def main(argv=None, *, configure_runtime: bool = False):
    """The command line; `configure_runtime` (the `python -m` entry) applies
    `csid_jax.configure_cpu` first, which only works before any JAX computation."""
    args = parse_args(argv)
    out = Path(args.out)
    if configure_runtime:
        # Sequential cases run here, on one core; with a pool this process only draws
        # the figures, and each worker pins itself (`_init_worker`).
        cj.configure_cpu(core=0 if args.jobs <= 1 else None)
        use_compilation_cache(out)
    case_ids = [c.strip() for c in args.cases.split(",") if c.strip()]
    for cid in case_ids:
        get_case(cid)  # validate early
    extras = []
    if not args.no_headline and not args.no_orbit:
        extras += HEADLINE_IDS
    if not args.no_uu_mass:
        extras += WELL_POSED_UU_IDS
    case_ids += [e for e in extras if e.split("-")[0] in case_ids and e not in case_ids]
    # A failing line-search trial (absurd gains, say) runs to the step limit: keep it cheap.
    overrides = {"max_steps": args.max_steps}
    if args.t_final is not None:
        overrides["t_final"] = args.t_final
        overrides["slew_time"] = min(60.0, args.t_final / 3)
    if args.rtol is not None:
        overrides["rtol"] = overrides["atol"] = args.rtol
    start = time.perf_counter()
    finished, failed = run_cases(
        case_ids,
        jobs=min(args.jobs, len(case_ids)),
        out=out,
        optimizer=args.optimizer,
        max_iter=args.max_iter,
        gtol=args.gtol,
        orbit=not args.no_orbit,
        resume=args.resume,
        scenario_overrides=overrides,
    )
    wall = time.perf_counter() - start
    from .report import write_report

    write_report(
        finished,
        out,
        overrides=overrides,
        figures=not args.no_figures,
        orbit=not args.no_orbit,
        wall=wall,
        jobs=args.jobs,
        failed=failed,
    )
    print(f"sweep done in {wall:.0f} s; report: {out / 'report.md'}")
    if failed:
        print(f"{len(failed)} case(s) failed: " + "; ".join(f"case {c}: {r['failure']['error']}" for c, r in failed.items()))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(configure_runtime=True))
