"""The paper's facts: its tables (`PAPER`, from `paper_tables.json`), the eleven cases of
its Table 3 and the sweep's reruns (`Case`, `get_case`), the design layout of its Table
2, the mass weights of its indices, and the step limit its spacecraft is solved with."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import equinox as eqx
import jax.numpy as jnp
import numpy as np

import csid_jax as cj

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
# to the gradient tolerance, docs/data/bench_optimizers.txt): projected Gauss-Newton with its
# secant correction where it is fastest, on CU, CC and UC (cases 1, 5, 3: about half the
# time of SPG, SPG and BFGS); projected BFGS on UU, where Gauss-Newton is slower (7-mass)
# and, on cases 7-8 (no finite minimizer), far from where BFGS is when the mass-ray test
# stops them. (Gauss-Newton finds a lower stationary point of 7-mass: see the README.)
DEFAULT_OPTIMIZER = {"CU": "gauss-newton", "CC": "gauss-newton", "UC": "gauss-newton", "UU": "bfgs"}
# Not Scenario().design: importing this module (as Dask's spawned workers do) must start no
# JAX, or the workers' XLA flags (csid_jax.configure_cpu) would come too late.
LAYOUT = cj.DesignLayout(len(PAPER["table2_initial"]["uniform"]["xi"]))
"""The paper's design vector (Table 2): its section areas, then the gains G1..G4."""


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


# The paper's spacecraft: a failing line-search trial (absurd gains, say) runs to the
# step limit; this one, well above what its designs need, keeps that cheap. Its J values
# were computed so.
PAPER_MAX_STEPS = 20_000
