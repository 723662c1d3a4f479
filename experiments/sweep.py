"""Reproduce the paper's Section V: all eleven cases, tables side by side, figures.

    python -m experiments.sweep [--cases 1,2,...] [--optimizer spg|paper|adam]
        [--max-iter N] [--gtol TOL] [--out DIR] [--no-orbit] [--resume]

--resume also continues a case that stopped on the iteration limit when --max-iter is
now larger.

Writes into --out: case_<id>.json per case (history of J and gamma, final design,
mass, stopping reason, timing, evaluation counts), report.md, and fig*.png. The
headline comparison reruns cases 1 and 10 with orbital dynamics unmodeled (mu = 0)
unless --no-headline. Every file is written atomically; after a crash or Ctrl-C,
--resume continues each case from its last completed iteration.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

import csid_jax as cj

from .cases import CASE_IDS, HEADLINE_IDS, get_case, run_order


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
    optimizer: str = "spg",
    max_iter: int = 1000,
    gtol: float = 1e-3,
    orbit: bool = True,
    resume: bool = False,
    finished: dict | None = None,
    scenario_overrides: dict | None = None,
    interrupt_after: int | None = None,
    progress: bool = True,
) -> dict:
    """Optimise one case, checkpointing `out/case_<id>.json` after every iteration."""
    finished = {} if finished is None else finished
    case = get_case(case_id, orbit=orbit)
    overrides = scenario_overrides or {}
    scenario = case.scenario(**overrides)
    path = out / f"case_{case_id}.json"
    saved = json.loads(path.read_text()) if (resume and path.exists()) else None
    if saved is not None:
        done = saved["record"]["reason"]
        if done is not None and not (done == "iteration limit" and saved["record"]["iteration"] < max_iter):
            return saved
    gamma0 = case.initial_design(finished)
    constraint = case.constraint(gamma0)
    problem = cj.Problem(scenario, constraint)
    opt = make_optimizer(optimizer)
    bar = tqdm(total=max_iter, desc=f"case {case_id}", disable=not progress, leave=True)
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
    record = cj.minimize(
        problem, opt, cj.to_scaled(gamma0, 10), max_iter=max_iter, gtol=gtol, state=state, callback=checkpoint
    )
    bar.close()
    result = {**meta, "record": record, "final": summarize(record, case, scenario)}
    write_atomic(path, json.dumps(result))
    return result


def parse_args(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--cases", default=",".join(CASE_IDS), help="comma-separated case ids (default: 1..11)")
    p.add_argument("--optimizer", default="spg", choices=sorted(cj.OPTIMIZERS))
    p.add_argument("--max-iter", type=int, default=500, help="iteration limit per case")
    p.add_argument("--gtol", type=float, default=1e-3, help="projected-gradient norm tolerance")
    p.add_argument("--out", default="results", help="output folder")
    p.add_argument("--no-orbit", action="store_true", help="orbital dynamics unmodeled (mu = 0)")
    p.add_argument("--no-headline", action="store_true", help="skip the mu = 0 reruns of cases 1, 10")
    p.add_argument("--no-figures", action="store_true", help="skip the figures")
    p.add_argument("--resume", action="store_true", help="continue from the files in --out")
    p.add_argument("--t-final", type=float, default=None, help="override t_f, s (smoke runs)")
    p.add_argument("--rtol", type=float, default=None, help="override the solver rtol and atol")
    return p.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    out = Path(args.out)
    case_ids = [c.strip() for c in args.cases.split(",") if c.strip()]
    for cid in case_ids:
        get_case(cid)  # validate early
    if not args.no_headline and not args.no_orbit:
        case_ids += [h for h in HEADLINE_IDS if h.split("-")[0] in case_ids and h not in case_ids]
    overrides = {}
    if args.t_final is not None:
        overrides["t_final"] = args.t_final
        overrides["slew_time"] = min(60.0, args.t_final / 3)
    if args.rtol is not None:
        overrides["rtol"] = overrides["atol"] = args.rtol
    finished: dict[str, dict] = {}
    start = time.perf_counter()
    for cid in run_order(case_ids):
        t0 = time.perf_counter()
        result = run_case(
            cid,
            out,
            optimizer=args.optimizer,
            max_iter=args.max_iter,
            gtol=args.gtol,
            orbit=not args.no_orbit,
            resume=args.resume,
            finished=finished,
            scenario_overrides=overrides,
        )
        finished[cid] = result
        r = result["record"]
        print(
            f"case {cid}: J {result['final']['J0']:.4g} -> {result['final']['Jf']:.4g}, "
            f"{r['iteration']} it, {r['n_gradients']} gradients + {r['n_values']} values, "
            f"{r['reason']}, {time.perf_counter() - t0:.0f} s",
            flush=True,
        )
    from .report import write_report

    write_report(finished, out, overrides=overrides, figures=not args.no_figures, orbit=not args.no_orbit)
    print(f"sweep done in {time.perf_counter() - start:.0f} s; report: {out / 'report.md'}")
    return finished


if __name__ == "__main__":
    sys.exit(0 if main() is not None else 1)
