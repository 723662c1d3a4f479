"""The eleven cases of the paper's Table 3 (docs/model.md) and the sweep's reruns, each a
[`Run`][experiments.tasks.Run] ([`case_run`][]); their files `case_<id>.json` in the
sweep's `--out` ([`store`][], [`read_folder`][])."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import csid_jax as cj

from .tasks import Run, RunResult, Store, dependency_order, mapping

PAPER = json.loads((Path(__file__).parent / "paper_tables.json").read_text())
CASE_IDS = [str(i) for i in range(1, 12)]
HEADLINE_IDS = ["1-no-orbit", "10-no-orbit"]
# Cases 7-8 as specified (a = 0) reward mass far past any sensible design: J keeps
# falling as the root sections grow (the fixed reference torque turns a heavier craft
# less and J does not charge the missed slew). "-mass" reruns them with the paper's own
# full-index mass weight a = 0.1 per kg, which makes UU well posed.
WELL_POSED_UU_IDS = ["7-mass", "8-mass"]
# What the sweep runs by default: the eleven cases and the four reruns above.
ALL_IDS = [*CASE_IDS, *HEADLINE_IDS, *WELL_POSED_UU_IDS]
# Chosen by measurement (`python -m benchmarks.optimizers` and the sweep itself; wall time
# to the gradient tolerance, docs/bench_optimizers.txt): projected Gauss-Newton with its
# secant correction where it is fastest, on CU, CC and UC (cases 1, 5, 3: about half the
# time of SPG, SPG and BFGS); projected BFGS on UU, where Gauss-Newton is slower (7-mass)
# and, on cases 7-8 (no finite minimizer), far from where BFGS is when the mass-ray test
# stops them. (Gauss-Newton finds a lower stationary point of 7-mass: see the README.)
DEFAULT_OPTIMIZER = {"CU": "gauss-newton", "CC": "gauss-newton", "UC": "gauss-newton", "UU": "bfgs"}
# Not Scenario().design: importing this module (as Dask's spawned workers do) must start no
# JAX, or the workers' XLA flags (csid_jax.configure_cpu) would come too late.
LAYOUT = cj.DesignLayout(len(PAPER["table2_initial"]["uniform"]["xi"]))
"""The paper's design vector (Table 2): its section areas, then the gains G1..G4."""
PREFIX = "case_"


def gains_text(gains) -> str:
    """`G1 = ... N m/rad, G2 = ... N m s/rad, G3 = ... N/m, G4 = ... N s/m` (6 digits)."""
    return ", ".join(
        f"{name} = {g:.6g} {unit}"
        for name, g, unit in zip(LAYOUT.gain_names, gains, LAYOUT.gain_units, strict=True)
    )


# Mass weight a (per kg): 0 for cases 1-8, 40 for case 9 (mass only), 0.1 for 10-11.
MASS_WEIGHT = {"no_mass": 0.0, "mass_only": 40.0, "full": 0.1}


@dataclasses.dataclass(frozen=True)
class Case:
    """One optimisation of the study: constraint set, start, index, orbit on or off."""

    case_id: str
    constraints: str
    initial: str  # "uniform", "tailored" or "case5" (case 5's final areas, Table 2 gains)
    index: str  # "no_mass", "mass_only" or "full"
    orbit: bool = True

    @property
    def default_optimizer(self) -> str:
        return DEFAULT_OPTIMIZER[self.constraints]

    @property
    def unbounded_mass(self) -> bool:
        """No box and no mass term: J may keep falling as mass is added (cases 7-8)."""
        return self.constraints == "UU" and MASS_WEIGHT[self.index] == 0.0

    @property
    def depends_on(self) -> str | None:
        return "5" if self.initial == "case5" else None

    def scenario(self, base: dict | None = None, **overrides) -> cj.Scenario:
        """The case's scenario: `base` (Scenario fields, e.g. a `--scenario` file's; None:
        the nominal scenario) with `overrides` on top, then the case's own mass weight,
        zero integral weights for the mass-only index, and mu = 0 without orbit."""
        # The base mapping names its model (`model = "spatial"` for the 3-D one).
        sc = (
            cj.scenario_from_mapping({**base, **overrides}, "case scenario")
            if base
            else cj.Scenario(**overrides)
        )
        sc = eqx.tree_at(lambda s: s.mass_weight, sc, jnp.asarray(MASS_WEIGHT[self.index]))
        if self.index == "mass_only":
            zero = jnp.zeros(())
            sc = eqx.tree_at(lambda s: (s.w_q, s.w_r, s.w_s), sc, (zero, zero, zero))
        if not self.orbit:
            sc = eqx.tree_at(lambda s: s.mu, sc, jnp.zeros(()))
        return sc

    def initial_design(self, finished: dict[str, dict] | None = None, gains=None) -> np.ndarray:
        """gamma0 `(LAYOUT.size,)`: the case's areas (uniform, tailored, or case 5's final
        ones in `finished`, by case id: `{"5": {"final": {"xi": ...}}}`), then `gains`
        (G1..G4: N m/rad, N m s/rad, N/m, N s/m; None: the paper's Table 2 gains, exactly)."""
        uniform = np.array(cj.initial_design("uniform"))
        gains = LAYOUT.gains(uniform) if gains is None else np.asarray(gains, dtype=float)
        if self.depends_on is None:
            return LAYOUT.join(LAYOUT.areas(np.array(cj.initial_design(self.initial))), gains)
        source = (finished or {}).get(self.depends_on)
        if source is None:
            raise ValueError(
                f"Case {self.case_id} starts from case {self.depends_on}, which has not run."
            )
        return LAYOUT.join(np.asarray(source["final"]["xi"], dtype=float), gains)

    def constraint(self, gamma0) -> cj.ConstraintSet:
        # The mass equality fixes M_B at the initial design's mass, M_B0.
        return cj.ConstraintSet(self.constraints, area_sum=float(np.sum(LAYOUT.areas(gamma0))))


def get_case(case_id: str, orbit: bool = True) -> Case:
    """Case `case_id`: "1".."11", optionally suffixed "-no-orbit" (mu = 0) or, for the UU
    cases 7 and 8, "-mass" (full index, a = 0.1 per kg)."""
    base, *suffixes = case_id.split("-", 1)
    suffix = suffixes[0] if suffixes else ""
    spec = PAPER["table3_cases"].get(base)
    known = {"", "no-orbit"} | ({"mass"} if spec and spec["constraints"] == "UU" else set())
    if spec is None or suffix not in known:
        raise ValueError(
            f"Unknown case {case_id!r}; cases are 1..11, <case>-no-orbit, and 7-mass, 8-mass (UU with a mass weight)."
        )
    index = "full" if suffix == "mass" else spec["index"]
    no_orbit = suffix == "no-orbit" or not orbit
    return Case(case_id, spec["constraints"], spec["initial"], index, orbit=not no_orbit)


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
    gamma0 = LAYOUT.join(
        areas, LAYOUT.gains(uniform) if options.start_gains is None else options.start_gains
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
