"""One task layer: every optimization of the sweep and of the studies is a [`Run`][].

A `Run` is plain values (the scenario as a mapping of its fields), so any Dask worker can
run it: [`run`][] optimizes it, reporting each iteration through `checkpoint`, and
returns a [`RunResult`][]: the run, the resumable `csid_jax.OptimizationRecord`, its
[`summary`][] once finished, or a failure. A [`Store`][] keeps one file per run,
`<prefix><key>.json` (the sweep's `case_<id>.json`, a study's `runs/<key>.json`),
written atomically after every iteration, read back validated. A run that starts from
another's final design names it in `after`; [`dependency_order`][] puts the one it needs
first (the sweep's cases 9 and 11 after case 5). [`evaluate`][] is the one simulation
task beside the optimizations: J's terms of a design, and its trajectory if asked.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np

import csid_jax as cj

from .results import ResultsError, read_json, write_text_atomic

FORMAT = "csid_jax.run/1"
OLD_FORMATS = ("csid_jax.case/1", "csid_jax.study-run/1")
WARM_STARTS = ("design", "areas")
_KEY = re.compile(r"[A-Za-z0-9_.-]+")


def mapping(scenario: cj.Scenario | None = None, **overrides) -> dict:
    """Every field of `scenario` (default the nominal one) with `overrides` on top, as
    plain values: a [`Run`][]'s `scenario`. **Raises** `ValueError` for an unknown field."""
    scenario = cj.Scenario() if scenario is None else scenario
    fields = cj.scenario_to_mapping(scenario)
    floats, statics = type(scenario).field_rules()  # a field left at None is not in `fields`
    unknown = set(overrides) - set(fields) - set(floats) - set(statics)
    if unknown:
        raise ValueError(f"Unknown Scenario fields {sorted(unknown)}.")
    # numpy floats to Python floats: the spec must be plain JSON.
    return fields | {
        k: float(v) if isinstance(v, float | np.floating) else v for k, v in overrides.items()
    }


