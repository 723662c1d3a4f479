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

from .._model import AbstractClosedLoop, StateGroup, closed_loop, initial_state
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
    - `input_matrix` B `(n, axes)` and `feedback` K `(axes, n)`: where the model defines
      its attitude feedback (`AbstractClosedLoop.attitude_feedback`), the loop broken at
      the hub torque: A = A_open + B K, K the feedback torque's Jacobian (N m per state
      unit) and B the states' response to a hub torque, from the two Jacobians
      (B = (A - A_open) K^+, exact where K has full row rank). None otherwise.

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
    input_matrix: Float[Array, "n axes"] | None = None
    feedback: Float[Array, "axes n"] | None = None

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

    def _ratios_above(self, above: float) -> Float[Array, " n"]:
        """The damping ratios of the modes faster than `above` rad/s, inf for the others."""
        return jnp.where(self.frequencies > above, self.damping_ratios, jnp.inf)

    def least_damped(self, above: float = 0.0) -> Int[Array, ""]:
        """The index of the least damped mode faster than `above` rad/s (into
        `eigenvalues`, `labels()`)."""
        return jnp.argmin(self._ratios_above(above))

    def least_damping_ratio(self, above: float = 0.0) -> Float[Array, ""]:
        """The least damping ratio of the modes faster than `above` rad/s (differentiable:
        the `jax.grad` of an optimizer's damping floor)."""
        return jnp.min(self._ratios_above(above))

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

    def margins(self, frequencies: Float[Array, " grid"] | None = None) -> Margins:
        """The attitude loop's stability margins, broken at the hub torque, one axis at a
        time (the others closed): [`csid_jax.loop_margins`][] of (A, B, K) on the grid
        `frequencies` (rad/s; default 4000 points from 1e-5 to 1e4 rad/s). **Raises**
        if the model does not define its attitude feedback."""
        if self.input_matrix is None or self.feedback is None:
            raise TypeError(
                "this linearization has no attitude loop to break: its model does not define "
                "AbstractClosedLoop.attitude_feedback and without_attitude_feedback."
            )
        return loop_margins(self.jacobian, self.input_matrix, self.feedback, frequencies)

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
        if self.input_matrix is not None:
            m = self.margins()
            for axis in range(np.asarray(m.phase_margin).size):
                lines.append(
                    f"attitude loop, axis {axis + 1}: phase margin "
                    f"{np.ravel(m.phase_margin)[axis]:.4g} deg (at "
                    f"{np.ravel(m.gain_crossover)[axis]:.4g} rad/s), gain margin "
                    f"{_decibels(np.ravel(m.gain_margin)[axis])}"
                    + (
                        f" (at {np.ravel(m.phase_crossover)[axis]:.4g} rad/s)"
                        if np.isfinite(np.ravel(m.gain_margin)[axis])
                        else ""
                    )
                    + f", lower gain margin {_decibels(np.ravel(m.lower_gain_margin)[axis])}"
                )
        return "\n".join(lines)


class Margins(eqx.Module):
    """A loop's stability margins, one entry per axis broken (`(axes,)`).

    - `gain_margin`: the factor by which the loop gain may grow before the loop becomes
      unstable: the least 1 / |L| above 1 at the phase crossovers (arg L = -180 deg);
      inf where there is none. (A factor, not dB.)
    - `phase_crossover`: that crossover's frequency, rad/s (nan where there is none).
    - `lower_gain_margin`: the factor to which the gain may shrink: the largest 1 / |L|
      below 1 at the phase crossovers; 0 where there is none. (A loop made unstable by
      too much gain, L = k / (s + 1)^3 with k > 8, has only this one, 8 / k, and a
      negative phase margin.)
    - `phase_margin`: the least phase change, lag or lead, that puts L on -1 at a gain
      crossover (|L| = 1): the least |180 deg + arg L| over the crossovers, arg L taken
      in (-180, 180], deg; inf where |L| never crosses 1. Negative (where finite) where
      the closed loop is unstable (an eigenvalue of real part above 1e-6 of the largest |eigenvalue|),
      as the nominal loop then has no margin to lose. (A crossover beside a flexible
      mode where arg L is +5 deg is 175 deg from -1, not -175 deg.)
    - `gain_crossover`: that crossover's frequency, rad/s (nan where there is none).

    Each is differentiable in the loop's matrices: a crossover is found on the grid,
    refined by bisection, then placed by one Newton step whose derivative is the implicit
    function theorem's.
    """

    gain_margin: Float[Array, " axes"]
    phase_crossover: Float[Array, " axes"]
    lower_gain_margin: Float[Array, " axes"]
    phase_margin: Float[Array, " axes"]
    gain_crossover: Float[Array, " axes"]


def _decibels(factor: float) -> str:
    """A gain factor and its dB; "inf" and "none" (0) for the missing ones."""
    if not np.isfinite(factor) or factor == 0:
        return "none" if factor == 0 else "inf"
    return f"{float(factor):.4g} ({20 * np.log10(factor):.3g} dB)"


def _crossings(h, u, bisections: int = 40):
    """Roots of the real function `h(u)` in each grid interval [u_k, u_k+1] where it
    changes sign: `(u*, valid)` `(grid - 1,)`, bisected `bisections` times without a
    derivative, then one Newton step u* - h(u*) / h'(u*) at the stopped-gradient root,
    whose derivative is the implicit one (d u* = -dh / h')."""
    values = jax.vmap(h)(u)
    lo, hi = u[:-1], u[1:]
    h_lo = values[:-1]
    valid = jnp.sign(values[:-1]) * jnp.sign(values[1:]) < 0

    def bisect(_, bounds):
        lo, hi, h_lo = bounds
        mid = 0.5 * (lo + hi)
        h_mid = jax.vmap(h)(mid)
        left = jnp.sign(h_mid) * jnp.sign(h_lo) <= 0
        return jnp.where(left, lo, mid), jnp.where(left, mid, hi), jnp.where(left, h_lo, h_mid)

    lo, hi, _ = jax.lax.fori_loop(0, bisections, bisect, (lo, hi, h_lo))
    root = jax.lax.stop_gradient(0.5 * (lo + hi))
    value, slope = jax.vmap(jax.jvp, in_axes=(None, 0, 0))(h, (root,), (jnp.ones_like(root),))
    safe = jnp.where(valid & (slope != 0), slope, 1.0)
    return root - jnp.where(valid, value / safe, 0.0), valid


