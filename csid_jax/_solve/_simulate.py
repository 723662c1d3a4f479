"""Integrating a model's closed loop with diffrax: `solve`, `solve_design` and `simulate`."""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .._model import (
    AbstractClosedLoop,
    closed_loop,
    initial_state,
    jump_times,
    state_scales,
    trajectory,
)
from .._scenario._scenario import SOLVERS, Scenario
from ._discrete_adjoint import DiscreteAdjoint, solve_final_state
from ._stiffness import solve_failure


def readable_summary(module: eqx.Module, lines) -> str:
    """`Name: values` of a concrete, unbatched result; equinox's structural repr
    (shapes and dtypes) while traced or batched."""
    name = type(module).__name__
    leaves = jax.tree_util.tree_leaves(module)
    concrete = not any(isinstance(x, jax.core.Tracer) for x in leaves)
    if not concrete or np.ndim(module.num_steps) != 0:
        return eqx.tree_pformat(module)
    first, *rest = lines(module)
    return "\n".join([f"{name}: {first}", *rest, *_saturation_lines(module)])


def _saturation_lines(trajectory) -> list[str]:
    """A line when an actuator limit cut the commanded torque or force."""
    pairs = (("torque", "N m"), ("force", "N"))
    cut = [
        f"{name} {np.max(np.abs(getattr(trajectory, 'commanded_' + name))):.4g} {unit} "
        f"(applied at most {np.max(np.abs(getattr(trajectory, name))):.4g} {unit})"
        for name, unit in pairs
        if hasattr(trajectory, "commanded_" + name)
        and np.any(
            np.asarray(getattr(trajectory, "commanded_" + name))
            != np.asarray(getattr(trajectory, name))
        )
    ]
    return [f"  actuators saturated: commanded up to {'; '.join(cut)}"] if cut else []


# A checkpoint of the solve's carry is ~1 kB for SaveAt(t1=True): 16384 of them cost
# ~16 MB and cover more steps than a sound design takes (docs/performance.md).
MAX_CHECKPOINTS = 16_384


_SAVE_Y = diffrax.SaveAt(t1=True).subs.fn


def _final_state_only(saveat: diffrax.SaveAt) -> bool:
    """Whether `saveat` is `SaveAt(t1=True)`: the final state, nothing else."""
    sub = saveat.subs
    if (
        not isinstance(sub, diffrax.SubSaveAt)
        or saveat.dense
        or saveat.solver_state
        or saveat.controller_state
    ):
        return False
    return sub.t1 and not sub.t0 and sub.ts is None and not sub.steps and sub.fn is _SAVE_Y


def checkpoint_adjoint(
    scenario: Scenario, saveat: diffrax.SaveAt
) -> diffrax.RecursiveCheckpointAdjoint:
    """diffrax's reverse mode as this project configures it. When only the final state is
    saved: one checkpoint per step, up to `min(Scenario.max_steps, MAX_CHECKPOINTS)`, so
    the backward pass re-runs each step once, where diffrax's default (binomial
    checkpointing for `max_steps`) re-runs steps several times. Otherwise diffrax's
    default `RecursiveCheckpointAdjoint()`, whose checkpoints do not copy the save buffer."""
    if _final_state_only(saveat):
        return diffrax.RecursiveCheckpointAdjoint(
            checkpoints=min(scenario.max_steps, MAX_CHECKPOINTS)
        )
    return diffrax.RecursiveCheckpointAdjoint()


def default_adjoint(
    scenario: Scenario, saveat: diffrax.SaveAt
) -> diffrax.AbstractAdjoint | DiscreteAdjoint:
    """The adjoint a solve uses when none is given: [`csid_jax.DiscreteAdjoint`][] when
    only the final state is saved (J), otherwise `checkpoint_adjoint`."""
    if _final_state_only(saveat):
        return DiscreteAdjoint()
    return checkpoint_adjoint(scenario, saveat)


