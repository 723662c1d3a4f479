"""The studies' units of work as Dask tasks: optimizations (warm-started from one another
where a study asks) and evaluations, in plain values so that any worker can run them.

A study describes its optimizations as [`Optimization`][] specs and hands them to
[`run_optimizations`][] with a Dask client from `experiments.cluster.connect` (the
sweep's embedded cluster, or `--scheduler`). Each result is written to
`<folder>/<key>.json` as it arrives; a later run with the same spec reuses it, so an
interrupted study continues where it stopped.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
from distributed import Client, as_completed
from tqdm import tqdm

import csid_jax as cj
from csid_jax._scenario_file import scenario_from_mapping, scenario_to_mapping

from ..results import write_text_atomic

FORMAT = "csid_jax.study-run/1"


@dataclasses.dataclass(frozen=True)
class Optimization:
    """One optimization of a study.

    - `key`: its name in the study (a file name: letters, digits, `-`, `_`, `.`).
    - `scenario`: every Scenario field as plain values (`scenario_mapping`).
    - `constraints`: "CU", "UC", "CC" or "UU".
    - `gamma0`: the start design, physical units `(14,)`; or None with `after`.
    - `after`: key of the optimization whose final design is the start (a warm start;
        Dask runs that one first).
    - `area_sum`: sum(xi) fixed by the mass equality (UC, CC); None: the start's.
    - `optimizer`, `gtol`, `max_iter`: as `csid_jax.minimize`.
    - `mass_ray_stop`: stop with `csid_jax.MassRayStop` (UU without a mass term).
    """

    key: str
    scenario: dict
    constraints: str
    gamma0: tuple | None = None
    after: str | None = None
    area_sum: float | None = None
    optimizer: str = "gauss-newton"
    gtol: float = 1e-3
    max_iter: int = 200
    mass_ray_stop: bool = False

    def __post_init__(self):
        if (self.gamma0 is None) == (self.after is None):
            raise ValueError(f"Optimization {self.key!r}: give exactly one of gamma0 and after.")
        if self.constraints not in ("CU", "UC", "CC", "UU"):
            raise ValueError(f"Optimization {self.key!r}: constraints must be CU, UC, CC or UU, got {self.constraints!r}.")

    def to_json(self) -> dict:
        out = dataclasses.asdict(self)
        out["gamma0"] = None if self.gamma0 is None else [float(v) for v in self.gamma0]
        return out


def scenario_mapping(scenario: cj.Scenario | None = None, **overrides) -> dict:
    """`scenario` (default the nominal one) with `overrides` as plain values; an
    [`Optimization`][]'s `scenario`."""
    base = cj.Scenario() if scenario is None else scenario
    mapping = scenario_to_mapping(base)
    unknown = set(overrides) - set(mapping)
    if unknown:
        raise ValueError(f"Unknown Scenario fields {sorted(unknown)}.")
    # numpy floats to Python floats: the spec must be plain JSON.
    mapping.update({k: float(v) if isinstance(v, float | np.floating) else v for k, v in overrides.items()})
    return mapping


def breakdown(scenario: cj.Scenario, gamma) -> dict:
    """J's terms at `gamma` as floats: `J`, `mass`, `q`, `r`, `s`, `integral` (J less the
    mass term), the unweighted integrals `Q`, `R`, `S` (the terms before their weights
    1/2 w), `beam_mass` kg, `num_steps`, `succeeded` (J is NaN if the solve failed)."""
    terms = cj.cost_breakdown(np.asarray(gamma, dtype=np.float64), scenario, throw=False)
    out = {name: float(getattr(terms, name)) for name in ("mass", "q", "r", "s", "beam_mass")}
    out.update(Q=float(terms.q_integral), R=float(terms.r_integral), S=float(terms.s_integral))
    out["J"] = float(terms.total)
    out["integral"] = out["q"] + out["r"] + out["s"]
    out["num_steps"], out["succeeded"] = int(terms.num_steps), bool(terms.succeeded)
    return out


def evaluate(scenario: dict, gamma) -> dict:
    """The Dask task of one evaluation: [`breakdown`][] of `gamma` in `scenario` (a
    mapping)."""
    return breakdown(scenario_from_mapping(scenario), gamma)


