"""The closed loop linearized about a state of the manoeuvre: its Jacobian, eigenvalues,
damping ratios and natural frequencies, and which part of the spacecraft each mode moves."""

from __future__ import annotations

from typing import Literal

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Complex, Float, Int

from .._model import StateGroup, closed_loop, initial_state
from .._scenario._scenario import Scenario
from ._simulate import solve_design


class Linearization(eqx.Module):
    """The closed loop of one design linearized about one state: dx/dt = A x for a small
    departure x of the spacecraft's own states (the rigid reference, an input, held; J's
    integrals left out).

    - `t`: the time linearized at, s; `state` `(state,)`: the full state there.
    - `jacobian` A `(n, n)`: d(dy/dt)/dy over the spacecraft's states, in the state's
      units per s (`groups` say which states).
    - `eigenvalues` `(n,)`: A's eigenvalues, 1/s (complex).
    - `weights` `(n,)`: each state's inertia (its group's `inertia`), which weighs an
      eigenvector's parts when a mode is labelled.
    - `succeeded`: whether the solve up to `t` succeeded; where it did not, `state` and
      all that follows from it are not the manoeuvre's.
    - `groups` (static): the spacecraft's [`csid_jax.StateGroup`][]s.

    A state of the manoeuvre is not an equilibrium where the spacecraft still moves; A is
    then the loop's local behaviour there (frozen in time). Every array is differentiable in
    the design (`jax.grad` of a function of `eigenvalues`: JAX's eigenvalue derivative, on
    the CPU, for distinct eigenvalues).
    """

    t: Float[Array, ""]
    state: Float[Array, " state"]
    jacobian: Float[Array, "n n"]
    eigenvalues: Complex[Array, " n"]
    weights: Float[Array, " n"]
    succeeded: Bool[Array, ""]
    groups: tuple[StateGroup, ...] = eqx.field(static=True)

    @property
    def frequencies(self) -> Float[Array, " n"]:
        """Each eigenvalue's natural frequency |lambda|, rad/s."""
        return jnp.abs(self.eigenvalues)

    @property
    def damping_ratios(self) -> Float[Array, " n"]:
        """Each eigenvalue's damping ratio -Re(lambda) / |lambda| (below 0: a mode that
        grows; 0 for lambda = 0, a neutral mode)."""
        size = self.frequencies
        return jnp.where(size > 0, -self.eigenvalues.real / jnp.where(size > 0, size, 1.0), 0.0)

    def least_damped(self, above: float = 0.0) -> Int[Array, ""]:
        """The index of the least damped mode faster than `above` rad/s (into
        `eigenvalues`, `labels()`)."""
        return jnp.argmin(jnp.where(self.frequencies > above, self.damping_ratios, jnp.inf))

    def least_damping_ratio(self, above: float = 0.0) -> Float[Array, ""]:
        """The least damping ratio of the modes faster than `above` rad/s (differentiable:
        the `jax.grad` of an optimizer's damping floor)."""
        return jnp.min(jnp.where(self.frequencies > above, self.damping_ratios, jnp.inf))

    def labels(self) -> tuple[str, ...]:
        """Each eigenvalue's label: "rigid: <group>" or "flexible: <group>", the group
        with the most of the eigenvector's kinetic energy, sum(inertia |v_i|^2) over the
        group's states (a rate is lambda times its coordinate, so coordinates and rates
        weigh alike). A concrete linearization only."""
        a = np.asarray(self.jacobian)
        if not np.all(np.isfinite(a)):
            raise ValueError(
                f"the linearization at t = {float(self.t):g} s is not finite"
                + ("" if bool(self.succeeded) else ": the solve to that time failed")
                + "; it has no modes to label."
            )
        # Eigenvectors matched to `eigenvalues` by nearness (a conjugate pair's vectors
        # weigh the groups alike).
        values, vectors = np.linalg.eig(a)
        energy = np.asarray(self.weights)[:, None] * np.abs(vectors) ** 2
        index = {state: k for k, state in enumerate(_states(self.groups))}
        weights = np.stack(
            [np.sum(energy[[index[i] for i in g.states]], axis=0) for g in self.groups]
        )
        nearest = np.argmin(np.abs(np.asarray(self.eigenvalues)[:, None] - values[None]), axis=1)
        dominant = np.argmax(weights, axis=0)[nearest]
        return tuple(
            f"{'flexible' if self.groups[k].flexible else 'rigid'}: {self.groups[k].name}"
            for k in dominant
        )

    def summary(self, above: float = 0.0) -> str:
        """A table of the modes faster than `above` rad/s, one row per real eigenvalue or
        complex pair, the least damped first: label, damping ratio, natural frequency
        (rad/s and Hz), eigenvalue."""
        lam, zeta = np.asarray(self.eigenvalues), np.asarray(self.damping_ratios)
        state = "" if bool(self.succeeded) else " (the solve to this time FAILED)"
        if not np.all(np.isfinite(np.asarray(self.jacobian))):
            return (
                f"Closed loop linearized at t = {float(self.t):.6g} s{state}: not finite, no modes."
            )
        labels = self.labels()
        rows = [k for k in range(lam.size) if lam[k].imag >= 0 and abs(lam[k]) > above]
        rows.sort(key=lambda k: zeta[k])
        lines = [
            f"Closed loop linearized at t = {float(self.t):.6g} s{state}: "
            f"{lam.size} states, {len(rows)} modes above {above:g} rad/s",
            f"{'mode':<34} {'damping ratio':>13} {'rad/s':>11} {'Hz':>10}  eigenvalue (1/s)",
        ]
        for k in rows:
            w = abs(lam[k])
            lines.append(
                f"{labels[k]:<34} {zeta[k]:>13.4g} {w:>11.5g} {w / (2 * np.pi):>10.4g}  "
                f"{lam[k].real:.5g} {'+' if lam[k].imag >= 0 else '-'} {abs(lam[k].imag):.5g}j"
            )
        return "\n".join(lines)