def loop_margins(
    a_closed: Float[Array, "n n"],
    b: Float[Array, "n axes"],
    k: Float[Array, "axes n"],
    frequencies: Float[Array, " grid"] | None = None,
) -> Margins:
    """Gain and phase margins of the loop x' = A_open x + B u, u = K x, closed as
    A = A_open + B K (`a_closed`), broken at the input one axis at a time with the other
    axes closed: L_i(s) = -K_i (s I - A + B_i K_i)^-1 B_i, the loop transfer of the
    negative-feedback convention (L = k G for u = -k y). On the grid `frequencies`
    (rad/s, increasing; default 4000 points from 1e-5 to 1e4 rad/s), each crossover is
    bracketed, bisected and placed by one implicit Newton step (`Margins`)."""
    if frequencies is None:
        frequencies = jnp.logspace(-5.0, 4.0, 4000)
    u_grid = jnp.log(jnp.asarray(frequencies, dtype=jnp.float64))
    n = a_closed.shape[0]
    # The nominal closed loop's stability sets the phase margin's sign (no derivative).
    poles = jnp.linalg.eigvals(jax.lax.stop_gradient(a_closed))
    unstable = jnp.max(poles.real) > 1e-6 * jnp.max(jnp.abs(poles))

    def axis_margins(b_i, k_i):
        a_i = a_closed - jnp.outer(b_i, k_i)

        def loop(u):
            s = 1j * jnp.exp(u)
            return -k_i @ jnp.linalg.solve(s * jnp.eye(n) - a_i, b_i.astype(jnp.complex128))

        def log_gain(u):
            return jnp.log(jnp.abs(loop(u)))

        def imaginary(u):  # Im L / |L|: zero where L is real
            value = loop(u)
            return value.imag / jnp.abs(value)

        u_gain, gain_valid = _crossings(log_gain, u_grid)
        phase = jnp.degrees(jnp.angle(jax.vmap(loop)(u_gain)))  # (-180, 180]
        to_minus_one = jnp.abs(jnp.where(phase > 0.0, phase - 180.0, 180.0 + phase))
        margin = jnp.where(gain_valid, to_minus_one, jnp.inf)
        best = jnp.argmin(margin)

        u_phase, phase_valid = _crossings(imaginary, u_grid)
        at_phase = jax.vmap(loop)(u_phase)
        crossing = phase_valid & (at_phase.real < 0)
        factor = 1.0 / jnp.where(crossing, jnp.abs(at_phase), 1.0)
        # Upward: the least factor above 1 (the gain may grow by it); downward: the
        # largest below 1 (it may shrink to it).
        upward = jnp.where(crossing & (factor > 1.0), factor, jnp.inf)
        downward = jnp.where(crossing & (factor < 1.0), factor, 0.0)
        least, most = jnp.argmin(upward), jnp.argmax(downward)
        return Margins(
            gain_margin=upward[least],
            phase_crossover=jnp.where(
                jnp.isfinite(upward[least]), jnp.exp(u_phase[least]), jnp.nan
            ),
            lower_gain_margin=downward[most],
            phase_margin=jnp.where(unstable & (margin[best] < jnp.inf), -1.0, 1.0) * margin[best],
            gain_crossover=jnp.where(gain_valid[best], jnp.exp(u_gain[best]), jnp.nan),
        )

    return jax.vmap(axis_margins, in_axes=(1, 0))(b, k)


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
    inertia = {
        i: jnp.broadcast_to(jnp.asarray(g.inertia, dtype=jnp.float64), (len(g.states),))[j]
        for g in groups
        for j, i in enumerate(g.states)
    }
    weights = jnp.stack([inertia[i] for i in states])
    if isinstance(at, str) and at == "initial":
        y, succeeded = initial_state(scenario), jnp.asarray(True)
    else:
        _, _, ys, succeeded = solve_design(gamma, scenario, diffrax.SaveAt(ts=t[None]), throw=throw)
        y = ys[0]
    states = jnp.asarray(states)
    jacobian = jax.jacfwd(lambda x: field(t, x, None))(y)[states][:, states]
    input_matrix = feedback = None
    # Only a model that defines its attitude feedback has a loop to break.
    if type(field).without_attitude_feedback is not AbstractClosedLoop.without_attitude_feedback:
        open_field = field.without_attitude_feedback()
        open_jacobian = jax.jacfwd(lambda x: open_field(t, x, None))(y)[states][:, states]
        feedback = jax.jacfwd(lambda x: jnp.atleast_1d(field.attitude_feedback(t, x)))(y)
        feedback = feedback[:, states]
        input_matrix = (jacobian - open_jacobian) @ jnp.linalg.pinv(feedback)
    return Linearization(
        t=t,
        state=y,
        jacobian=jacobian,
        eigenvalues=jnp.linalg.eigvals(jacobian),
        weights=weights,
        succeeded=jnp.asarray(succeeded),
        groups=tuple(g._replace(inertia=None) for g in groups),
        input_matrix=input_matrix,
        feedback=feedback,
    )
