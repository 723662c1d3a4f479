"""The performance index J(gamma) (paper Eq. 8, [the model][model-performance-index]) and its calibration."""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .._scenario._scenario import PAPER_GAINS, Scenario, _is_concrete
from .._solve._discrete_adjoint import DiscreteAdjoint
from .._solve._simulate import readable_summary, solve_design

PAPER_J0_CASE1 = 111.73


class CostBreakdown(eqx.Module):
    """The terms of J. `total = mass + q + r + s`; `mass = a M_B`; `q`, `r`, `s` are the
    weighted halves 1/2 w int(...) dt; `q_integral`, `r_integral`, `s_integral` are the
    unweighted integrals int(...) dt; `beam_mass` M_B in kg; `num_steps`, `succeeded` of
    the solve."""

    total: Float[Array, ""]
    mass: Float[Array, ""]
    q: Float[Array, ""]
    r: Float[Array, ""]
    s: Float[Array, ""]
    q_integral: Float[Array, ""]
    r_integral: Float[Array, ""]
    s_integral: Float[Array, ""]
    beam_mass: Float[Array, ""]
    num_steps: Int[Array, ""]
    succeeded: Bool[Array, ""]

    def __repr__(self) -> str:
        return readable_summary(self, _cost_lines)


def _cost_lines(c) -> list[str]:
    status = "succeeded" if bool(c.succeeded) else "FAILED (J is NaN)"
    return [
        f"J = {float(c.total):.6g}  (mass {float(c.mass):.6g} + Q {float(c.q):.6g} + R {float(c.r):.6g} + S {float(c.s):.6g})",
        f"  mass term a M_B: {float(c.mass):.6g}, beam mass M_B = {float(c.beam_mass):.6g} kg",
        f"  Q, vibration:  1/2 w_q x {float(c.q_integral):.6g}",
        f"  R, control:    1/2 w_r x {float(c.r_integral):.6g}",
        f"  S, tracking:   1/2 w_s x {float(c.s_integral):.6g}",
        f"  solve: {int(c.num_steps)} steps, {status}",
    ]


def cost_breakdown(
    gamma: Float[Array, " n_design"],
    scenario: Scenario,
    *,
    adjoint: diffrax.AbstractAdjoint | DiscreteAdjoint | None = None,
    throw: bool = True,
    step_budget: Int[Array, ""] | int | None = None,
) -> CostBreakdown:
    """J and its terms for design `gamma`; see [`csid_jax.performance_index`][]."""
    scenario = scenario.checked()
    field, sol, ys, succeeded = solve_design(
        gamma, scenario, diffrax.SaveAt(t1=True), adjoint, throw=throw, step_budget=step_budget
    )
    q_int, r_int, s_int = ys[-1, field.layout.costs]
    m_b = field.structural_mass()
    mass = scenario.mass_weight * m_b
    q = 0.5 * scenario.w_q * q_int
    r = 0.5 * scenario.w_r * r_int
    s = 0.5 * scenario.w_s * s_int
    total = mass + q + r + s
    if not throw:
        # A factor, not a `where`: the gradient of a failed solve is NaN too, not zero.
        total = total * jnp.where(succeeded, 1.0, jnp.nan)
    return CostBreakdown(
        total=total,
        mass=mass,
        q=q,
        r=r,
        s=s,
        q_integral=q_int,
        r_integral=r_int,
        s_integral=s_int,
        beam_mass=m_b,
        num_steps=sol.stats["num_steps"],
        succeeded=succeeded,
    )


def performance_index(
    gamma: Float[Array, " n_design"],
    scenario: Scenario,
    *,
    adjoint: diffrax.AbstractAdjoint | DiscreteAdjoint | None = None,
    throw: bool = True,
    step_budget: Int[Array, ""] | int | None = None,
) -> Float[Array, ""]:
    """The performance index

        J = a M_B + 1/2 int_0^tf [ w_Q (deta.deta + eta^T Omega^2 eta)
                                 + w_R (T_fb^2 + (l F)^2)
                                 + w_S ((Theta - Theta_ref)^2 + (dTheta - dTheta_ref)^2) ] dt,

    the integrand integrated as extra ODE states. A pure JAX function: `jax.grad`,
    `jax.jit` and `jax.vmap` apply to it.

    **Arguments:**

    - `gamma`: design `(n_design,)` (`scenario.design`): area ratios xi_1..xi_n (root
        first), then the gains G1..G4.
    - `scenario`: a [`csid_jax.Scenario`][] (weights, a, solver settings).
    - `adjoint`: how to differentiate through the solve. Default (`None`):
        [`csid_jax.DiscreteAdjoint`][], reverse mode through the accepted steps for
        `jax.grad`/`jax.vjp`, itself differentiable forward (`jax.hessian`, Hessian-vector
        products as `jax.jvp` of `jax.grad`). [`csid_jax.checkpoint_adjoint`][] gives
        diffrax's own reverse mode; `diffrax.ForwardMode()` forward mode (`jax.jvp`,
        `jax.jacfwd` of J itself).
    - `throw`: raise on a failed solve; with `throw=False` a failed solve returns NaN
        (and a NaN gradient).
    - `step_budget`: end the solve as failed after this many steps (accepted and
        rejected), below the static `Scenario.max_steps`. A traced int: changing it never
        recompiles. The optimizers give trial designs a budget of twice the steps of the
        last accepted design, so a failing trial costs at most about two solves.

    **Returns:** J, a scalar (dimensionless).
    """
    return cost_breakdown(
        gamma, scenario, adjoint=adjoint, throw=throw, step_budget=step_budget
    ).total