def _states(groups: tuple[StateGroup, ...]) -> list[int]:
    """The groups' state indices, in order."""
    return sorted(i for g in groups for i in g.states)


def linearize(
    gamma: Float[Array, " n_design"],
    scenario: Scenario,
    at: Literal["end", "initial"] | float = "end",
    *,
    throw: bool = True,
) -> Linearization:
    """Linearize the closed loop of design `gamma` about a state of its manoeuvre.

    **Arguments:**

    - `gamma`: design `(n_design,)` (`scenario.design`): areas, then gains.
    - `scenario`: any registered model's scenario.
    - `at`: `"end"` (the state at the end of the slew, t = `slew_time`), `"initial"` (the
        initial state at t = 0, before the slew: an equilibrium where the scenario starts at
        rest), or a time in s within [0, t_final].
    - `throw`: raise if the solve up to `at` fails; with `throw=False` check
        `Linearization.succeeded`.

    **Returns:** a [`csid_jax.Linearization`][].
    """
    scenario = scenario.checked()
    gamma = jnp.asarray(gamma, dtype=jnp.float64)
    if isinstance(at, str):
        if at not in ("end", "initial"):
            raise ValueError(f"linearize: at must be 'end', 'initial' or a time in s, got {at!r}.")
        t = jnp.zeros(()) if at == "initial" else jnp.asarray(scenario.slew_time, jnp.float64)
    else:
        if isinstance(at, bool) or np.ndim(at) != 0:
            raise ValueError(f"linearize: at must be 'end', 'initial' or a time in s, got {at!r}.")
        t = jnp.asarray(at, dtype=jnp.float64)
        if not isinstance(t, jax.core.Tracer) and not isinstance(scenario.t_final, jax.core.Tracer):
            if not (0.0 <= float(t) <= float(scenario.t_final)):
                raise ValueError(
                    f"linearize: at = {float(t)!r} s lies outside [0, t_final = {float(scenario.t_final)!r} s]."
                )
    field = closed_loop(gamma, scenario)
    groups = field.state_groups()
    states = _states(groups)
    inertia = {i: g.inertia for g in groups for i in g.states}
    weights = jnp.stack([jnp.asarray(inertia[i], dtype=jnp.float64) for i in states])
    if isinstance(at, str) and at == "initial":
        y, succeeded = initial_state(scenario), jnp.asarray(True)
    else:
        _, _, ys, succeeded = solve_design(gamma, scenario, diffrax.SaveAt(ts=t[None]), throw=throw)
        y = ys[0]
    states = jnp.asarray(states)
    full = jax.jacfwd(lambda x: field(t, x, None))(y)
    jacobian = full[states][:, states]
    return Linearization(
        t=t,
        state=y,
        jacobian=jacobian,
        eigenvalues=jnp.linalg.eigvals(jacobian),
        weights=weights,
        succeeded=jnp.asarray(succeeded),
        groups=tuple(g._replace(inertia=None) for g in groups),
    )