def optimize(spec: dict, start: dict | None = None) -> dict:
    """The Dask task of one [`Optimization`][] (`spec` as its `to_json`); `start`: the
    result of the optimization named by `after`. **Returns:** the result, plain values:
    the final design `gamma` (physical units), `J0` (at the projected start), `J`,
    `beam_mass` kg, `integral` (J less the mass term), `reason`, `iterations`, evaluation
    counts, `failures`, `elapsed` s, the J history."""
    spec_obj = Optimization(**{**spec, "gamma0": None if spec["gamma0"] is None else tuple(spec["gamma0"])})
    scenario = scenario_from_mapping(spec_obj.scenario, f"optimization {spec_obj.key}")
    gamma0 = np.asarray(start["gamma"] if spec_obj.after is not None else spec_obj.gamma0, dtype=np.float64)
    n = scenario.n_sections
    area_sum = float(np.sum(gamma0[:n])) if spec_obj.area_sum is None else spec_obj.area_sum
    problem = cj.Problem(scenario, cj.ConstraintSet(spec_obj.constraints, area_sum=area_sum))
    record = cj.minimize(
        problem,
        cj.OPTIMIZERS[spec_obj.optimizer](),
        cj.to_scaled(gamma0, n),
        max_iter=spec_obj.max_iter,
        gtol=spec_obj.gtol,
        stop=cj.MassRayStop(problem) if spec_obj.mass_ray_stop else None,
    )
    mass_weight = float(scenario.mass_weight)
    return {
        "format": FORMAT,
        "spec": spec,
        "gamma": [float(v) for v in record.gamma],
        "J0": record["history"][0]["f"],
        "J": float(record.J),
        "beam_mass": record["beam_mass"],
        "integral": float(record.J) - mass_weight * record["beam_mass"],  # J less a M_B
        "reason": str(record.reason),
        "iterations": record.iterations,
        "pg_norm": record["history"][-1]["pg_norm"],
        "n_values": record["n_values"],
        "n_gradients": record["n_gradients"],
        "n_failures": record["n_failures"],
        "failures": record["failures"],
        "elapsed": record["elapsed"],
        "history_J": [h["f"] for h in record["history"]],
    }


def _saved(path: Path, spec: dict) -> dict | None:
    """The result in `path` if it is one of exactly `spec`, else None."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if isinstance(data, dict) and data.get("format") == FORMAT and data.get("spec") == spec:
        return data
    return None


def run_optimizations(
    client: Client, specs: list[Optimization], folder: Path, *, progress: bool = True, label: str = "runs"
) -> tuple[dict[str, dict], dict[str, str]]:
    """Run `specs` on Dask, each after the one it starts from (`after`), reusing results
    already in `folder` for identical specs, writing each new one there as it arrives.

    **Returns:** `(results, failures)` by key; a failed optimization (and any that start
    from it) is in `failures` with its error, the others still run.
    """
    folder.mkdir(parents=True, exist_ok=True)
    keys = [s.key for s in specs]
    if len(set(keys)) != len(keys):
        raise ValueError("Optimization keys must be unique.")
    by_key = {s.key: s for s in specs}
    for s in specs:
        if s.after is not None and s.after not in by_key:
            raise ValueError(f"Optimization {s.key!r} starts from {s.after!r}, which is not in the study.")
    results: dict[str, dict] = {}
    failures: dict[str, str] = {}
    futures = {}
    pending = []
    bar = tqdm(total=len(specs), desc=label, unit="run", disable=not progress, dynamic_ncols=True)
    ordered = _dependency_order(specs)
    try:
        for s in ordered:
            spec = s.to_json()
            saved = _saved(folder / f"{s.key}.json", spec)
            if saved is not None and (s.after is None or s.after in results):
                results[s.key] = saved
                bar.update(1)
                continue
            start = None
            if s.after is not None:
                start = futures.get(s.after, results.get(s.after))
            futures[s.key] = client.submit(optimize, spec, start, key=f"study-{s.key}-{os.getpid()}", pure=False)
            pending.append(futures[s.key])
        names = {f.key: k for k, f in futures.items()}
        for future in as_completed(pending):
            key = names[future.key]
            if future.status == "finished":
                result = future.result()
                write_text_atomic(folder / f"{key}.json", json.dumps(result, indent=1))
                results[key] = result
                tqdm.write(
                    f"{key}: J {result['J0']:.5g} -> {result['J']:.5g}, {result['iterations']} it, "
                    f"{result['n_failures']} failed trials, {result['reason']}, {result['elapsed']:.0f} s"
                )
            else:
                error = future.exception()
                failures[key] = f"{type(error).__name__}: {error}"
                tqdm.write(f"{key}: FAILED: {failures[key]}")
            bar.update(1)
    except KeyboardInterrupt:
        client.cancel(list(futures.values()), force=True)
        raise
    finally:
        bar.close()
    return results, failures


def _dependency_order(specs: list[Optimization]) -> list[Optimization]:
    by_key = {s.key: s for s in specs}
    ordered: list[Optimization] = []
    seen: set[str] = set()

    def visit(s: Optimization, path: tuple[str, ...] = ()):
        if s.key in seen:
            return
        if s.key in path:
            raise ValueError(f"Optimizations start from each other in a cycle: {' -> '.join(path + (s.key,))}.")
        if s.after is not None:
            visit(by_key[s.after], path + (s.key,))
        seen.add(s.key)
        ordered.append(s)

    for s in specs:
        visit(s)
    return ordered


def evaluate_many(client: Client, items: list[tuple[dict, list]]) -> list[dict]:
    """[`evaluate`][] each `(scenario mapping, gamma)` as a task; **returns** the
    breakdowns in order."""
    futures = client.map(evaluate, [s for s, _ in items], [list(map(float, g)) for _, g in items], pure=False)
    try:
        return client.gather(futures)
    except KeyboardInterrupt:
        client.cancel(futures, force=True)
        raise