def calibrate_weights(
    scenario: Scenario,
    gamma: Float[Array, " n_design"] | None = None,
    target: float = PAPER_J0_CASE1,
) -> Scenario:
    """Weights making each integral term of J equal `target / 3` at design `gamma`.

    The paper chose w_Q, w_R, w_S "to yield roughly equal magnitude contributions" at
    its start; the frozen defaults do that for the nominal scenario (uniform start, J0 =
    111.73, a = 0; [the model][model-weights]). **For your own spacecraft, recalibrate**: the terms
    scale with the inertia, the slew and the beam, so the paper's weights leave the terms
    unequal and J0 far from the paper's. Calibrate once, at your starting design and after choosing its gains
    (the terms depend on them; see [`csid_jax.starting_gains`][]), then keep the weights
    for the whole optimization: recalibrating during it changes the problem. A J is
    comparable only with J's of the same weights. The trajectory does not depend on the
    weights, so one simulation suffices.

    **Arguments:**

    - `scenario`: the scenario whose weights are replaced.
    - `gamma`: the design to calibrate at, `(n_design,)`; default the uniform areas
        (xi = 1) with the paper's starting gains (Table 2).
    - `target`: J at `gamma` with the mass term left out; default 111.73 (the paper's J0
        of case 1).

    **Returns:** `scenario` with `w_q`, `w_r`, `w_s` replaced.

    **Raises:** `ValueError` for a `target` that is not finite and positive (0 would make
    J = 0 for every design); for a scenario with no slew (`slew_angle = 0`) that starts at
    rest (`theta_rate0`, `eta0`, `eta_rate0` all zero), where only the gravity-gradient
    drift moves the spacecraft and the weights would be arbitrary (w_q ~ 1e9): give
    `w_q`, `w_r`, `w_s` yourself; and where a term's integral is zero or not finite.
    Traced values are checked at run time.
    """
    if _is_concrete(target):
        if (
            isinstance(target, bool)
            or not np.ndim(target) == 0
            or not np.isfinite(target)
            or not target > 0
        ):
            raise ValueError(f"calibrate_weights: target must be a finite J > 0, got {target!r}.")
    else:
        target = eqx.error_if(
            target, ~(jnp.isfinite(target) & (target > 0)), "calibrate_weights: target must be > 0."
        )
    scenario = scenario.checked()
    at_rest = [scenario.slew_angle, scenario.theta_rate0, scenario.eta0, scenario.eta_rate0]
    if all(_is_concrete(x) for x in at_rest) and not any(
        np.any(np.asarray(x) != 0) for x in at_rest
    ):
        raise ValueError(
            "calibrate_weights: Scenario.slew_angle is 0 and the spacecraft starts at rest, so only the "
            "gravity-gradient drift excites J's integral terms and the weights would be arbitrary; "
            "give w_q, w_r and w_s yourself (or a slew, or an initial motion to calibrate on)."
        )
    if gamma is None:
        gamma = scenario.design.join(jnp.ones(scenario.design.n_sections), jnp.asarray(PAPER_GAINS))
    terms = cost_breakdown(gamma, scenario)
    share = target / 3.0
    weights = [
        2 * share / terms.q_integral,
        2 * share / terms.r_integral,
        2 * share / terms.s_integral,
    ]
    for name, weight in zip(("w_q", "w_r", "w_s"), weights):
        if _is_concrete(weight) and not (np.isfinite(weight) and weight > 0):
            raise ValueError(
                f"calibrate_weights: {name} would be {float(weight)}: its integral term is zero or not "
                "finite at gamma; give w_q, w_r and w_s yourself."
            )
    return eqx.tree_at(lambda s: (s.w_q, s.w_r, s.w_s), scenario, tuple(weights))
