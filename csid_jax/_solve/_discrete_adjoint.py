"""The discrete adjoint of an explicit Runge-Kutta solve: reverse mode through the
accepted steps of diffrax's forward solve, and nothing of its step-size control."""

from __future__ import annotations

import diffrax
import equinox as eqx
import equinox.internal as eqxi
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float


class DiscreteAdjoint(eqx.Module):
    """Reverse mode for an explicit Runge-Kutta solve that saves only its final state
    (`SaveAt(t1=True)`), the default of [`csid_jax.performance_index`][].

    diffrax integrates forward and keeps every accepted step's state (a buffer of
    `Scenario.max_steps` states). The backward pass walks those steps in reverse and
    applies the VJP of one Runge-Kutta step, built from the solver's Butcher tableau
    (only the stages the solution uses, not the error estimate), to the adjoint state.
    Step sizes, as in diffrax's own reverse mode, are constants: the result is the exact
    derivative of the discrete solution J computes.

    Its backward pass is plain JAX, so it can itself be differentiated forward:
    `jax.hessian` (forward over reverse) and Hessian-vector products
    (`jax.jvp` of `jax.grad`) work. It has no forward mode of its own: for `jax.jvp` or
    `jax.jacfwd` of J use `diffrax.ForwardMode()`.

    With respect to the end time t_final and the torque switch times (`Scenario.slew_time`
    moves them), the steps the controller clipped to them move with them: the last step's
    end, and each step that ends just before a switch and the one that starts just after
    it. diffrax's reverse mode also moves the step sizes proposed after a clip, so these
    derivatives differ from its by the solver's tolerance, not by rounding.
    """


def _tableau_arrays(tableau: diffrax.ButcherTableau):
    """`(a, b, c)` of an explicit tableau as dense arrays, cut after the last stage the
    solution `y1 = y0 + dt sum_i b_i k_i` uses (an FSAL method's last stage feeds only
    the error estimate and the next step)."""
    s = len(tableau.b_sol)
    a = np.zeros((s, s))
    for i, row in enumerate(tableau.a_lower):
        a[i + 1, : len(row)] = row
    b = np.asarray(tableau.b_sol, dtype=float)
    c = np.concatenate([[0.0], np.asarray(tableau.c, dtype=float)])
    used = int(np.flatnonzero(b)[-1]) + 1
    return a[:used, :used], b[:used], c[:used]


def runge_kutta_step(static, tableau: diffrax.ButcherTableau):
    """`step(t0, t1, y0, dynamic) -> y1`: one explicit Runge-Kutta step over [t0, t1] (s)
    of the vector field `eqx.combine(dynamic, static)`, `(t, y, args) -> dy/dt`. The stages run in a `lax.scan`, one vector field in the compiled
    loop body as in diffrax; their times are diffrax's (`t1` where c_i = 1), so the
    vector field sees the same side of a torque switch as in the forward solve.

    The vector field is a `jax.checkpoint`: reverse mode recomputes it inside each
    stage's VJP instead of stacking its intermediate values over the stages (measured
    faster; docs/performance.md)."""
    a, b, c = (jnp.asarray(x) for x in _tableau_arrays(tableau))

    @jax.checkpoint
    def vector_field(dynamic, t, y):
        return eqx.combine(dynamic, static)(t, y, None)

    def step(t0, t1, y0, dynamic):
        dt = t1 - t0

        def stage(ks, i):
            yi = y0 + dt * (a[i] @ ks)
            ti = jnp.where(c[i] == 1, t1, t0 + c[i] * dt)
            return ks.at[i].set(vector_field(dynamic, ti, yi)), None

        ks, _ = jax.lax.scan(
            stage, jnp.zeros((b.shape[0], y0.shape[0]), y0.dtype), jnp.arange(b.shape[0])
        )
        return y0 + dt * (b @ ks)

    return step


def _step_end(saved_t, jump_ts):
    """Where an accepted step ended, from the time diffrax saved with it (`SaveAt(steps=True)`
    saves the next step's start). diffrax's `ClipStepSizeController` ends a step at
    `prevbefore(jump)` and starts the next at `nextafter(jump)`, skipping the jump time;
    elsewhere the two are the same time."""
    jumped = jnp.any(eqxi.prevbefore(saved_t) == jump_ts)
    return jnp.where(jumped, eqxi.prevbefore(eqxi.prevbefore(saved_t)), saved_t)