class _StepBudget(diffrax.AbstractAdaptiveStepSizeController):
    """Wraps an adaptive controller: the solve ends with `max_steps_reached` once it has
    made `budget` steps (accepted and rejected). Unlike diffrax's static `max_steps`,
    `budget` is traced, so a new budget never recompiles; it bounds the cost of a trial
    design that the optimizers would reject anyway."""

    controller: diffrax.AbstractAdaptiveStepSizeController
    budget: Int[Array, ""]

    @property
    def rtol(self):
        return self.controller.rtol

    @property
    def atol(self):
        return self.controller.atol

    @property
    def norm(self):
        return self.controller.norm

    def wrap(self, direction):
        return eqx.tree_at(lambda s: s.controller, self, self.controller.wrap(direction))

    def init(self, terms, t0, t1, y0, dt0, args, func, error_order):
        t1_next, inner = self.controller.init(terms, t0, t1, y0, dt0, args, func, error_order)
        return t1_next, (jnp.zeros((), jnp.int32), inner)

    def adapt_step_size(
        self, t0, t1, y0, y1_candidate, args, y_error, error_order, controller_state
    ):
        count, inner = controller_state
        keep, next_t0, next_t1, jump, inner, result = self.controller.adapt_step_size(
            t0, t1, y0, y1_candidate, args, y_error, error_order, inner
        )
        count = count + 1
        result = diffrax.RESULTS.where(
            (count >= self.budget) & (result == diffrax.RESULTS.successful),
            diffrax.RESULTS.max_steps_reached,
            result,
        )
        return keep, next_t0, next_t1, jump, (count, inner), result


def solve(
    field,
    scenario: Scenario,
    saveat: diffrax.SaveAt,
    adjoint: diffrax.AbstractAdjoint | DiscreteAdjoint | None = None,
    *,
    y0: Float[Array, " state"] | None = None,
    atol: Float[Array, " state"] | None = None,
    norm=None,
    step_budget: Int[Array, ""] | None = None,
) -> diffrax.Solution:
    """Integrate `field` from 0 to t_final with `scenario.solver`, the adaptive controller told of
    the torque switches at t_m/2 and t_m. Never throws: check `sol.result`. `adjoint`
    (default `default_adjoint`) may be a diffrax adjoint or [`csid_jax.DiscreteAdjoint`][]
    (final state only).

    `y0` (default [`csid_jax.initial_state`][]), the absolute tolerance vector `atol`
    (default `scenario.atol * state_scales`) and the error `norm` (default RMS) are
    for augmented systems, such as the forward sensitivities, whose steps must be
    those of the plain solve. `step_budget` (traced int) ends the solve as failed
    after that many steps, below the static `scenario.max_steps`."""
    jump_ts = jump_times(scenario)
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(
            rtol=scenario.rtol,
            atol=scenario.atol * state_scales(scenario) if atol is None else atol,
            **({} if norm is None else {"norm": norm}),
        ),
        jump_ts=jump_ts,
    )
    if step_budget is not None:
        budget = jnp.asarray(step_budget, dtype=jnp.int32)
        if not isinstance(budget, jax.core.Tracer) and (budget.shape != () or int(budget) < 1):
            raise ValueError(f"step_budget must be an int >= 1, got {step_budget!r}.")
        controller = _StepBudget(controller, budget)
    y0 = initial_state(scenario) if y0 is None else y0
    adjoint = default_adjoint(scenario, saveat) if adjoint is None else adjoint
    solver = SOLVERS[scenario.solver]()
    if isinstance(adjoint, DiscreteAdjoint):
        if not _final_state_only(saveat):
            raise ValueError(
                "csid_jax.DiscreteAdjoint differentiates the final state only (SaveAt(t1=True)); "
                "for saved trajectories use diffrax.RecursiveCheckpointAdjoint()."
            )
        return solve_final_state(
            field,
            solver,
            0.0,
            scenario.t_final,
            y0,
            controller,
            jump_ts=jump_ts,
            max_steps=scenario.max_steps,
        )
    return diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        solver,
        t0=0.0,
        t1=scenario.t_final,
        dt0=None,
        y0=y0,
        saveat=saveat,
        stepsize_controller=controller,
        adjoint=adjoint,
        max_steps=scenario.max_steps,
        throw=False,
    )


