"""The model protocol: what the pipeline (J, its derivatives, `simulate`, the slew check,
the optimizers, scenario files and robust design) asks of a model, and the registry that
finds a scenario's model.

A model is a scenario type (a subclass of [`csid_jax.Scenario`][]: its fields, units and
checks) and a [`csid_jax.Model`][] registered for it with
[`csid_jax.register_model`][]. The model provides:

- `closed_loop(gamma, scenario)`: the vector field of design `gamma` `(n_design,)`, an
  [`csid_jax.AbstractClosedLoop`][] (`(t, y, args) -> dy/dt`, its `layout`, `controls`,
  `residuals`, `structural_mass` and `fastest_mode`);
- `initial_state(scenario)`: the state `(layout.size,)` at t = 0;
- `state_scales(scenario)`: each state component's size (`atol * scales` is its
  absolute tolerance);
- `trajectory(field, ts, ys, sol, succeeded)`: what `simulate` returns;
- `slew_check(gamma, scenario)`: a [`csid_jax.SlewCheck`][] of where the rigid reference
  ends against the commanded attitude;
- `attitude_inertia(xi, scenario)`: the attitude's diagonal entry of the mass matrix
  (kg m^2, numpy; the stiffness bound on the hub gains, before any solve);
- `jump_times(scenario)`: the times (s) where the vector field jumps, which the step-size
  controller clips at (default: the bang-bang torque's switches, t_m / 2 and t_m).

The pipeline reaches a model only through the functions of this file, which look the
scenario's type up **exactly**: a subclass that registers nothing is refused with a
`TypeError`, never run as its parent's model.
"""

from __future__ import annotations

import abc
import dataclasses
from collections.abc import Callable
from typing import Any, NamedTuple

import equinox as eqx
from jaxtyping import Array, Float

from ._scenario._scenario import Scenario
from ._shared import torque_switch_times


class AbstractStateLayout(eqx.Module):
    """Where the pipeline finds its quantities in a model's flat ODE state."""

    @property
    @abc.abstractmethod
    def size(self) -> int:
        """Length of the state vector."""

    @property
    @abc.abstractmethod
    def costs(self) -> slice:
        """The three running integrals of J, `[Q, R, S]` (unweighted), last in the state."""


class StateGroup(NamedTuple):
    """Some of a spacecraft's own states that name a mode of its linearization.

    - `name`: "attitude", "orbit", "in-plane 1", ...
    - `states`: indices into the state vector (coordinates and their rates).
    - `flexible`: a beam mode's coordinate and rate.
    - `inertia`: the weight of these coordinates in an eigenvector, so that the parts
      compare as kinetic energies 1/2 inertia |rate|^2: kg for a translation, kg m^2 for
      a rotation, 1 for a mass-normalized modal coordinate: one number (or JAX scalar)
      for them all, or one per state.
    """

    name: str
    states: tuple[int, ...]
    flexible: bool
    inertia: Any = 1.0


class AbstractClosedLoop(eqx.Module):
    """The vector field `(t, y, args) -> dy/dt` of a design's closed loop: the spacecraft,
    its rigid reference and the integrand of J.

    J = a M + 1/2 sum_i w_i int |r_i|^2 dt: the field integrates the squared norms of its
    three `residuals` in the state's `layout.costs`; `structural_mass` is M.
    """

    layout: eqx.AbstractVar[AbstractStateLayout]

    @abc.abstractmethod
    def __call__(self, t, y, args) -> Float[Array, " state"]:
        """dy/dt at time t (s) and state y."""

    @abc.abstractmethod
    def controls(self, t, y) -> tuple:
        """The control inputs at (t, y) (for the planar model `(T, T_rb, F)`)."""

    @abc.abstractmethod
    def residuals(self, t, y, controls=None) -> tuple:
        """The three residual vectors of J's integrands, vibration, control and tracking,
        unweighted (`controls`, where given, are `self.controls(t, y)`)."""

    @abc.abstractmethod
    def structural_mass(self) -> Float[Array, ""]:
        """The mass the mass term a M charges, kg. A leaf of the field (or a linear map of
        its leaves): the sensitivities read it on the field's tangents too."""

    @abc.abstractmethod
    def fastest_mode(self) -> Float[Array, ""]:
        """The highest natural frequency the field keeps, rad/s (the stiffness diagnosis
        compares the feedback's rates with it)."""

    def state_groups(self) -> tuple[StateGroup, ...]:
        """The spacecraft's own states (not its rigid reference's nor J's integrals), in
        [`csid_jax.StateGroup`][]s: [`csid_jax.linearize`][] takes the Jacobian over
        these states and labels each mode by the group that dominates it. A model that
        does not define it gets everything but the linearization."""
        raise TypeError(
            f"{type(self).__name__} does not define state_groups(), which csid_jax.linearize needs: "
            "return the spacecraft's own states as csid_jax.StateGroup's (csid_jax/_model.py)."
        )

    def attitude_feedback(self, t, y) -> Float[Array, " axes"]:
        """The hub torque the attitude feedback adds at (t, y), N m, `(axes,)` (`()` for
        one axis): the loop whose margins [`csid_jax.Linearization.margins`][] breaks."""
        raise TypeError(
            f"{type(self).__name__} does not define attitude_feedback(t, y) and "
            "without_attitude_feedback(), which the loop margins need (csid_jax/_model.py)."
        )

    def without_attitude_feedback(self) -> AbstractClosedLoop:
        """The same closed loop with the attitude feedback taken out (its gains zero)."""
        raise TypeError(
            f"{type(self).__name__} does not define attitude_feedback(t, y) and "
            "without_attitude_feedback(), which the loop margins need (csid_jax/_model.py)."
        )


