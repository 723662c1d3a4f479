"""The sweep's runs of the paper's cases (`experiments.paper`), each a
[`Run`][experiments.engine.tasks.Run] ([`case_run`][]); their files `case_<id>.json` in the
sweep's `--out` ([`store`][], [`read_folder`][])."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

import csid_jax as cj

from .engine.tasks import Run, RunResult, Store, dependency_order, mapping
from .paper import LAYOUT, get_case

PREFIX = "case_"


def run_order(case_ids: list[str]) -> list[str]:
    """Case ids with the case each starts from first (cases 9 and 11 need case 5)."""
    return dependency_order(case_ids, lambda cid: get_case(cid).depends_on)


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """The sweep-wide settings of a run (`max_iter`, `gtol`, `optimizer` None for each
    case's default, `orbit`, scenario `overrides`, and `scenario`: every field of the base
    scenario as plain values, or None for the nominal one; a mapping, not a file, so that
    any worker can build it). `start_gains`: G1..G4 every case starts from (N m/rad,
    N m s/rad, N/m, N s/m; `csid_jax.starting_gains` of a `--scenario` file's spacecraft),
    None for the paper's Table 2 gains."""

    max_iter: int = 500
    gtol: float = 1e-3
    optimizer: str | None = None
    orbit: bool = True
    overrides: dict = dataclasses.field(default_factory=dict)
    scenario: dict | None = None
    start_gains: tuple[float, ...] | None = None


def case_run(case_id: str, options: RunOptions) -> Run:
    """Case `case_id` under `options` as a run: its scenario, start (cases 9 and 11: case
    5's final areas, with the start gains), constraint set and optimizer; its labels say
    what it is (`case`, `initial`, `index`, `orbit`, `mass_weight`, `scenario_overrides`,
    `base_scenario`: the `--scenario` file's fields, None for the nominal spacecraft, and
    `start_gains`, None for Table 2's)."""
    case = get_case(case_id, orbit=options.orbit)
    scenario = case.scenario(options.scenario, **options.overrides)
    depends = case.depends_on is not None
    # A case that starts from case 5 takes its areas on the worker: the uniform ones stand in.
    uniform = np.asarray(cj.initial_design("uniform"))
    areas = LAYOUT.areas(uniform if depends else np.asarray(cj.initial_design(case.initial)))
    # A --scenario file that designs positions starts them where its fields put them.
    gamma0 = scenario.design.join(
        areas,
        LAYOUT.gains(uniform) if options.start_gains is None else options.start_gains,
        np.asarray(scenario.starting_positions()),
    )
    return Run(
        key=case_id,
        scenario=mapping(scenario),
        constraints=case.constraints,
        gamma0=tuple(gamma0),
        after=case.depends_on,
        warm="areas",
        area_sum=None if depends else float(np.sum(LAYOUT.areas(gamma0))),
        optimizer=options.optimizer or case.default_optimizer,
        gtol=float(options.gtol),
        max_iter=int(options.max_iter),
        # Cases 7-8 have no finite minimizer at any sensible mass: stop them when J still
        # falls along the mass ray (areas x4), checked every 20 iterations.
        mass_ray_stop=case.unbounded_mass,
        labels={
            "case": case_id,
            "initial": case.initial,
            "index": case.index,
            "orbit": case.orbit,
            "mass_weight": float(scenario.mass_weight),
            "scenario_overrides": dict(options.overrides),
            "base_scenario": None if options.scenario is None else dict(options.scenario),
            "start_gains": None
            if options.start_gains is None
            else [float(g) for g in options.start_gains],
        },
    )


def store(out: Path) -> Store:
    """The case files of the sweep's folder `out`: `case_<id>.json`."""
    return Store(out, PREFIX)


def case_order(case_id: str):
    """Sort key: paper case number first, then its variants ("1", "1-no-orbit", "2", ...)."""
    base, _, suffix = case_id.partition("-")
    return (int(base), suffix) if base.isdigit() else (10**9, case_id)


def read_folder(out: Path) -> dict[str, RunResult]:
    """Every case file in `out`, by case id in case order; **raises** `ResultsError` at
    the first bad one."""
    files = store(out)
    return {key: files.read(key) for key in sorted(files.keys(), key=case_order)}