def check_solution(value, sol: diffrax.Solution, throw: bool, diagnose=None):
    """`(value, succeeded)`; with `throw`, a failed or non-finite solve raises.

    `diagnose(steps, limit) -> str`, where given, says why a concrete (untraced) solve
    failed, as a `RuntimeError`: a design too stiff for the explicit solver, a step limit
    too small, or a non-finite state. Traced solves raise at run time with a fixed message."""
    finite = jnp.all(jnp.isfinite(sol.ys))
    reached = sol.result == diffrax.RESULTS.max_steps_reached
    succeeded = (sol.result == diffrax.RESULTS.successful) & finite
    if throw and diagnose is not None and not isinstance(succeeded, jax.core.Tracer):
        if not bool(succeeded):
            steps = int(sol.stats["num_steps"])
            limit = steps if bool(reached) else sol.stats["max_steps"]
            raise RuntimeError(f"csid_jax: {diagnose(steps, limit)}.")
        return value, succeeded
    if throw:
        value = eqx.error_if(
            value,
            reached,
            f"csid_jax: the ODE solve reached its step limit (Scenario.max_steps = {sol.stats['max_steps']}, or "
            "the step_budget) before t_final. For a sound design, increase max_steps (or loosen rtol/atol); a "
            "design with huge gains or tiny areas is too stiff for the explicit solver, which must then take "
            "tiny steps, and more steps would only take longer.",
        )
        value = eqx.error_if(
            value,
            ~succeeded & ~reached,
            "csid_jax: the ODE solve failed: its state became non-finite (NaN or inf).",
        )
    return value, succeeded


def solve_design(
    gamma: Float[Array, " n_design"],
    scenario: Scenario,
    saveat: diffrax.SaveAt,
    adjoint: diffrax.AbstractAdjoint | DiscreteAdjoint | None = None,
    *,
    throw: bool = True,
    step_budget: Int[Array, ""] | None = None,
) -> tuple[AbstractClosedLoop, diffrax.Solution, Float[Array, "times state"], Bool[Array, ""]]:
    """The closed loop of design `gamma` in a checked `scenario`, solved and checked:
    `(field, sol, ys, succeeded)`, `ys` the saved states as `check_solution` passes them
    (with `throw`, a failed concrete solve raises saying why: `solve_failure`)."""
    field = closed_loop(gamma, scenario)
    sol = solve(field, scenario, saveat, adjoint, step_budget=step_budget)

    def diagnose(steps: int, limit: int) -> str:
        return solve_failure(gamma, scenario, steps, limit)

    ys, succeeded = check_solution(sol.ys, sol, throw, diagnose)
    return field, sol, ys, succeeded


def simulate(
    gamma: Float[Array, " n_design"],
    scenario: Scenario,
    ts: Float[Array, " times"] | None = None,
    *,
    adjoint: diffrax.AbstractAdjoint | None = None,
    throw: bool = True,
) -> eqx.Module:
    """Simulate the manoeuvre of design `gamma`.

    **Arguments:**

    - `gamma`: design `(n_design,)` (`scenario.design`): area ratios xi (root first),
        then the gains G1..G4.
    - `scenario`: a [`csid_jax.Scenario`][].
    - `ts`: save times in [0, t_final], s, increasing; default 361 points.
    - `adjoint`: a diffrax adjoint; default `RecursiveCheckpointAdjoint()` (reverse mode),
        `diffrax.ForwardMode()` for `jax.jvp`/`jacfwd`.
    - `throw`: raise if the solve fails (step limit, non-finite state). With
        `throw=False` check `Trajectory.succeeded`.

    **Returns:** a [`csid_jax.Trajectory`][] (a [`csid_jax.SpatialTrajectory`][] for a
    [`csid_jax.SpatialScenario`][]).
    """
    if ts is None:
        ts = jnp.linspace(0.0, 1.0, 361) * scenario.t_final
    ts = jnp.asarray(ts, dtype=jnp.float64)
    if ts.ndim != 1 or ts.shape[0] < 1:
        raise ValueError(f"ts must be a non-empty 1-D array of times, got shape {ts.shape}.")
    if isinstance(ts, jax.core.Tracer):
        ts = eqx.error_if(ts, ~jnp.all(jnp.isfinite(ts)), "ts must be finite times in s.")
    else:
        t_np = np.asarray(ts)
        if not np.all(np.isfinite(t_np)):
            raise ValueError(
                f"ts must be finite times in s, got {np.sum(~np.isfinite(t_np))} NaN or inf of {t_np.size}."
            )
        t_final = scenario.t_final  # traced: its range is not known here
        if not isinstance(t_final, jax.core.Tracer) and (
            np.any(np.diff(t_np) < 0) or t_np[0] < 0 or t_np[-1] > float(t_final) * (1 + 1e-12)
        ):
            raise ValueError("ts must be non-decreasing and lie within [0, scenario.t_final].")
    scenario = scenario.checked()
    field, sol, ys, succeeded = solve_design(
        gamma, scenario, diffrax.SaveAt(ts=ts), adjoint, throw=throw
    )
    return trajectory(scenario, field, ts, ys, sol, succeeded)
