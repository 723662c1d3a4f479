"""Forward sensitivities: J, its gradient and its Gauss-Newton matrix from one solve.

The closed loop is integrated together with its sensitivities S_k = dy/dc_k along k
design directions (S_k' = f_y S_k + f_p dp_k, S_k(0) = 0) and with the Gauss-Newton
integral G = int Dr^T Dr dt of the weighted residuals r, whose squared norm is J's
integrand (J = a M_B + 1/2 int |r|^2 dt). The step-size controller sees only the plain
state, so the augmented solve takes the steps of J's own solve (a step right at the
acceptance threshold may round the other way in the other compiled program), and its
gradient is the derivative of that discrete solution: the one reverse mode gives, to
round-off (tests/test_sensitivity.py holds them to 1e-8).

G is the Gauss-Newton approximation of J's Hessian: it drops the terms in the residuals'
second derivatives, is positive semi-definite, and costs nothing beyond the gradient's
tangents. (The mass term a M_B is linear in the areas: its Hessian is zero.)
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int

from .._model import AbstractClosedLoop, closed_loop, initial_state, state_scales
from .._scenario._scenario import Scenario
from .._solve._simulate import check_solution, solve


class Sensitivities(eqx.Module):
    """J at a design and its derivatives along `k` directions.

    `value` J; `gradient` `(k,)` dJ/dc; `gauss_newton` `(k, k)` the Gauss-Newton matrix
    of J in the same directions; `num_steps`, `succeeded` of the solve.
    """

    value: Float[Array, ""]
    gradient: Float[Array, " k"]
    gauss_newton: Float[Array, "k k"]
    num_steps: Int[Array, ""]
    succeeded: Bool[Array, ""]


class _AugmentedField(eqx.Module):
    """d/dt [y, S (k, n), G (k, k)] of the closed loop, its sensitivities and the
    Gauss-Newton integral, flattened."""

    params: AbstractClosedLoop  # the field's arrays (None elsewhere)
    d_params: AbstractClosedLoop  # their tangents, each leaf with a leading axis of length k
    static: AbstractClosedLoop = eqx.field(static=True)
    sqrt_weights: Float[Array, " 3"]

    def __call__(self, t, state, args):
        del args
        n = self.static.layout.size
        k = jax.tree_util.tree_leaves(self.d_params)[0].shape[0]
        y, s = state[:n], state[n : n + k * n].reshape(k, n)

        def outputs(params, y):
            field = eqx.combine(params, self.static)
            controls = field.controls(t, y)
            residuals = field.residuals(t, y, controls)
            weighted = jnp.concatenate([w * r for w, r in zip(self.sqrt_weights, residuals)])
            return field(t, y, None), weighted

        def tangent(d_params, s_k):
            return jax.jvp(outputs, (self.params, y), (d_params, s_k))

        (f, _), (df, dr) = jax.vmap(tangent, out_axes=((None, None), 0))(self.d_params, s)
        return jnp.concatenate([f, df.ravel(), (dr @ dr.T).ravel()])


def sensitivities(
    gamma: Float[Array, " n_design"],
    scenario: Scenario,
    directions: Float[Array, "k n_design"] | None = None,
    *,
    throw: bool = True,
) -> Sensitivities:
    """J, dJ/dc and the Gauss-Newton matrix along design directions, from one solve.

    **Arguments:**

    - `gamma`: design `(n_design,)`, as for [`csid_jax.performance_index`][].
    - `scenario`: a [`csid_jax.Scenario`][].
    - `directions`: `(k, n_design)` tangent directions d gamma / dc; default the
        identity (the full gradient and the `(n_design, n_design)` matrix in gamma). An
        optimizer in scaled variables z passes d gamma / dz.
    - `throw`: as for `performance_index`; with `throw=False` a failed solve gives NaN.

    The ODE state grows from `n` to `n (1 + k) + k^2`, the steps stay those of J's solve.
    **Returns:** [`csid_jax.Sensitivities`][].
    """
    scenario = scenario.checked()
    scenario.design.check(gamma)
    gamma = jnp.asarray(gamma, dtype=jnp.float64)
    directions = (
        jnp.eye(gamma.shape[-1]) if directions is None else jnp.asarray(directions, jnp.float64)
    )
    if directions.ndim != 2 or directions.shape[1] != gamma.shape[-1]:
        raise ValueError(
            f"directions must have shape (k, {gamma.shape[-1]}), got {directions.shape}."
        )
    k = directions.shape[0]

    def field_arrays(g):
        # One build of the field (and its eigensolve): its arrays, and the rest as aux.
        return eqx.partition(closed_loop(g, scenario), eqx.is_inexact_array)

    params, linear, static = jax.linearize(field_arrays, gamma, has_aux=True)
    d_params = jax.vmap(linear)(directions)
    n = static.layout.size
    augmented = _AugmentedField(
        params=params,
        d_params=d_params,
        static=static,
        sqrt_weights=jnp.sqrt(jnp.stack([scenario.w_q, scenario.w_r, scenario.w_s])),
    )
    extra = k * n + k * k
    sol = solve(
        augmented,
        scenario,
        diffrax.SaveAt(t1=True),
        diffrax.RecursiveCheckpointAdjoint(checkpoints=1),  # never differentiated
        y0=jnp.concatenate([initial_state(scenario), jnp.zeros(extra)]),
        atol=jnp.concatenate([scenario.atol * state_scales(scenario), jnp.ones(extra)]),
        norm=lambda error: optx.rms_norm(error[:n]),  # the plain state's error only
    )
    final, succeeded = check_solution(sol.ys[-1], sol, throw)
    costs = static.layout.costs
    half_weights = 0.5 * jnp.stack([scenario.w_q, scenario.w_r, scenario.w_s])
    s_final = final[n : n + k * n].reshape(k, n)
    # The mass is a leaf of the field: its tangent is the same leaf of d_params.
    value = scenario.mass_weight * params.structural_mass() + half_weights @ final[costs]
    gradient = scenario.mass_weight * d_params.structural_mass() + s_final[:, costs] @ half_weights
    gauss_newton = final[n + k * n :].reshape(k, k)
    if not throw:
        nan_if_failed = jnp.where(succeeded, 1.0, jnp.nan)
        value, gradient, gauss_newton = (
            value * nan_if_failed,
            gradient * nan_if_failed,
            gauss_newton * nan_if_failed,
        )
    return Sensitivities(
        value=value,
        gradient=gradient,
        gauss_newton=0.5 * (gauss_newton + gauss_newton.T),
        num_steps=sol.stats["num_steps"],
        succeeded=succeeded,
    )
