"""The simulations the findings and figures need beyond the optimizations, as tasks.

[`needed`][] lists them from the finished cases (plain JSON specs); [`evaluate`][] runs
one (the sweep submits each as a Dask task); the results are saved beside the case files
in `evaluations.json`, which the report reads without simulating anything.

Kinds: `"mass_ray"` (J of a UU case's final design with its three root areas scaled by k,
gains unchanged), `"cross"` (J of one case's design in another case's scenario: the
designs optimised with and without orbit, each flown in both worlds) and `"trajectory"`
(tip deflection, attitude and reference of a case's initial or final design).
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np

from .cases import get_case
from .results import CaseResult, ResultsError, write_text_atomic

MASS_RAY_FACTORS = (1.0, 4.0, 16.0, 64.0, 256.0, 1024.0, 4096.0)
# Cases whose initial and final designs the figures draw over time.
TRAJECTORY_CASES = ("1", "9", "10", "11")
FILE = "evaluations.json"


def design(result: CaseResult, which: str = "final") -> list[float]:
    """gamma `(14,)` of a case's initial or final design (areas, then gains)."""
    import csid_jax as cj

    z = result.record["history"][0]["z"] if which == "initial" else result.record["state"]["z"]
    return [float(v) for v in cj.from_scaled(np.array(z), 10)]


def spec_key(spec: dict) -> str:
    return json.dumps(spec, sort_keys=True)


def needed(results: dict[str, CaseResult], overrides: dict, orbit: bool, scenario: dict | None = None) -> list[dict]:
    """The evaluation specs for the finished `results`; `scenario`: the base scenario's
    fields (`RunOptions.scenario`; None, the nominal one, leaves the specs as before)."""
    specs = []
    for cid in ("7", "8"):
        if cid in results:
            for k in MASS_RAY_FACTORS:
                specs.append({"kind": "mass_ray", "case": cid, "k": k, "gamma": design(results[cid])})
    for cid in ("1", "10"):
        free = f"{cid}-no-orbit"
        if cid in results and free in results:
            for source in (cid, free):
                for world in (cid, free):
                    specs.append({"kind": "cross", "case": world, "design_of": source, "gamma": design(results[source])})
    for cid in TRAJECTORY_CASES:
        if cid in results:
            for which in ("initial", "final"):
                specs.append({"kind": "trajectory", "case": cid, "which": which, "gamma": design(results[cid], which)})
    for spec in specs:
        spec.update(overrides=overrides, orbit=orbit)
        if scenario is not None:
            spec["scenario"] = scenario
    return specs


def evaluate(spec: dict) -> dict:
    """Run one spec (on any worker); **returns** plain JSON."""
    import jax.numpy as jnp

    import csid_jax as cj

    simulate, performance_index = _jitted()
    scenario = get_case(spec["case"], orbit=spec["orbit"]).scenario(spec.get("scenario"), **spec["overrides"])
    gamma = jnp.asarray(spec["gamma"])
    if spec["kind"] == "mass_ray":
        gamma = gamma.at[:3].multiply(spec["k"])
        ends = jnp.stack([jnp.zeros(()), scenario.t_final])
        trajectory = simulate(gamma, scenario, ends, throw=False)
        j = float(performance_index(gamma, scenario, throw=False))  # NaN: the solve failed
        return {
            "beam_mass": float(cj.beam_mass(gamma[:10], scenario)),
            "J": j if np.isfinite(j) else None,
            "theta_ref_end_deg": float(np.degrees(trajectory.theta_ref[-1])),
        }
    if spec["kind"] == "cross":
        return {"J": float(performance_index(gamma, scenario))}
    if spec["kind"] == "trajectory":
        ts = jnp.linspace(0.0, 1.0, 721) * scenario.t_final
        tr = simulate(gamma, scenario, ts)
        return {name: np.asarray(getattr(tr, name)).tolist() for name in ("t", "tip_deflection", "theta", "theta_ref")}
    raise ValueError(f"unknown evaluation kind {spec['kind']!r}")


@functools.cache
def _jitted():
    """The jitted simulate and J, made on first use (importing this module starts no JAX)."""
    import equinox as eqx

    import csid_jax as cj

    return eqx.filter_jit(cj.simulate), eqx.filter_jit(cj.performance_index)


class Evaluations:
    """Evaluation results by spec, saved in `out/evaluations.json`."""

    def __init__(self, values: dict[str, dict] | None = None):
        self.values = values or {}

    def get(self, spec: dict) -> dict | None:
        return self.values.get(spec_key(spec))

    def find(self, **match) -> list[tuple[dict, dict]]:
        """(spec, value) pairs whose spec has all of `match`'s items."""
        out = []
        for key, value in self.values.items():
            spec = json.loads(key)
            if all(spec.get(k) == v for k, v in match.items()):
                out.append((spec, value))
        return out

    def save(self, out: Path) -> None:
        write_text_atomic(Path(out) / FILE, json.dumps(self.values))

    @classmethod
    def load(cls, out: Path) -> Evaluations:
        path = Path(out) / FILE
        if not path.exists():
            return cls()
        try:
            values = json.loads(path.read_text())
        except ValueError as error:
            raise ResultsError(f"{path} is not readable ({error}); delete it to recompute.") from None
        if not isinstance(values, dict):
            raise ResultsError(f"{path} is not an evaluations file.")
        return cls(values)