@dataclasses.dataclass(frozen=True)
class Run:
    """One optimization.

    - `key`: its name, a file name (letters, digits, `-`, `_`, `.`): a sweep case's id.
    - `scenario`: every Scenario field as plain values ([`mapping`][]).
    - `constraints`: "CU", "UC", "CC" or "UU".
    - `gamma0`: the start design, physical units (areas, then gains: `scenario.design`).
    - `after`: the key of the run whose final design this one starts from; `warm`
      "design" takes all of it (then no `gamma0`), "areas" only its areas, with
      `gamma0`'s gains (the sweep's cases 9 and 11, from case 5's areas).
    - `area_sum`: sum(xi) the mass equality fixes (UC, CC); None: the start's. Where the
      areas carry unequal masses (several appendages) the equality is a mass target in
      kg (`csid_jax.ConstraintSet.mass_target`): `beam_mass` kg, None the start's.
    - `optimizer` (a `csid_jax.OPTIMIZERS` name), `gtol`, `max_iter`: as `csid_jax.minimize`;
      `optimizer_options`: the optimizer's settings, plain values (`{"step_limit":
      "levenberg"}`), its defaults where empty.
    - `mass_ray_stop`: stop with `csid_jax.MassRayStop` (UU without a mass term).
    - `robust`: None (the nominal J), or a robust objective as plain values
      ([`robust_objective`][]): `uncertainty` (a `csid_jax.Uncertainty.to_mapping()`),
      `n_samples`, `method`, `seed`, `statistic` (`{"kind": "mean"}`, `{"kind":
      "mean_std", "k": 2.0}` or `{"kind": "cvar", "alpha": 0.9}`) and optionally `chance`
      (a `csid_jax.ChanceConstraint`'s fields).
    - `margin_floor`: None, or `csid_jax.MarginFloor`'s floors as plain values
      (`{"min_damping": 0.05}`, with optionally `min_phase_margin`, `min_gain_margin`,
      `above`, `weight`): J plus the penalty on the closed loop's margins below them.
    - `labels`: what the run stands for (a sweep case's `case`, `initial`, `index`, ...),
      plain values written with it; they do not change what it computes.
    """

    key: str
    scenario: dict
    constraints: str
    gamma0: tuple | None = None
    after: str | None = None
    warm: str = "design"
    area_sum: float | None = None
    beam_mass: float | None = None
    optimizer: str = "gauss-newton"
    optimizer_options: dict = dataclasses.field(default_factory=dict)
    gtol: float = 1e-3
    max_iter: int = 200
    mass_ray_stop: bool = False
    robust: dict | None = None
    margin_floor: dict | None = None
    labels: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        if not isinstance(self.key, str) or not _KEY.fullmatch(self.key):
            raise ValueError(
                f"Run key {self.key!r}: use letters, digits, '-', '_' and '.' only (it names a file)."
            )
        if self.constraints not in ("CU", "UC", "CC", "UU"):
            raise ValueError(
                f"Run {self.key!r}: constraints must be CU, UC, CC or UU, got {self.constraints!r}."
            )
        if self.warm not in WARM_STARTS:
            raise ValueError(
                f"Run {self.key!r}: warm must be one of {WARM_STARTS}, got {self.warm!r}."
            )
        if (self.gamma0 is None) != (self.after is not None and self.warm == "design"):
            raise ValueError(
                f"Run {self.key!r}: give gamma0, or after with warm 'design', or both with warm 'areas'."
            )
        if self.optimizer not in cj.OPTIMIZERS:
            raise ValueError(
                f"Run {self.key!r}: unknown optimizer {self.optimizer!r}; one of {sorted(cj.OPTIMIZERS)}."
            )
        try:
            cj.OPTIMIZERS[self.optimizer](**self.optimizer_options)
        except (TypeError, ValueError) as error:
            raise ValueError(f"Run {self.key!r}: optimizer_options: {error}") from None
        clash = set(self.labels) & (
            {f.name for f in dataclasses.fields(self)} | {"format", "record", "final", "failure"}
        )
        if clash:
            raise ValueError(
                f"Run {self.key!r}: labels {sorted(clash)} would hide the run's own fields."
            )
        if self.gamma0 is not None:
            object.__setattr__(self, "gamma0", tuple(float(v) for v in self.gamma0))
        if self.robust is not None:
            _check_robust(self.key, self.robust)
        if self.margin_floor is not None:
            _check_margin_floor(self.key, self.margin_floor, self.robust)

    def to_json(self) -> dict:
        """The run as plain JSON, its labels beside its fields."""
        out = {
            f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "labels"
        }
        out["gamma0"] = None if self.gamma0 is None else list(self.gamma0)
        return {**self.labels, **out}

    @classmethod
    def from_json(cls, data: dict, source: str = "run data") -> Run:
        """The run of `to_json`'s dict (other keys of `data` are its labels); **raises**
        `ResultsError` naming `source`."""
        names = {f.name for f in dataclasses.fields(cls)} - {"labels"}
        fields = {k: v for k, v in data.items() if k in names}
        labels = {
            k: v
            for k, v in data.items()
            if k not in names and k not in ("format", "record", "final", "failure")
        }
        missing = sorted({"key", "scenario", "constraints"} - set(fields))
        if missing or not isinstance(fields.get("scenario"), dict):
            raise ResultsError(
                f"{source} is not a complete csid_jax run file: it lacks {missing or ['a scenario table']}."
            )
        try:
            return cls(**fields, labels=labels)
        except (TypeError, ValueError) as error:
            raise ResultsError(f"{source}: {error}") from None

    def differences(self, other: Run) -> list[str]:
        """`name: saved != wanted` for every field that differs, but `max_iter` (which may
        grow) and the labels; `scenario.<field>: ...` per Scenario field."""
        mine, theirs = _normal(self.to_json()), _normal(other.to_json())
        out = [
            f"{f.name}: {mine[f.name]!r} (saved) != {theirs[f.name]!r} (this command)"
            for f in dataclasses.fields(self)
            if f.name not in ("max_iter", "scenario", "labels") and mine[f.name] != theirs[f.name]
        ]
        keys = sorted(set(self.scenario) | set(other.scenario))
        return out + [
            f"scenario.{k}: {mine['scenario'].get(k)!r} (saved) != {theirs['scenario'].get(k)!r} (this command)"
            for k in keys
            if mine["scenario"].get(k) != theirs["scenario"].get(k)
        ]

    def start(self, layout: cj.DesignLayout, after: RunResult | None = None) -> np.ndarray:
        """The start design gamma, physical units: `gamma0`, or from `after`'s final
        design (the result of the run named by `after`)."""
        if self.after is None:
            return np.asarray(self.gamma0, dtype=np.float64)
        if after is None or after.final is None:
            raise ValueError(f"Run {self.key} starts from {self.after}, which has not finished.")
        if self.warm == "design":  # its areas, gains and positions
            gamma = np.asarray(after.gamma, dtype=np.float64)
        else:  # its areas, this run's gains and positions
            gamma = layout.with_areas(np.asarray(self.gamma0, dtype=np.float64), after.final["xi"])
        layout.check(gamma, f"Run {self.key}: its start from {self.after}")
        return gamma


