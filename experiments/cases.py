"""The eleven cases of the paper's Table 3 (docs/model.md), as runnable setups."""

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
# to the gradient tolerance, docs/bench_optimizers.txt): projected Gauss-Newton with its
# secant correction where it is fastest, on CU, CC and UC (cases 1, 5, 3: about half the
# time of SPG, SPG and BFGS); projected BFGS on UU, where Gauss-Newton is slower (7-mass)
# and, on cases 7-8 (no finite minimizer), far from where BFGS is when the mass-ray test
# stops them. (Gauss-Newton finds a lower stationary point of 7-mass: see the README.)
DEFAULT_OPTIMIZER = {"CU": "gauss-newton", "CC": "gauss-newton", "UC": "gauss-newton", "UU": "bfgs"}
GAIN_UNITS = ("N m/rad", "N m s/rad", "N/m", "N s/m")
"""The units of G1..G4."""


def gains_text(gains) -> str:
    """`G1 = ... N m/rad, G2 = ... N m s/rad, G3 = ... N/m, G4 = ... N s/m` (6 digits)."""
    return ", ".join(f"G{i} = {g:.6g} {unit}" for i, (g, unit) in enumerate(zip(gains, GAIN_UNITS), 1))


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
    def paper_case(self) -> str:
        return self.case_id.split("-")[0]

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
        sc = cj.Scenario(**{**base, **overrides}) if base else cj.Scenario(**overrides)
        sc = eqx.tree_at(lambda s: s.mass_weight, sc, jnp.asarray(MASS_WEIGHT[self.index]))
        if self.index == "mass_only":
            zero = jnp.zeros(())
            sc = eqx.tree_at(lambda s: (s.w_q, s.w_r, s.w_s), sc, (zero, zero, zero))
        if not self.orbit:
            sc = eqx.tree_at(lambda s: s.mu, sc, jnp.zeros(()))
        return sc

    def initial_design(self, finished: dict[str, dict], gains=None) -> np.ndarray:
        """gamma0 `(14,)`: the case's areas (uniform, tailored, or case 5's final ones in
        `finished`), then `gains` (G1..G4: N m/rad, N m s/rad, N/m, N s/m; None: the
        paper's Table 2 gains, exactly)."""
        if self.initial in ("uniform", "tailored"):
            gamma = np.array(cj.initial_design(self.initial))
        else:
            source = finished.get(self.depends_on)
            if source is None:
                raise ValueError(f"Case {self.case_id} starts from case {self.depends_on}, which has not run.")
            gamma = np.array(cj.initial_design("uniform"))
            gamma[:10] = source["final"]["xi"]
        if gains is not None:
            gamma[10:] = np.asarray(gains, dtype=float)
        return gamma

    def constraint(self, gamma0) -> cj.ConstraintSet:
        # The mass equality fixes M_B at the initial design's mass, M_B0.
        return cj.ConstraintSet(self.constraints, area_sum=float(np.sum(gamma0[:10])))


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
    """Case ids with their dependencies first (cases 9 and 11 need case 5)."""
    ordered: list[str] = []
    for cid in case_ids:
        dep = get_case(cid).depends_on
        if dep is not None and dep not in ordered:
            ordered.append(dep)
        if cid not in ordered:
            ordered.append(cid)
    return ordered
