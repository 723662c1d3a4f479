"""The scenario: every physical parameter, initial condition, weight and solver setting."""

from __future__ import annotations

import inspect
import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import Literal, NamedTuple

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._saturation import DEFAULT_SATURATION_WIDTH
from ._design import POSITION_NAMES, DesignLayout

# Weights calibrated by `csid_jax.calibrate_weights(Scenario())` so that each integral
# term of J equals 111.73 / 3 at the uniform initial design (docs/model.md). They are
# frozen here; `tests/test_performance.py` re-runs the calibration and checks them.
CALIBRATED_W_Q = 831.6683975732645
CALIBRATED_W_R = 51.016800083609134
CALIBRATED_W_S = 2721.254453883733

EARTH_RADIUS = 6_378_137.0
"""The Earth's equatorial radius (WGS 84), m: [`csid_jax.Scenario.at_altitude`][] and
`Scenario.altitude` measure the orbit from it. The nominal orbit radius, 6 778 137 m, is a
400 km orbit."""

FIELD_UNITS: Mapping[str, str] = MappingProxyType(
    {
        "mu": "m^3/s^2",
        "orbit_radius": "m",
        "hub_mass": "kg",
        "hub_inertia": "kg m^2",
        "hub_radius": "m",
        "beam_length": "m",
        "area_ref": "m^2",
        "density": "kg/m^3",
        "youngs_modulus": "Pa",
        "inertia_ref": "m^4",
        "theta0": "rad",
        "theta_rate0": "rad/s",
        "eta0": "m kg^(1/2)",
        "eta_rate0": "m kg^(1/2)/s",
        "slew_angle": "rad",
        "slew_time": "s",
        "t_final": "s",
        "mass_weight": "1/kg",
        "hub_inertia_1": "kg m^2",
        "hub_inertia_2": "kg m^2",
        "roll0": "rad",
        "pitch0": "rad",
        "roll_rate0": "rad/s",
        "pitch_rate0": "rad/s",
        "eta0_out": "m kg^(1/2)",
        "eta_rate0_out": "m kg^(1/2)/s",
        "torque_limit": "N m",
        "force_limit": "N",
        "actuator_position": "m",
        "sensor_position": "m",
    }
)
"""The SI unit of each dimensional float field of [`csid_jax.Scenario`][] and
[`csid_jax.SpatialScenario`][], by name (read-only). Not listed: J's weights and the
tolerances (their units follow the terms and states they weight), ratios, and fields that
are not floats. The uncertainty summaries and the sweep's report print these."""

SOLVERS: Mapping[str, type[diffrax.AbstractSolver]] = MappingProxyType(
    {"dopri8": diffrax.Dopri8, "tsit5": diffrax.Tsit5, "dopri5": diffrax.Dopri5}
)
"""The explicit Runge-Kutta methods `Scenario.solver` may name: name -> diffrax solver class."""

# Every float of a Scenario, declared once: name -> (default, rule). "modes" fields are
# arrays of shape (n_modes,), default zeros; every other float is a scalar.
_FLOATS: dict[str, tuple[object, str]] = {
    "mu": (3.986004418e14, "non-negative"),
    "orbit_radius": (6_778_137.0, "positive"),
    "hub_mass": (120.0, "positive"),
    "hub_inertia": (130.0, "positive"),
    "hub_radius": (1.0, "non-negative"),
    "beam_length": (20.0, "positive"),
    "area_ref": (7.143e-5, "positive"),
    "density": (2800.0, "positive"),
    "youngs_modulus": (70e9, "positive"),
    "inertia_ref": (1.4286e-8, "positive"),
    "theta0": (math.pi / 4, "finite"),
    "theta_rate0": (0.0, "finite"),
    "eta0": (None, "modes"),
    "eta_rate0": (None, "modes"),
    "slew_angle": (-math.pi / 4, "finite"),
    "slew_time": (60.0, "positive"),
    "t_final": (180.0, "positive"),
    "mass_weight": (0.0, "non-negative"),
    "w_q": (CALIBRATED_W_Q, "non-negative"),
    "w_r": (CALIBRATED_W_R, "non-negative"),
    "w_s": (CALIBRATED_W_S, "non-negative"),
    "rtol": (1e-8, "positive"),
    "atol": (1e-8, "positive"),
    "torque_limit": (None, "limit"),
    "force_limit": (None, "limit"),
    "saturation_width": (DEFAULT_SATURATION_WIDTH, "non-negative"),
    "actuator_position": (None, "position"),
    "sensor_position": (None, "position"),
}
# The static (structural) fields: name -> (default, allowed values or minimum int).
_STATICS: dict[str, tuple[object, object]] = {
    "n_sections": (10, 1),
    "elements_per_section": (2, 1),
    "n_modes": (3, 1),
    "quadrature_points": (4, 2),
    "geometric_stiffening": (True, (True, False)),
    "control_cost": ("feedback", ("feedback", "total")),
    "max_steps": (100_000, 1),
    "solver": ("dopri8", tuple(SOLVERS)),
    "gravity": ("expanded", ("expanded", "exact")),
    "reference": ("nominal", ("nominal", "design")),
    "design_positions": ("none", tuple(POSITION_NAMES)),
}


