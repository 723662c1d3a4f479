"""The own-spacecraft recipe in one function: starting design and calibrated weights."""

from __future__ import annotations

from typing import Literal

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._scenario._scenario import Scenario, paper_areas
from ._gains import starting_gains
from ._performance import calibrate_weights


def starting_point(
    scenario: Scenario,
    initial: Literal["uniform", "tailored"] = "uniform",
    calibrate: bool = True,
) -> tuple[Scenario, Float[Array, " n_design"]]:
    """Where an optimization of your own spacecraft starts, as the API, the example and
    `python -m experiments.sweep --scenario` all do it:

    1. the areas of the paper's `initial` design (`"uniform"`: xi = 1; `"tailored"`: the
        paper's Table 2 taper, for a scenario of its ten sections only);
    2. the gains [`csid_jax.starting_gains`][]`(scenario)`: the paper's carried over to
        this spacecraft by what they do (on the paper's spacecraft, its Table 2 gains);
    3. with `calibrate`, the weights w_q, w_r, w_s from
        [`csid_jax.calibrate_weights`][] at that design, so each integral term of J starts
        at 111.73 / 3. Keep them for the whole optimization.

    **Returns:** `(scenario, gamma0)`: the scenario (weights replaced when `calibrate`)
    and the starting design `(n_design,)`, areas then G1 (N m/rad), G2 (N m s/rad),
    G3 (N/m), G4 (N s/m), then any `design_positions` at
    [`Scenario.starting_positions`][csid_jax.Scenario.starting_positions].
    """
    if initial == "uniform":
        areas = jnp.ones(scenario.design.n_sections)
    elif initial == "tailored":
        tailored = paper_areas("tailored")
        if len(tailored) != scenario.design.n_sections:
            raise ValueError(
                f"starting_point: the tailored design has {len(tailored)} sections; this scenario has "
                f"n_sections = {scenario.design.n_sections}. Use initial='uniform'."
            )
        areas = jnp.asarray(tailored, dtype=jnp.float64)
    else:
        raise ValueError(
            f"starting_point: initial must be 'uniform' or 'tailored', got {initial!r}."
        )
    gamma0 = scenario.design.join(areas, starting_gains(scenario), scenario.starting_positions())
    if calibrate:
        scenario = calibrate_weights(scenario, gamma0)
    return scenario, gamma0