def _switches(scenario: Scenario) -> Float[Array, " jumps"]:
    return torque_switch_times(scenario.slew_time)


@dataclasses.dataclass(frozen=True)
class Model:
    """A model's functions (see this module's docstring for each one's contract) and
    `name`, the `model = "..."` of a scenario file."""

    name: str
    closed_loop: Callable[[Any, Scenario], AbstractClosedLoop]
    initial_state: Callable[[Scenario], Float[Array, " state"]]
    state_scales: Callable[[Scenario], Float[Array, " state"]]
    trajectory: Callable[..., eqx.Module]
    slew_check: Callable[[Any, Scenario], Any]
    attitude_inertia: Callable[[Any, Scenario], float]
    jump_times: Callable[[Scenario], Float[Array, " jumps"]] = _switches


_MODELS: dict[type, Model] = {}


def register_model(scenario_type: type, model: Model) -> None:
    """Serve scenarios of exactly `scenario_type` (a `cj.Scenario` subclass) with `model`.

    **Raises:** `TypeError` for a type that is no Scenario or a model that is no `Model`;
    `ValueError` if the type or the model's name is registered already.
    """
    if not (isinstance(scenario_type, type) and issubclass(scenario_type, Scenario)):
        raise TypeError(
            f"register_model: scenario_type must be a csid_jax.Scenario subclass, got {scenario_type!r}."
        )
    if not isinstance(model, Model):
        raise TypeError(
            f"register_model: model must be a csid_jax.Model, got {type(model).__name__}."
        )
    if scenario_type in _MODELS:
        raise ValueError(
            f"register_model: {scenario_type.__name__} has a model already ({_MODELS[scenario_type].name!r})."
        )
    if model.name in model_names():
        raise ValueError(f"register_model: a model named {model.name!r} is registered already.")
    _MODELS[scenario_type] = model


def model_of(scenario) -> Model:
    """The [`csid_jax.Model`][] registered for `type(scenario)` exactly.

    **Raises:** `TypeError` naming the type, and how to register a model, for a scenario
    whose type has none (a subclass of a registered type too).
    """
    model = _MODELS.get(type(scenario))
    if model is None:
        if not isinstance(scenario, Scenario):
            raise TypeError(f"expected a csid_jax.Scenario, got {type(scenario).__name__}.")
        raise TypeError(
            f"No model is registered for {type(scenario).__name__}: a Scenario subclass does not inherit its "
            "parent's model. Register one with csid_jax.register_model("
            f"{type(scenario).__name__}, csid_jax.Model(...)) (docs/extending.md)."
        )
    return model


def model_names() -> dict[str, type]:
    """`{name: scenario type}` of every registered model (scenario files' `model = ...`)."""
    return {model.name: scenario_type for scenario_type, model in _MODELS.items()}


# -- The dispatch points: the pipeline's only way to a model ------------------------------


def closed_loop(gamma: Float[Array, " n_design"], scenario: Scenario) -> AbstractClosedLoop:
    """The vector field of design `gamma` `(n_design,)` (the areas and gains of
    `scenario.design`) in `scenario`'s model: a [`csid_jax.ClosedLoop`][] for a planar
    Scenario, a [`csid_jax.SpatialClosedLoop`][] for a [`csid_jax.SpatialScenario`][].

    **Raises:** `TypeError` for a gamma of no real dtype (bool, complex, strings) or a
    scenario with no model, `ValueError` for a gamma of another shape or, where concrete,
    not finite."""
    model = model_of(scenario)
    scenario.design.check(gamma)  # every model's door: before anything is traced
    return model.closed_loop(gamma, scenario)


def initial_state(scenario: Scenario) -> Float[Array, " state"]:
    """The ODE state at t = 0 of `scenario`'s model (for the planar model see
    [`csid_jax.StateLayout`][]: circular orbit, or at rest in inertial space when
    `mu = 0`)."""
    return model_of(scenario).initial_state(scenario)


def state_scales(scenario: Scenario) -> Float[Array, " state"]:
    """The characteristic size of each state component of `scenario`'s model: lengths m,
    angles rad, rates per s; the cost integrals by 1/weight, so that `atol * scales` is
    each component's absolute tolerance (that of the costs in units of J)."""
    return model_of(scenario).state_scales(scenario)


def jump_times(scenario: Scenario) -> Float[Array, " jumps"]:
    """Where `scenario`'s vector field jumps (s): its solves clip their steps there."""
    return model_of(scenario).jump_times(scenario)


def trajectory(scenario: Scenario, field: AbstractClosedLoop, ts, ys, sol, succeeded) -> eqx.Module:
    """What `simulate` returns for the solved `field` of `scenario`'s model."""
    return model_of(scenario).trajectory(field, ts, ys, sol, succeeded)


def slew_check(gamma: Float[Array, " n_design"], scenario: Scenario):
    """Fly the rigid reference of design `gamma` `(n_design,)` through the slew and say
    where it ends against the command (each model has its own check; the planar one is
    `planar_slew_check`).

    **Returns:** a [`csid_jax.SlewCheck`][].
    """
    return model_of(scenario).slew_check(gamma, scenario)


def attitude_inertia(xi, scenario: Scenario) -> float:
    """The attitude's diagonal entry of the mass matrix for areas `xi`, kg m^2 (numpy, no
    compile): what bounds the hub feedback's fastest rate before any solve."""
    return model_of(scenario).attitude_inertia(xi, scenario)