def _is_concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


class Scenario(eqx.Module):
    """Everything that defines one simulation and its performance index.

    SI units throughout, angles in radians. Every float is a traced array (a pytree
    leaf), so changing a value never recompiles and `jax.grad` can differentiate with
    respect to any of them. Only structural integers and option strings are static.

    **Orbit and hub:**

    - `mu`: gravitational parameter of the Earth, m^3/s^2. `mu=0` means orbital dynamics
        unmodeled: no gravity and the hub starts at rest in inertial space.
    - `orbit_radius`: initial radius R0 of the hub centre A*, m, from the Earth's centre
        (`orbit_radius = EARTH_RADIUS + altitude`; [`csid_jax.Scenario.at_altitude`][]
        builds a scenario from the altitude). The initial orbital rate is circular,
        dPhi0 = sqrt(mu / R0^3) rad/s; dR0 = 0, Phi0 = 0.
    - `hub_mass`: M_A, kg. `hub_inertia`: J3 about a3 through A*, kg m^2.
    - `hub_radius`: r_h, distance from A* to the beam root along a1, m.

    **Beam:**

    - `beam_length`: L, m. `area_ref`: A0, m^2. `density`: rho, kg/m^3.
    - `youngs_modulus`: E, Pa. `inertia_ref`: I0, m^4 (EI_i = E I0 xi_i).

    **Initial state and manoeuvre:**

    - `theta0`, `theta_rate0`: Theta(0), rad, and dTheta/dt(0), rad/s. Theta is the
        angle from the local vertical e_r (radially outward) to the beam axis a1,
        positive counter-clockwise about the orbit normal a3, i.e. toward the orbital
        motion; dTheta/dt is relative to the rotating local vertical (0: turning with it).
    - `eta0`, `eta_rate0`: modal amplitudes and rates at t=0, shape `(n_modes,)`,
        m kg^(1/2) and m kg^(1/2)/s (mass-normalised modes).
    - `slew_angle`: dTheta of the reference slew, rad (0: no reference torque): the rigid
        reference ends near `theta0 + slew_angle` (the paper: pi/4 to 0, slew_angle =
        -pi/4), up to the gravity-gradient drift after the slew and, for a design whose
        inertia differs from the uniform one, the changed slew of the fixed torque.
        `Scenario` takes any finite `slew_angle` and `theta0` (a slew of more than a
        turn is physics), but a scenario file refuses them beyond +-2 pi as degrees
        written as radians; there, `slew_angle_deg` and `theta0_deg` give degrees.
    - `slew_time`: t_m, s. `t_final`: t_f, s.
    - `reference` (static): the amplitude of the bang-bang reference torque, T* = 4
        slew_angle I* / t_m^2. `"nominal"` (default, the paper's): I* of the nominal
        uniform rigid spacecraft, the same torque for every design, so a design with
        another inertia is slewed more or less than commanded and J does not charge it
        (see [`csid_jax.slew_check`][]). `"design"`: I* of the design's own rigid
        spacecraft, differentiable in xi, so the reference performs the commanded slew
        for every design and a heavier design pays for the torque that turns it.

    **Performance index:**

    - `mass_weight`: a, per kg. `w_q`, `w_r`, `w_s`: weights of the integral terms.
    - `control_cost`: `"feedback"` (R term on T - T_rb, the default) or `"total"`
        (paper-literal: R term on the total torque T).

    **Actuators** (default: ideal, every result as without these fields):

    - `torque_limit`: the hub torque's limit, N m (`None`: none). The 3-D models take one
        per hub axis, shape `(3,)`, or one number for all three.
    - `force_limit`: the tip force's limit, N, on each of its components (`None`: none).
    - `saturation_width`: w in [0, 1), the smooth saturation's half band as a fraction of
        the limit ([`csid_jax.saturate`][]): a command below (1 - w) limit is applied
        exactly, one above (1 + w) limit is applied at the limit, the blend between is
        continuously differentiable and at most w limit / 4 from the hard clip. 0: the
        hard clip.

    J's control term, the dynamics and `simulate`'s `torque` and `force` are the applied
    values; `simulate` also returns the commanded ones. [`csid_jax.slew_check`][] warns
    when the reference torque itself exceeds the limit.

    - `actuator_position`, `sensor_position`: where the force actuator acts and where the
        deflection sensor reads, m from the beam root, in (0, `beam_length`] (`None`: the
        tip, the paper's). Between the nodes the finite elements' Hermite interpolation
        places them ([`csid_jax.beam_point`][]), so J is differentiable in both. J's
        control term keeps its weight l = r_h + L on F. The planar model only: the 3-D
        models refuse them.
    - `design_positions` (static): `"none"` (default), `"actuator"`, `"sensor"` or
        `"both"`: which of the two positions are design variables. They join gamma after
        the gains as fractions s = x / L of the beam length, in [1 / n_elements, 1] (from
        the first node off the clamped root to the tip); gamma's value then replaces the
        field's, which gives the start ([`csid_jax.starting_point`][]).

    **Solver:**

    - `rtol`, `atol`: tolerances of the adaptive step-size controller. `atol` is scaled
        per state component by its characteristic size (see `state_scales`).
    - `max_steps`: step limit of one solve.
    - `solver`: explicit Runge-Kutta method ([`csid_jax.SOLVERS`][]), `"dopri8"`
        (default: the smooth, mildly oscillatory dynamics at tight tolerance take far
        fewer steps than with Tsit5), `"tsit5"` or `"dopri5"`.

    **Structure (static):** `n_sections` (design sections), `elements_per_section` (finite
    elements in each section),
    `n_modes` (modes kept), `quadrature_points` (Gauss points per element along the
    beam), `geometric_stiffening` (keep the foreshortening term; `False` gives the
    classic linear model that is wrong for rotating beams), `gravity` (`"expanded"`,
    default: the tidal force on the beam expanded to second order in |rho|/R about the hub
    centre, from the modal integrals; `"exact"`: the exact inverse-square field summed
    over the beam's mass points, the reference path).
    """

    mu: Float[Array, ""]
    orbit_radius: Float[Array, ""]
    hub_mass: Float[Array, ""]
    hub_inertia: Float[Array, ""]
    hub_radius: Float[Array, ""]
    beam_length: Float[Array, ""]
    area_ref: Float[Array, ""]
    density: Float[Array, ""]
    youngs_modulus: Float[Array, ""]
    inertia_ref: Float[Array, ""]
    theta0: Float[Array, ""]
    theta_rate0: Float[Array, ""]
    eta0: Float[Array, " modes"]
    eta_rate0: Float[Array, " modes"]
    slew_angle: Float[Array, ""]
    slew_time: Float[Array, ""]
    t_final: Float[Array, ""]
    mass_weight: Float[Array, ""]
    w_q: Float[Array, ""]
    w_r: Float[Array, ""]
    w_s: Float[Array, ""]
    rtol: Float[Array, ""]
    atol: Float[Array, ""]
    torque_limit: Float[Array, "*axes"] | None
    force_limit: Float[Array, ""] | None
    saturation_width: Float[Array, ""]
    actuator_position: Float[Array, ""] | None
    sensor_position: Float[Array, ""] | None
    n_sections: int = eqx.field(static=True)
    elements_per_section: int = eqx.field(static=True)
    n_modes: int = eqx.field(static=True)
    quadrature_points: int = eqx.field(static=True)
    geometric_stiffening: bool = eqx.field(static=True)
    control_cost: Literal["feedback", "total"] = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    solver: Literal["dopri8", "tsit5", "dopri5"] = eqx.field(static=True)
    gravity: Literal["expanded", "exact"] = eqx.field(static=True)
    reference: Literal["nominal", "design"] = eqx.field(static=True)
    design_positions: Literal["none", "actuator", "sensor", "both"] = eqx.field(static=True)

    def __init__(self, **values):
        unknown = sorted(set(values) - set(_FLOATS) - set(_STATICS))
        if unknown:
            raise TypeError(
                f"Scenario got unknown fields {unknown}; its fields are {sorted({**_FLOATS, **_STATICS})}."
            )
        for name, (default, allowed) in _STATICS.items():
            value = values.get(name, default)
            if isinstance(allowed, int):
                if isinstance(value, np.integer):  # np.int64 from numpy code is an int
                    value = int(value)
                if not isinstance(value, int) or isinstance(value, bool) or value < allowed:
                    raise ValueError(f"Scenario.{name} must be an int >= {allowed}, got {value!r}.")
            elif value not in allowed or type(value) is not type(default):
                raise ValueError(f"Scenario.{name} must be one of {allowed}, got {value!r}.")
            setattr(self, name, value)
        dofs = 2 * self.n_sections * self.elements_per_section
        if self.n_modes > dofs:
            raise ValueError(
                f"Scenario.n_modes={self.n_modes} exceeds the {dofs} free degrees of freedom of the beam mesh."
            )
        for name, (default, rule) in _FLOATS.items():
            value = values.get(name, default)
            setattr(
                self, name, np.zeros(self.n_modes) if value is None and rule == "modes" else value
            )
        for name, value in self._checked_values().items():
            setattr(self, name, value)

    __init__.__signature__ = inspect.Signature(
        [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
        + [
            inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default)
            for name, (default, _) in {**_FLOATS, **_STATICS}.items()
        ]
    )

    def limit_shape(self, name: str) -> tuple[int, ...]:
        """The shape of the actuator limit `name` (`torque_limit`, `force_limit`): `()`
        here, one hub axis; the 3-D models' torque limit is `(3,)`."""
        del name
        return ()

    def _checked_values(self) -> dict:
        values = {}
        for name, (_, rule) in _FLOATS.items():
            value = getattr(self, name)
            if rule == "position":
                if value is not None:
                    values[name] = _check_position(name, value, values["beam_length"])
                continue
            if rule == "limit":
                if value is not None:
                    shape = self.limit_shape(name)
                    if np.ndim(value) == 0 and shape:  # one number for every axis
                        value = jnp.broadcast_to(jnp.asarray(value, dtype=jnp.float64), shape)
                    values[name] = _check_field(name, value, shape, "positive")
                continue
            values[name] = _check_field(
                name, value, (self.n_modes,) if rule == "modes" else (), rule
            )
        mu, radius = values["mu"], values["orbit_radius"]
        if _is_concrete(mu) and _is_concrete(radius) and float(mu) == _FLOATS["mu"][0]:
            if not float(radius) > EARTH_RADIUS:  # the Earth's mu: the orbit must clear it
                raise ValueError(
                    f"Scenario.orbit_radius = {float(radius):g} m is inside the Earth (EARTH_RADIUS = "
                    f"{EARTH_RADIUS:g} m): it is measured from the Earth's centre (Scenario.at_altitude takes the "
                    "altitude); for another central body set its mu too."
                )
        t_final, slew_time = values["t_final"], values["slew_time"]
        if _is_concrete(t_final) and _is_concrete(slew_time):
            if float(t_final) < float(slew_time):
                raise ValueError(
                    f"Scenario.t_final = {float(t_final):g} s must be at least slew_time = "
                    f"{float(slew_time):g} s (the reference slew must finish)."
                )
        else:
            message = "Scenario.t_final must be at least Scenario.slew_time."
            values["t_final"] = eqx.error_if(t_final, t_final < slew_time, message)
        return values

    def checked(self) -> Scenario:
        """This scenario with every value checked again, where it is used.

        `eqx.tree_at` builds a Scenario without `__init__`, so a negative density set that
        way would otherwise only surface as a failed solve. Concrete values raise
        `ValueError` at once; traced ones (under `jit`) raise at run time, naming the field.
        """
        values = self._checked_values()
        names = tuple(values)
        return eqx.tree_at(
            lambda s: tuple(getattr(s, n) for n in names), self, tuple(values[n] for n in names)
        )

    @classmethod
    def at_altitude(cls, altitude: float, **values) -> Scenario:
        """A scenario in a circular orbit `altitude` m above the Earth's equatorial radius
        ([`csid_jax.EARTH_RADIUS`][], 6 378 137 m): `orbit_radius = EARTH_RADIUS +
        altitude`. `values` are the other Scenario fields. `Scenario.at_altitude(400e3)`
        is the nominal orbit.

        The altitude must be positive: a circular orbit at or below the Earth's surface is
        meaningless. Only with `mu=0` (no orbit, no gravity) may it be any value above
        `-EARTH_RADIUS` (then it only places the hub)."""
        if "orbit_radius" in values:
            raise TypeError(
                "Scenario.at_altitude sets orbit_radius from the altitude; give one or the other."
            )
        if _is_concrete(altitude):
            mu = values.get("mu", _FLOATS["mu"][0])
            no_orbit = _is_concrete(mu) and np.ndim(mu) == 0 and float(mu) == 0.0
            if no_orbit and not float(altitude) > -EARTH_RADIUS:
                raise ValueError(
                    f"Scenario.at_altitude: altitude must be > -EARTH_RADIUS, got {altitude!r} m."
                )
            if not no_orbit and not float(altitude) > 0:
                raise ValueError(
                    f"Scenario.at_altitude: altitude must be > 0 m above EARTH_RADIUS (a circular orbit "
                    f"inside the Earth is meaningless), got {altitude!r} m. Give it in m (400 km is 400e3)."
                )
        return cls(orbit_radius=EARTH_RADIUS + altitude, **values)

    @property
    def altitude(self) -> Float[Array, ""]:
        """`orbit_radius - EARTH_RADIUS`, m: the initial height above the equatorial radius."""
        return self.orbit_radius - EARTH_RADIUS

    @property
    def n_elements(self) -> int:
        """Number of beam finite elements."""
        return self.n_sections * self.elements_per_section

    @classmethod
    def field_rules(cls) -> tuple[dict, dict]:
        """`(floats, statics)` of this class: each float field's default and rule
        ("positive", ...), each static field's default and allowed values (an int: the
        least count). Scenario files and uncertainty read a model's fields from it."""
        return _FLOATS, _STATICS

    @property
    def design(self) -> DesignLayout:
        """The layout of this scenario's design vector gamma: `n_sections` areas, the four
        gains G1..G4, then the `design_positions` (s = x / L), if any."""
        return DesignLayout(
            self.n_sections,
            position_names=POSITION_NAMES[self.design_positions],
            position_lower=1.0 / self.n_elements,
        )

    def starting_positions(self) -> Float[Array, " n_positions"]:
        """The design positions' start s = x / L `(design.n_positions,)`: each field's
        (`actuator_position`, `sensor_position`) over `beam_length`, 1 (the tip) where it is
        None, within the layout's box."""
        fields = {"s_actuator": self.actuator_position, "s_sensor": self.sensor_position}
        layout = self.design
        start = [
            1.0 if fields[n] is None else jnp.asarray(fields[n]) / self.beam_length
            for n in layout.position_names
        ]
        return jnp.clip(jnp.asarray(start, dtype=jnp.float64), layout.position_lower, 1.0)

    @property
    def n_design(self) -> int:
        """Length of the design vector gamma (`design.size`)."""
        return self.design.size

    @property
    def flexural_rigidity_ref(self) -> Float[Array, ""]:
        """E I0, N m^2."""
        return self.youngs_modulus * self.inertia_ref

    @property
    def mass_per_length_ref(self) -> Float[Array, ""]:
        """rho A0, kg/m."""
        return self.density * self.area_ref

    @property
    def lever_arm(self) -> Float[Array, ""]:
        """l = r_h + L, m: weights the tip force in the control-energy term."""
        return self.hub_radius + self.beam_length


