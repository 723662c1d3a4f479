"""What a [`csid_jax.Problem`][] minimizes: the protocol of an objective J(z) of the scaled
design z = [xi, log G] (the simulated J of a [`csid_jax.Scenario`][] is in
`csid_jax._performance._performance._objective`).

[`csid_jax.AbstractObjective`][] is the protocol: the layout of z, J and its derivatives,
the beam mass of areas, an identity for the run record, and the checks of a start and of
a final design. [`csid_jax.PerformanceObjective`][] implements it by simulating the
manoeuvre; any other implementation (a cheap model, a test problem with a known
minimum) serves the optimizers the same way.
"""

from __future__ import annotations

import abc
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .._scenario._design import DesignLayout


class EvaluationFailed(Exception):
    """A simulation failed or ran out of its step budget; `Problem` records the message as
    it is (any other exception as `Type: message`)."""


class AbstractObjective(abc.ABC):
    """J(z) over the scaled design z = [xi_1..xi_n, log G_1..log G_m] (`design` names
    the parts), and what [`csid_jax.minimize`][] records of a design.

    A failed evaluation may raise (any exception: its `Type: message` becomes the reason)
    or return a non-finite J: the [`csid_jax.Problem`][] turns either into a failed
    trial. `progress`, where set (`minimize(..., verbose=True)` sets it to `print` for the
    run), receives lines about long first calls (compilations).
    """

    progress: Callable[[str], None] | None = None

    @property
    @abc.abstractmethod
    def design(self) -> DesignLayout:
        """The layout of z: `n_sections` areas, then the log-gains."""

    @abc.abstractmethod
    def value(self, z):
        """J at `z`, a scalar (J-only: the line searches' trial designs)."""

    @abc.abstractmethod
    def value_and_grad(self, z) -> tuple:
        """`(J, dJ/dz)` at `z`, the gradient of shape `(design.size,)`."""

    @abc.abstractmethod
    def value_grad_hessian(self, z) -> tuple:
        """`(J, dJ/dz, H)` at `z`, H `(design.size, design.size)` the Gauss-Newton matrix
        of J (what [`csid_jax.ProjectedGaussNewton`][] uses as its metric)."""

    def value_grad_exact_hessian(self, z) -> tuple:
        """`(J, dJ/dz, d^2J/dz^2)` at `z` (what [`csid_jax.ProjectedNewton`][] uses). Not
        abstract: an objective without second derivatives raises `NotImplementedError`."""
        raise NotImplementedError(
            f"{type(self).__name__} offers no exact Hessian (value_grad_exact_hessian)."
        )

    @abc.abstractmethod
    def beam_mass(self, xi) -> float:
        """The beam mass M_B of areas `xi` `(n_sections,)`, kg (the record's `beam_mass`)."""

    @abc.abstractmethod
    def identity(self) -> dict:
        """What J is, as plain JSON: the entries of the run record's `problem` beside
        `n_sections` and `constraint`. A mapping entry is compared field by field when a
        record is resumed, a field present on one side only being skipped."""

    @abc.abstractmethod
    def start_failure(self, z) -> str | None:
        """Why the projected start `z` surely cannot be evaluated, or None; checked before
        the first evaluation."""

    @abc.abstractmethod
    def slew(self, gamma) -> dict | None:
        """The record's `slew` entry for the final design `gamma` (physical units):
        [`csid_jax.SlewCheck`][]`.to_dict()`, or None where J has no slew to check."""


def exact_hessian(value_and_aux, z):
    """`(f, df/dz, d^2f/dz^2, aux)` of `value_and_aux(z) -> (f, aux)`: the Hessian's
    columns as jvps of the gradient (forward over the discrete adjoint's reverse pass),
    f, its gradient and aux their primal."""
    value_and_grad = jax.value_and_grad(value_and_aux, has_aux=True)

    def column(direction):
        return jax.jvp(value_and_grad, (z,), (direction,))

    ((f, aux), g), (_, columns) = jax.vmap(column)(jnp.eye(z.shape[0], dtype=z.dtype))
    return f[0], g[0], columns.T, jax.tree_util.tree_map(lambda x: x[0], aux)


# (what, the static structure and shapes of its inputs) of every compiled call made in
# this process: a first call compiles, and an objective's `progress` is told so.
_COMPILED: set = set()


def first_call(progress: Callable[[str], None] | None, what: str, inputs, function, *args):
    """`function(*args)`, telling `progress` (if any) when this is the first call of
    `what` for the static structure and shapes of the pytree `inputs` in this process: it
    compiles (seconds for the planar model, minutes for the 3-D one)."""
    leaves, structure = jax.tree_util.tree_flatten(inputs)
    key = (what, structure, tuple(np.shape(leaf) for leaf in leaves))
    if key in _COMPILED:
        return function(*args)
    if progress is not None:
        progress(
            f"compiling {what} for this scenario (its first call in this process; minutes for a 3-D one) ..."
        )
    start = time.perf_counter()
    out = jax.block_until_ready(function(*args))
    _COMPILED.add(key)
    if progress is not None:
        progress(f"  compiled and evaluated {what} in {time.perf_counter() - start:.1f} s")
    return out


# The simulated J's objective for a Scenario (`csid_jax.PerformanceObjective` registers
# itself): `Problem(scenario, ...)` without the optimizers importing the simulation.
_SCENARIO_OBJECTIVE: list[Callable] = []


def register_scenario_objective(factory: Callable) -> None:
    """Make `factory(scenario, trial_step_factor=...)` the objective `Problem` builds for
    a Scenario."""
    _SCENARIO_OBJECTIVE[:] = [factory]


def scenario_objective(scenario, **settings) -> AbstractObjective:
    """The registered objective of `scenario` (the simulated J)."""
    return _SCENARIO_OBJECTIVE[0](scenario, **settings)