_ROBUST_KEYS = ("uncertainty", "n_samples", "statistic", "method", "seed", "chance")
_STATISTICS = {"mean": "Mean", "mean_std": "MeanStd", "cvar": "CVaR"}


def _check_robust(key: str, robust) -> None:
    """A run's `robust` values, checked where the run is made (not first on a worker)."""
    if not isinstance(robust, dict):
        raise ValueError(f"Run {key!r}: robust must be a table, got {robust!r}.")
    missing = sorted({"uncertainty", "n_samples", "statistic"} - set(robust))
    unknown = sorted(set(robust) - set(_ROBUST_KEYS))
    statistic = robust.get("statistic")
    if (
        missing
        or unknown
        or not isinstance(statistic, dict)
        or statistic.get("kind") not in _STATISTICS
    ):
        raise ValueError(
            f"Run {key!r}: robust needs uncertainty, n_samples and a statistic table of kind "
            f"{sorted(_STATISTICS)} (may give {', '.join(_ROBUST_KEYS[3:])}); missing {missing}, unknown {unknown}."
        )
    n = robust["n_samples"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"Run {key!r}: robust.n_samples must be an int >= 1, got {n!r}.")
    try:
        made = _statistic(statistic)
        if robust.get("chance") is not None:
            cj.ChanceConstraint(**robust["chance"])
        cj.uncertainty_from_mapping(robust["uncertainty"], "robust.uncertainty")
    except (TypeError, ValueError) as error:
        raise ValueError(f"Run {key!r}: robust: {error}") from None
    if n < made.min_samples:
        raise ValueError(
            f"Run {key!r}: robust: {type(made).__name__} needs at least {made.min_samples} samples, got {n}."
        )


def _statistic(table: dict):
    return getattr(cj, _STATISTICS[table["kind"]])(
        **{k: v for k, v in table.items() if k != "kind"}
    )


_MARGIN_FLOOR_KEYS = ("min_damping", "min_phase_margin", "min_gain_margin", "above", "weight")


def _check_margin_floor(key: str, floors, robust) -> None:
    """A run's `margin_floor` values, checked where the run is made."""
    if not isinstance(floors, dict) or set(floors) - set(_MARGIN_FLOOR_KEYS):
        raise ValueError(
            f"Run {key!r}: margin_floor must be a table of {', '.join(_MARGIN_FLOOR_KEYS)}, got {floors!r}."
        )
    if robust is not None:
        raise ValueError(f"Run {key!r}: a run takes robust or margin_floor, not both.")
    try:
        cj.MarginFloor(cj.Scenario(), **floors)
    except (TypeError, ValueError) as error:
        raise ValueError(f"Run {key!r}: margin_floor: {error}") from None