# Exclusive upper bounds beyond a field's rule: a relative tolerance of 1 accepts 100 %
# errors, and the step-size controller then stalls; a saturation band of the whole limit
# would start at zero command.
_BELOW = {"rtol": 1.0, "saturation_width": 1.0}


def _check_field(name: str, value, shape: tuple[int, ...], rule: str) -> Float[Array, ...]:
    array = jnp.asarray(value, dtype=jnp.float64)
    if array.shape != shape:
        raise ValueError(f"Scenario.{name} must have shape {shape}, got {array.shape}.")
    if _is_concrete(array):
        concrete = np.asarray(array)
        if not np.all(np.isfinite(concrete)):
            raise ValueError(f"Scenario.{name} must be finite, got {concrete}.")
        if rule == "positive" and not np.all(concrete > 0):
            raise ValueError(f"Scenario.{name} must be positive, got {concrete}.")
        if rule == "non-negative" and not np.all(concrete >= 0):
            raise ValueError(f"Scenario.{name} must be non-negative, got {concrete}.")
        if name in _BELOW and not np.all(concrete < _BELOW[name]):
            raise ValueError(f"Scenario.{name} must be below {_BELOW[name]:g}, got {concrete}.")
        return array
    bad = ~jnp.all(jnp.isfinite(array))
    if rule == "positive":
        bad = bad | ~jnp.all(array > 0)
    elif rule == "non-negative":
        bad = bad | ~jnp.all(array >= 0)
    if name in _BELOW:
        bad = bad | ~jnp.all(array < _BELOW[name])
    return eqx.error_if(array, bad, f"Scenario.{name} is invalid (NaN or out of range).")