def _solve(differentiable, field_static, t0, solver, max_steps, saveat) -> diffrax.Solution:
    """diffrax's forward solve. `ForwardMode`: this loop is jvp-able, so the VJP below can
    itself be differentiated forward (Hessian-vector products); it is never
    reverse-differentiated."""
    dynamic, y0, times, (controller, dt0) = differentiable
    return diffrax.diffeqsolve(
        diffrax.ODETerm(eqx.combine(dynamic, field_static)),
        solver,
        t0=t0,
        t1=times["t1"],
        dt0=dt0,
        y0=y0,
        saveat=saveat,
        stepsize_controller=controller,
        adjoint=diffrax.ForwardMode(),
        max_steps=max_steps,
        throw=False,
    )


def _final(sol: diffrax.Solution) -> diffrax.Solution:
    """The solution as `SaveAt(t1=True)` gives it, from the per-step save buffer."""
    last = jnp.maximum(sol.stats["num_accepted_steps"] - 1, 0)
    return eqx.tree_at(lambda s: (s.ts, s.ys), sol, (sol.ts[last][None], sol.ys[last][None]))


# `differentiable` is (field's arrays, y0, {"t1", "jump_ts"}, (controller, dt0)); the
# controller's tolerances and dt0 have zero derivative (the step sizes are constants, as
# in diffrax's reverse mode), and its copy of the jump times is the one in `times`.
@eqx.filter_custom_vjp
def _final_state(differentiable, field_static, t0, solver, max_steps):
    # Not differentiated (J-only, the line searches): the final state alone, no buffer.
    return _solve(differentiable, field_static, t0, solver, max_steps, diffrax.SaveAt(t1=True))


@_final_state.def_fwd
def _final_state_fwd(perturbed, differentiable, field_static, t0, solver, max_steps):
    del perturbed
    # Every accepted step's state, for the backward pass (a buffer of `max_steps`).
    sol = _solve(differentiable, field_static, t0, solver, max_steps, diffrax.SaveAt(steps=True))
    return _final(sol), (sol.ts, sol.ys, sol.stats["num_accepted_steps"])


@_final_state.def_bwd
def _final_state_bwd(
    residuals, grad_sol, perturbed, differentiable, field_static, t0, solver, max_steps
):
    del max_steps
    dynamic, y0, times, steering = differentiable
    ts, ys, num = residuals
    jump_ts = times["jump_ts"]
    # Only the perturbed leaves are differentiated: the others are constants of the VJP.
    dynamic, fixed = eqx.partition(dynamic, perturbed[0])
    step = runge_kutta_step(eqx.combine(fixed, field_static), solver.tableau)
    with_times = any(jax.tree_util.tree_leaves(perturbed[2]))
    zero = jnp.zeros((), ts.dtype)
    init = (
        num - 1,
        jnp.zeros_like(y0) if grad_sol.ys is None else grad_sol.ys[0],
        jax.tree_util.tree_map(jnp.zeros_like, dynamic),
        {"t1": zero, "jump_ts": jnp.zeros_like(jump_ts)},
    )

    def body(carry):
        n, lam, mu, mu_t = carry
        previous = jnp.maximum(n - 1, 0)
        y_start = jnp.where(n == 0, y0, ys[previous])
        t_start = jnp.where(n == 0, t0, ts[previous])
        t_end = _step_end(ts[n], jump_ts)
        if with_times:
            _, vjp = jax.vjp(lambda y, p, a, b: step(a, b, y, p), y_start, dynamic, t_start, t_end)
            lam, dmu, d_start, d_end = vjp(lam)
            # The step ends the controller clipped move with their clip times: the last
            # step's end with t_final, a step's end before a jump and the next step's start
            # after it with that jump time. Every other step time is a constant.
            ends_at_jump = eqxi.prevbefore(ts[n]) == jump_ts
            starts_at_jump = (n > 0) & (eqxi.prevbefore(ts[previous]) == jump_ts)
            mu_t = {
                "t1": mu_t["t1"] + jnp.where(n == num - 1, d_end, zero),
                "jump_ts": mu_t["jump_ts"]
                + jnp.where(ends_at_jump, d_end, zero)
                + jnp.where(starts_at_jump, d_start, zero),
            }
        else:
            _, vjp = jax.vjp(lambda y, p: step(t_start, t_end, y, p), y_start, dynamic)
            lam, dmu = vjp(lam)
        return n - 1, lam, jax.tree_util.tree_map(jnp.add, mu, dmu), mu_t

    # The accepted steps in reverse: the adjoint recurrence lam_n = (d y_{n+1}/d y_n)^T
    # lam_{n+1}, and the parameters' adjoint summed over the steps.
    _, adjoint_y, adjoint_p, adjoint_t = jax.lax.while_loop(lambda carry: carry[0] >= 0, body, init)
    adjoint_t = jax.tree_util.tree_map(lambda x, on: x if on else None, adjoint_t, perturbed[2])
    return adjoint_p, adjoint_y, adjoint_t, jax.tree_util.tree_map(lambda _: None, steering)