def robust_objective(scenario: cj.Scenario, robust: dict) -> cj.RobustObjective:
    """The `csid_jax.RobustObjective` of a run's `robust` values on `scenario`: its
    samples drawn again from the same seed (the same on every worker)."""
    uncertainty = cj.uncertainty_from_mapping(robust["uncertainty"], "run robust.uncertainty")
    samples = uncertainty.sample(
        scenario,
        robust["n_samples"],
        method=robust.get("method", "sobol"),
        seed=robust.get("seed", 0),
    )
    chance = robust.get("chance")
    return cj.RobustObjective(
        scenario,
        samples,
        _statistic(robust["statistic"]),
        chance=None if chance is None else cj.ChanceConstraint(**chance),
    )


def _normal(value):
    # JSON turns tuples into lists and may reorder nothing else; compare through it.
    return json.loads(json.dumps(value, sort_keys=True))


@dataclasses.dataclass
class RunResult:
    """A run and what became of it: the optimizer's resumable `record` (None before its
    first evaluation), the `final` [`summary`][] (None until it has finished) and a
    `failure` (`{"error", "traceback"}`) if it failed."""

    run: Run
    record: dict | None = None
    final: dict | None = None
    failure: dict | None = None

    @property
    def key(self) -> str:
        return self.run.key

    @property
    def finished(self) -> bool:
        return self.failure is None and self.final is not None and self.record is not None

    @property
    def gamma(self) -> list[float]:
        """The final design, physical units: areas, gains, then any positions s = x / L."""
        return [*self.final["xi"], *self.final["gains"], *self.final.get("positions", {}).values()]

    def answers(self, run: Run) -> bool:
        """Whether this saved result already answers `run`: finished, and not stopped on
        an iteration limit that `run.max_iter` now raises."""
        if not self.finished:
            return False
        more = (
            self.record["reason"] == cj.StopReason.ITERATION_LIMIT
            and self.record["iteration"] < run.max_iter
        )
        return not more

    def to_json(self) -> dict:
        out = {"format": FORMAT, **self.run.to_json()}
        for name in ("record", "final", "failure"):
            if getattr(self, name) is not None:
                out[name] = getattr(self, name)
        return out

    @classmethod
    def from_json(cls, data, source: str = "run data") -> RunResult:
        """Validate and read a run file's JSON; **raises** `ResultsError` naming `source`."""
        if not isinstance(data, dict) or not isinstance(data.get("key"), str):
            if isinstance(data, dict) and data.get("format") in OLD_FORMATS:
                raise ResultsError(
                    f"{source} was written by an earlier version (format {data['format']!r}); this version reads "
                    f"{FORMAT!r} and can neither continue nor report it: rerun it with --force, or use another --out."
                )
            raise ResultsError(f"{source} is not a csid_jax run file (no key).")
        if data.get("format") != FORMAT:
            raise ResultsError(
                f"{source} has format {data.get('format')!r}; this version reads {FORMAT!r}."
            )
        run = Run.from_json(data, source)
        record, final, failure = data.get("record"), data.get("final"), data.get("failure")
        keys = {"iteration", "state", "history", "reason", "n_values", "n_gradients"}
        if record is not None and (
            not isinstance(record, dict) or not keys <= set(record) or not record["history"]
        ):
            raise ResultsError(f"{source}: its optimizer record is incomplete.")
        if final is not None and not (
            isinstance(final, dict) and {"xi", "gains", "J0", "Jf"} <= set(final)
        ):
            raise ResultsError(f"{source}: its final design is incomplete.")
        if failure is not None and not (
            isinstance(failure, dict) and {"error", "traceback"} <= set(failure)
        ):
            raise ResultsError(f"{source}: its failure is not an error and a traceback.")
        return cls(run, record, final, failure)