def _check_position(name: str, value, beam_length) -> Float[Array, ""]:
    """A distance along the beam in (0, beam_length], m."""
    x = _check_field(name, value, (), "positive")
    if _is_concrete(x) and _is_concrete(beam_length):
        if not float(x) <= float(beam_length):
            raise ValueError(
                f"Scenario.{name} = {float(x):g} m lies beyond the beam's tip (beam_length = "
                f"{float(beam_length):g} m): it is measured from the beam's root."
            )
        return x
    return eqx.error_if(x, x > beam_length, f"Scenario.{name} lies beyond the beam's tip.")


# The paper's Table 2: the initial area ratios of its ten sections (root first) and gains.
_PAPER_AREAS = {
    "uniform": (1.00,) * 10,
    "tailored": (1.15, 1.25, 1.25, 1.15, 1.00, 1.00, 1.00, 0.95, 0.78, 0.52),
}
PAPER_GAINS = (1.50, 15.0, 0.035, 0.35)
"""Table 2's starting gains G1 (N m/rad), G2 (N m s/rad), G3 (N/m), G4 (N s/m)."""


def paper_areas(name: Literal["uniform", "tailored"]) -> tuple[float, ...]:
    """The area ratios of the paper's Table 2 initial design `name`, root first."""
    if not isinstance(name, str) or name not in _PAPER_AREAS:
        raise ValueError(
            f"initial_design name must be one of {sorted(_PAPER_AREAS)}, got {name!r}."
        )
    return _PAPER_AREAS[name]


