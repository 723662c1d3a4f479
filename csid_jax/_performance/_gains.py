"""Starting gains for a spacecraft other than the paper's: the Table 2 gains carried over
by keeping what they do, not their values."""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from .._scenario._scenario import PAPER_GAINS, Scenario
from .._shared import nominal_rigid_inertia
from .._structure._fea import beam_model


def _gain_scales(scenario: Scenario) -> Float[Array, " n_gains"]:
    """What each gain is measured against: I* / t_m^2, I* / t_m, omega_1^2 / Psi_1(L)^2,
    omega_1 / Psi_1(L)^2 of the uniform design (a scenario with `gain_scales`, such as
    several appendages', gives its own)."""
    own = getattr(scenario, "gain_scales", None)
    if own is not None:
        return own()
    inertia = nominal_rigid_inertia(scenario)
    beam = beam_model(jnp.ones(scenario.n_sections), scenario)
    omega, tip = beam.omega[0], beam.tip_shape[0]
    t_m = scenario.slew_time
    return jnp.stack([inertia / t_m**2, inertia / t_m, omega**2 / tip**2, omega / tip**2])


def starting_gains(
    scenario: Scenario, reference: Scenario | None = None
) -> Float[Array, " n_gains"]:
    """The paper's starting gains (Table 2) carried over to `scenario`.

    They keep, for the uniform design, what the gains do on the `reference` spacecraft
    (default: the paper's, `Scenario()`):

    - G1, G2 (hub attitude feedback): the rigid closed loop's natural frequency times
        the slew time, omega_c t_m, and its damping ratio; so G1 scales with I* / t_m^2
        and G2 with I* / t_m (I* the rigid in-plane inertia about the mass centre).
    - G3, G4 (tip force on the tip deflection and rate): the stiffness and the damping
        ratio they add to the first bending mode relative to its own, G3 Psi_1(L)^2 /
        omega_1^2 and G4 Psi_1(L)^2 / (2 omega_1) (Psi_1 mass-normalised).

    On the paper's spacecraft they are the Table 2 gains exactly. A starting point for the
    optimizer, not a tuned design.

    **Returns:** `(n_gains,)`: G1 (N m/rad), G2 (N m s/rad), G3 (N/m), G4 (N s/m).
    """
    # Fields set by eqx.tree_at (a negative hub inertia, say) are checked here.
    scenario = scenario.checked()
    reference = Scenario() if reference is None else reference.checked()
    return jnp.asarray(PAPER_GAINS) * _gain_scales(scenario) / _gain_scales(reference)