class Store:
    """The run files of a folder: `<folder>/<prefix><key>.json`, one per run."""

    def __init__(self, folder: Path, prefix: str = ""):
        self.folder, self.prefix = Path(folder), prefix

    def path(self, key: str) -> Path:
        return self.folder / f"{self.prefix}{key}.json"

    def keys(self) -> list[str]:
        """The keys of the run files present, in file-name order."""
        return [
            p.name[len(self.prefix) : -len(".json")]
            for p in sorted(self.folder.glob(f"{self.prefix}*.json"))
        ]

    def read(self, key: str) -> RunResult | None:
        """The saved result of `key`, None if there is none; **raises** `ResultsError`
        naming the file if it is unreadable, not JSON, not a run file or not `key`'s."""
        path = self.path(key)
        if not path.exists():
            return None
        result = RunResult.from_json(read_json(path, "run file"), str(path))
        if result.key != key:
            raise ResultsError(f"{path} holds {result.key!r}, not the run its name says.")
        return result

    def write(self, result: RunResult) -> Path:
        path = self.path(result.key)
        write_text_atomic(path, json.dumps(result.to_json()))
        return path


def summary(record: cj.OptimizationRecord, scenario: cj.Scenario) -> dict:
    """A finished record in a few numbers: the final design in physical units (areas
    `xi`, gains `gains` G1..G4 in N m/rad, N m s/rad, N/m, N s/m, and `positions`, name ->
    s = x / L, where the layout designs any), `beam_mass` and
    `beam_mass_initial` (at the start) kg, `J0` (at the projected start), `Jf`, the last
    projected-gradient norm `pg_norm`, `iterations`, the stop `reason`, and `slew`
    (where the rigid reference ends, `csid_jax.SlewCheck.to_dict()`, when recorded)."""
    first, last = record["history"][0], record["history"][-1]
    out = {
        "xi": [float(v) for v in record.xi],
        "gains": [float(v) for v in record.gains],
        **({"positions": record.positions} if record.positions else {}),
        "beam_mass": record["beam_mass"],
        "beam_mass_initial": float(
            cj.beam_mass(scenario.design.areas(np.asarray(first["z"])), scenario)
        ),
        "J0": first["f"],
        "Jf": record.J,
        "pg_norm": last["pg_norm"],
        "iterations": record.iterations,
        "reason": str(record.reason),
    }
    if record.get("slew") is not None:
        out["slew"] = dict(record["slew"])
    return out


def constraint_of(spec: Run, scenario, gamma0) -> cj.ConstraintSet:
    """The run's constraint set: its label, with sum(xi) = `area_sum` (the start's by
    default) or, where the areas carry unequal masses and the label fixes the mass, the
    mass target `beam_mass` kg (the start's by default)."""
    layout = scenario.design
    masses = getattr(scenario, "section_masses", None)
    if spec.constraints[1] == "C" and masses is not None:
        per_area = np.asarray(masses(), dtype=np.float64)
        if not np.allclose(per_area, per_area[0], rtol=1e-12, atol=0):
            mass = spec.beam_mass
            if mass is None:
                mass = float(per_area @ np.asarray(layout.areas(gamma0)))
            return cj.ConstraintSet.mass_target(scenario, mass, label=spec.constraints)
    area_sum = float(np.sum(layout.areas(gamma0))) if spec.area_sum is None else spec.area_sum
    return cj.ConstraintSet(spec.constraints, area_sum=area_sum)