def _closes_over_arrays(field) -> bool:
    cells = getattr(field, "__closure__", None) or ()
    return any(
        isinstance(getattr(c, "cell_contents", None), (jax.Array, np.ndarray)) for c in cells
    )


def solve_final_state(
    field,
    solver: diffrax.AbstractRungeKutta,
    t0: float,
    t1: Float[Array, ""],
    y0: Float[Array, " state"],
    controller: diffrax.AbstractStepSizeController,
    *,
    jump_ts: Float[Array, " jumps"] | None = None,
    max_steps: int,
    dt0: float | None = None,
) -> diffrax.Solution:
    """`diffrax.diffeqsolve` of `field` from `t0` to `t1` (s), saving the final state
    only (`sol.ys` of shape `(1, state)`), differentiated by [`csid_jax.DiscreteAdjoint`][].
    Never throws: check `sol.result`.

    **Arguments:**

    - `field`: the vector field `(t, y, args) -> dy/dt` (`args` is None), an equinox
        Module or a `jax.tree_util.Partial`: its array leaves are what the VJP
        differentiates (a plain closure over arrays would hide them, so it is refused).
    - `solver`: an explicit Runge-Kutta solver (its `tableau`: Dopri8, Tsit5, Dopri5...).
    - `controller`, `dt0`, `max_steps`: as for `diffrax.diffeqsolve`.
    - `jump_ts`: the times (s) the `controller`'s `ClipStepSizeController` clips steps at,
        where the field may jump; default none.
    """
    if _closes_over_arrays(field):
        raise ValueError(
            "solve_final_state: the vector field is a function closing over arrays, which the discrete adjoint "
            "cannot see; pass an equinox Module or jax.tree_util.Partial(function, *arrays) instead."
        )
    if (
        not isinstance(solver.tableau, diffrax.ButcherTableau)
        or getattr(solver.tableau, "a_diagonal", None) is not None
    ):
        raise ValueError(
            f"solve_final_state needs an explicit Runge-Kutta solver, got {type(solver).__name__}."
        )
    jump_ts = jnp.zeros((0,)) if jump_ts is None else jnp.asarray(jump_ts)
    dynamic, static = eqx.partition(field, eqx.is_inexact_array)
    times = {"t1": jnp.asarray(t1), "jump_ts": jump_ts}
    try:
        return _final_state((dynamic, y0, times, (controller, dt0)), static, t0, solver, max_steps)
    except TypeError as error:
        if "forward-mode" not in str(error):
            raise
        raise TypeError(
            "jax.jvp / jax.jacfwd through the discrete adjoint (the default adjoint of J): it is reverse mode "
            "only. For forward mode pass adjoint=diffrax.ForwardMode(), e.g. "
            "jax.jvp(functools.partial(cj.performance_index, adjoint=diffrax.ForwardMode()), ...). "
            "jax.hessian and jax.jvp of jax.grad work with the default."
        ) from error
