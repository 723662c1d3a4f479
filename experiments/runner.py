"""Running one case: the optimization, checkpointed after every iteration, resumable.

[`run_case`][] is a plain function of plain arguments, so the same call runs in this
process or as a Dask task on any worker; it reports each iteration through `checkpoint`
(the sweep writes it to the case file) and returns the finished [`CaseResult`][].
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np

import csid_jax as cj

from .cases import get_case
from .results import CaseResult, CaseSettings, ResultsError


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """The sweep-wide settings of a run (`max_iter`, `gtol`, `optimizer` None for each
    case's default, `orbit`, scenario `overrides`, and `scenario`: every field of the base
    scenario as plain values, `csid_jax._scenario_file.scenario_to_mapping`'s, or None for
    the nominal one; a mapping, not a file, so that any worker can build it).
    `start_gains`: G1..G4 every case starts from (N m/rad, N m s/rad, N/m, N s/m;
    `csid_jax.starting_gains` of a `--scenario` file's spacecraft), None for the paper's
    Table 2 gains."""

    max_iter: int = 500
    gtol: float = 1e-3
    optimizer: str | None = None
    orbit: bool = True
    overrides: dict = dataclasses.field(default_factory=dict)
    scenario: dict | None = None
    start_gains: tuple[float, ...] | None = None


def case_settings(case_id: str, options: RunOptions, start_xi=None) -> CaseSettings:
    """The settings case `case_id` runs with under `options`; `start_xi`: the areas of
    the case it starts from (cases 9 and 11), needed for its mass target."""
    case = get_case(case_id, orbit=options.orbit)
    scenario = case.scenario(options.scenario, **options.overrides)
    gamma0 = _initial_design(case, start_xi, options.start_gains)
    return CaseSettings(
        case=case_id,
        constraints=case.constraints,
        initial=case.initial,
        index=case.index,
        orbit=case.orbit,
        optimizer=options.optimizer or case.default_optimizer,
        gtol=float(options.gtol),
        max_iter=int(options.max_iter),
        scenario_overrides=dict(options.overrides),
        mass_weight=float(scenario.mass_weight),
        area_sum=float(np.sum(gamma0[:10])),
        scenario=None if options.scenario is None else dict(options.scenario),
        start_gains=None if options.start_gains is None else [float(g) for g in options.start_gains],
    )


def _initial_design(case, start_xi, gains=None):
    if case.depends_on is None:
        return case.initial_design({}, gains)
    if start_xi is None:
        raise ValueError(f"Case {case.case_id} starts from case {case.depends_on}'s areas; pass them as start_xi.")
    return case.initial_design({case.depends_on: {"final": {"xi": list(start_xi)}}}, gains)


def summarize(record: dict, scenario: cj.Scenario) -> dict:
    """The final design in physical units: areas `xi`, gains `G1..G4`, masses (kg), J0,
    Jf, the last projected-gradient norm, the iteration count, and `slew`: where the
    final design's rigid reference ends against the commanded attitude (`record["slew"]`,
    `csid_jax.SlewCheck.to_dict()`; absent when the record has none)."""
    gamma = cj.from_scaled(np.array(record["state"]["z"]), scenario.n_sections)
    z0 = np.array(record["history"][0]["z"])
    out = {
        "xi": [float(v) for v in gamma[:10]],
        "gains": [float(v) for v in gamma[10:]],
        "beam_mass": float(cj.beam_mass(np.asarray(gamma[:10]), scenario)),
        "beam_mass_initial": float(cj.beam_mass(np.asarray(z0[:10]), scenario)),
        "J0": record["history"][0]["f"],
        "Jf": record["history"][-1]["f"],
        "pg_norm": record["history"][-1]["pg_norm"],
        "iterations": record["iteration"],
    }
    if record.get("slew") is not None:
        out["slew"] = dict(record["slew"])
    return out


def resumable(saved: CaseResult | None, settings: CaseSettings) -> CaseResult | None:
    """The saved case to continue, or None to start afresh; **raises** `ResultsError`
    when it was run with other settings (its history would be mislabelled)."""
    if saved is None or saved.record is None:
        return None  # never saved, or failed before its first iteration: start again
    differences = saved.settings.differences(settings)
    if differences:
        raise ResultsError(
            f"case {settings.case}: the saved case was run with other settings, so --resume cannot continue it: "
            + "; ".join(differences)
            + ". Rerun it with --force, or use another --out."
        )
    return saved


def run_case(
    case_id: str,
    options: RunOptions,
    *,
    saved: CaseResult | None = None,
    start_xi=None,
    checkpoint: Callable[[CaseResult], None] | None = None,
) -> CaseResult:
    """Optimise case `case_id`, continuing `saved` (its record) if given.

    `start_xi`: areas of the case this one starts from (9 and 11 start from case 5).
    `checkpoint(result)` is called after every iteration with the case so far (the
    sweep writes it atomically, so a kill loses at most one iteration).

    **Returns:** the finished `CaseResult`; a saved case that had already finished is
    returned as it is (unless `max_iter` has grown past an iteration-limit stop).
    """
    settings = case_settings(case_id, options, start_xi)
    saved = resumable(saved, settings)
    if saved is not None:
        done = saved.record["reason"]
        more = done == cj.StopReason.ITERATION_LIMIT and saved.record["iteration"] < options.max_iter
        if done is not None and not more and saved.final is not None:
            return saved
    case = get_case(case_id, orbit=options.orbit)
    scenario = case.scenario(options.scenario, **options.overrides)
    gamma0 = _initial_design(case, start_xi, options.start_gains)
    problem = cj.Problem(scenario, case.constraint(gamma0))
    optimizer = cj.OPTIMIZERS[settings.optimizer]()

    def callback(record):
        if checkpoint is not None:
            checkpoint(CaseResult(case_id, settings, record))

    # Cases 7-8 have no finite minimizer at any sensible mass: stop them when J still
    # falls along the mass ray (areas x4), checked every 20 iterations.
    stop = cj.MassRayStop(problem) if case.unbounded_mass else None
    record = cj.minimize(
        problem,
        optimizer,
        cj.to_scaled(gamma0, 10),
        max_iter=options.max_iter,
        gtol=options.gtol,
        state=saved.record if saved is not None else None,
        callback=callback,
        stop=stop,
    )
    return CaseResult(case_id, settings, record, summarize(record, scenario))