def run(
    spec: Run,
    saved: dict | None = None,
    after: RunResult | None = None,
    checkpoint: Callable[[RunResult], None] | None = None,
) -> RunResult:
    """Optimize `spec`, continuing the `saved` record if given.

    `after`: the result of the run `spec.after` names (its start). `checkpoint(result)`
    is called after every iteration with the run so far (the sweep writes it, so a kill
    loses at most one iteration). **Returns:** the finished `RunResult`.
    """
    scenario = cj.scenario_from_mapping(spec.scenario, f"run {spec.key}")
    layout = scenario.design
    gamma0 = spec.start(layout, after)
    if spec.robust is not None:
        objective = robust_objective(scenario, spec.robust)
    elif spec.margin_floor is not None:
        objective = cj.MarginFloor(scenario, **spec.margin_floor)
    else:
        objective = scenario
    problem = cj.Problem(objective, constraint_of(spec, scenario, gamma0))
    record = cj.minimize(
        problem,
        cj.OPTIMIZERS[spec.optimizer](**spec.optimizer_options),
        layout.to_scaled(gamma0),
        max_iter=spec.max_iter,
        gtol=spec.gtol,
        state=saved,
        callback=None if checkpoint is None else (lambda r: checkpoint(RunResult(spec, r))),
        stop=cj.MassRayStop(problem) if spec.mass_ray_stop else None,
    )
    return RunResult(spec, record, summary(record, scenario))


def dependency_order(keys: list[str], after: Callable[[str], str | None]) -> list[str]:
    """`keys` with the key each one starts from (`after(key)`, or None) before it, added
    when missing; **raises** `ValueError` for runs that start from each other in a cycle."""
    ordered: list[str] = []

    def visit(key: str, path: tuple[str, ...] = ()):
        if key in ordered:
            return
        if key in path:
            raise ValueError(f"Runs start from each other in a cycle: {' -> '.join((*path, key))}.")
        first = after(key)
        if first is not None:
            visit(first, (*path, key))
        ordered.append(key)

    for key in keys:
        visit(key)
    return ordered


def evaluate(spec: dict) -> dict:
    """The task of one simulation: design `spec["gamma"]` (physical units) in the scenario
    of the mapping `spec["scenario"]`. **Returns:** J's terms: `J` (None if the solve
    failed), `mass` = a M_B, `q`, `r`, `s`, the unweighted integrals `Q`, `R`, `S` (before
    their weights 1/2 w), `integral` (J less the mass term), `beam_mass` kg, `num_steps`,
    `succeeded`; with `spec["points"]` also the trajectory at that many times evenly over
    [0, t_f]: `t` s, `tip_deflection` m, `theta` and `theta_ref` rad (for the 3-D model
    also `attitude`, `attitude_ref` (roll, pitch, yaw, rad) and `attitude_error` (phi,
    rad)). Other keys of `spec`
    (a `kind`, say) only name it."""
    import jax.numpy as jnp

    breakdown, simulate = _jitted()
    scenario = cj.scenario_from_mapping(spec["scenario"], "evaluation")
    gamma = jnp.asarray(spec["gamma"], dtype=jnp.float64)
    terms = breakdown(gamma, scenario, throw=False)
    out = {name: float(getattr(terms, name)) for name in ("mass", "q", "r", "s", "beam_mass")}
    out.update(Q=float(terms.q_integral), R=float(terms.r_integral), S=float(terms.s_integral))
    total = float(terms.total)
    out["J"] = total if np.isfinite(total) else None
    out["integral"] = out["q"] + out["r"] + out["s"]
    out["num_steps"], out["succeeded"] = int(terms.num_steps), bool(terms.succeeded)
    if spec.get("points"):
        tr = simulate(
            gamma, scenario, jnp.linspace(0.0, 1.0, spec["points"]) * scenario.t_final, throw=False
        )
        names = ("t", "tip_deflection", "theta", "theta_ref")
        if isinstance(tr, cj.SpatialTrajectory):  # figures.py draws roll, pitch, yaw and phi
            names += ("attitude", "attitude_ref", "attitude_error")
        out.update({name: np.asarray(getattr(tr, name)).tolist() for name in names})
    return out


@functools.cache
def _jitted():
    """The jitted J terms and simulate, made on first use (importing this module starts no JAX)."""
    import equinox as eqx

    return eqx.filter_jit(cj.cost_breakdown), eqx.filter_jit(cj.simulate)