def initial_design(name: Literal["uniform", "tailored"]) -> Float[Array, " n_design"]:
    """The paper's Table 2 initial designs.

    **Returns:** gamma `(n_design,)` of the paper's [`DesignLayout`][csid_jax.DesignLayout]
    (`Scenario().design`): area ratios xi_1 (root) .. xi_n (tip), then the gains G1
    (N m/rad), G2 (N m s/rad), G3 (N/m), G4 (N s/m).
    """
    areas = paper_areas(name)
    return DesignLayout(len(areas)).join(
        jnp.asarray(areas, dtype=jnp.float64), jnp.asarray(PAPER_GAINS, dtype=jnp.float64)
    )


class ScenarioField(NamedTuple):
    """One field of a [`csid_jax.Scenario`][], as [`csid_jax.scenario_fields`][] lists it.

    `default` (None for `eta0`, `eta_rate0`: zeros `(n_modes,)`); `allowed`: for a float,
    `"positive"`, `"non-negative"`, `"finite"` or `"modes"` (an array `(n_modes,)`, finite);
    for a static field the tuple of its values or, for an int, its minimum; `static`.
    """

    name: str
    default: object
    allowed: object
    static: bool


def scenario_fields() -> tuple[ScenarioField, ...]:
    """Every field of a [`csid_jax.Scenario`][] with its default and allowed values, the
    floats first, in the order of the class (the docs' table of fields is made from it)."""
    floats = [ScenarioField(n, d, rule, False) for n, (d, rule) in _FLOATS.items()]
    return (*floats, *(ScenarioField(n, d, allowed, True) for n, (d, allowed) in _STATICS.items()))
