"""The simulations the sweep's findings and figures need beyond the optimizations.

[`needed`][] lists them from the finished cases, as specs of
[`experiments.engine.tasks.evaluate`][] (each design flown in a case's own scenario, read from
its case file), each with a `kind` that names it; the sweep runs them as Dask tasks and
saves their values beside the case files in `evaluations.json`
([`experiments.engine.results.Values`][]), which the report reads without simulating anything.

Kinds: `"mass_ray"` (a UU case's final design with its three root areas scaled by k,
gains unchanged: J and where the rigid reference ends), `"cross"` (one case's design in
another case's scenario: the designs optimised with and without orbit, each flown in both
worlds) and `"trajectory"` (tip deflection, attitude and reference of a case's initial or
final design).
"""

from __future__ import annotations

import numpy as np

import csid_jax as cj

from .engine.tasks import RunResult

MASS_RAY_FACTORS = (1.0, 4.0, 16.0, 64.0, 256.0, 1024.0, 4096.0)
ROOT_SECTIONS = 3  # the mass ray scales the three root areas
# Cases whose initial and final designs the figures draw over time.
TRAJECTORY_CASES = ("1", "9", "10", "11")
TRAJECTORY_POINTS = 721
FILE = "evaluations.json"


def design(result: RunResult, which: str = "final") -> list[float]:
    """gamma of a case's initial or final design (areas, gains, then any positions; physical
    units), in the layout of the case's own scenario."""
    if which == "final":
        return result.gamma
    layout = cj.scenario_from_mapping(result.run.scenario, f"case {result.key}").design
    return [float(v) for v in layout.from_scaled(np.array(result.record["history"][0]["z"]))]


def needed(results: dict[str, RunResult]) -> list[dict]:
    """The evaluation specs for the finished `results`."""
    specs = []

    def flown(world: str, gamma, **labels):
        specs.append(
            {**labels, "case": world, "scenario": results[world].run.scenario, "gamma": gamma}
        )

    for cid in ("7", "8"):
        if cid in results:
            for k in MASS_RAY_FACTORS:
                gamma = np.array(design(results[cid]))
                gamma[:ROOT_SECTIONS] *= k
                flown(cid, gamma.tolist(), kind="mass_ray", k=k, points=2)
    for cid in ("1", "10"):
        free = f"{cid}-no-orbit"
        if cid in results and free in results:
            for source in (cid, free):
                for world in (cid, free):
                    flown(world, design(results[source]), kind="cross", design_of=source)
    for cid in TRAJECTORY_CASES:
        if cid in results:
            for which in ("initial", "final"):
                flown(
                    cid,
                    design(results[cid], which),
                    kind="trajectory",
                    which=which,
                    points=TRAJECTORY_POINTS,
                )
    return specs
