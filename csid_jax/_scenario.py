"""The scenario: every physical parameter, initial condition, weight and solver setting."""

from __future__ import annotations

import math
from typing import Literal

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

# Weights calibrated by `csid_jax.calibrate_weights(Scenario())` so that each integral
# term of J equals 111.73 / 3 at the uniform initial design (docs/model.md). They are
# frozen here; `tests/test_performance.py` re-runs the calibration and checks them.
CALIBRATED_W_Q = 831.6683975732645
CALIBRATED_W_R = 51.016800083609134
CALIBRATED_W_S = 2721.254453883733

_POSITIVE = (
    "orbit_radius",
    "hub_mass",
    "hub_inertia",
    "beam_length",
    "area_ref",
    "density",
    "youngs_modulus",
    "inertia_ref",
    "slew_time",
    "t_final",
    "rtol",
    "atol",
)
_NON_NEGATIVE = ("mu", "hub_radius", "mass_weight", "w_q", "w_r", "w_s")
_SCALARS = (
    "mu", "orbit_radius", "hub_mass", "hub_inertia", "hub_radius", "beam_length", "area_ref",
    "density", "youngs_modulus", "inertia_ref", "theta0", "theta_rate0", "slew_angle",
    "slew_time", "t_final", "mass_weight", "w_q", "w_r", "w_s", "rtol", "atol",
)  # fmt: skip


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
    - `orbit_radius`: initial radius R0 of the hub centre A*, m. The initial orbital rate
        is circular, dPhi0 = sqrt(mu / R0^3) rad/s; dR0 = 0, Phi0 = 0.
    - `hub_mass`: M_A, kg. `hub_inertia`: J3 about a3 through A*, kg m^2.
    - `hub_radius`: r_h, distance from A* to the beam root along a1, m.

    **Beam:**

    - `beam_length`: L, m. `area_ref`: A0, m^2. `density`: rho, kg/m^3.
    - `youngs_modulus`: E, Pa. `inertia_ref`: I0, m^4 (EI_i = E I0 xi_i).

    **Initial state and manoeuvre:**

    - `theta0`, `theta_rate0`: Theta(0), rad, and dTheta/dt(0), rad/s.
    - `eta0`, `eta_rate0`: modal amplitudes and rates at t=0, shape `(n_modes,)`,
        m kg^(1/2) and m kg^(1/2)/s (mass-normalised modes).
    - `slew_angle`: dTheta of the reference slew, rad (0: no reference torque).
    - `slew_time`: t_m, s. `t_final`: t_f, s.

    **Performance index:**

    - `mass_weight`: a, per kg. `w_q`, `w_r`, `w_s`: weights of the integral terms.
    - `control_cost`: `"feedback"` (R term on T - T_rb, the default) or `"total"`
        (paper-literal: R term on the total torque T).

    **Solver:**

    - `rtol`, `atol`: tolerances of the adaptive step-size controller. `atol` is scaled
        per state component by its characteristic size (see `state_scales`).
    - `max_steps`: step limit of one solve.
    - `solver`: explicit Runge-Kutta method, `"dopri8"` (default: the smooth, mildly
        oscillatory dynamics at tight tolerance take ~4x fewer steps than with Tsit5),
        `"tsit5"` or `"dopri5"`.

    **Structure (static):** `n_sections` (design sections), `elements_per_section`,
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
    n_sections: int = eqx.field(static=True)
    elements_per_section: int = eqx.field(static=True)
    n_modes: int = eqx.field(static=True)
    quadrature_points: int = eqx.field(static=True)
    geometric_stiffening: bool = eqx.field(static=True)
    control_cost: Literal["feedback", "total"] = eqx.field(static=True)
    max_steps: int = eqx.field(static=True)
    solver: Literal["dopri8", "tsit5", "dopri5"] = eqx.field(static=True)
    gravity: Literal["expanded", "exact"] = eqx.field(static=True)

    def __init__(
        self,
        *,
        mu=3.986004418e14,
        orbit_radius=6_778_137.0,
        hub_mass=120.0,
        hub_inertia=130.0,
        hub_radius=1.0,
        beam_length=20.0,
        area_ref=7.143e-5,
        density=2800.0,
        youngs_modulus=70e9,
        inertia_ref=1.4286e-8,
        theta0=math.pi / 4,
        theta_rate0=0.0,
        eta0=None,
        eta_rate0=None,
        slew_angle=-math.pi / 4,
        slew_time=60.0,
        t_final=180.0,
        mass_weight=0.0,
        w_q=CALIBRATED_W_Q,
        w_r=CALIBRATED_W_R,
        w_s=CALIBRATED_W_S,
        rtol=1e-8,
        atol=1e-8,
        n_sections: int = 10,
        elements_per_section: int = 2,
        n_modes: int = 3,
        quadrature_points: int = 4,
        geometric_stiffening: bool = True,
        control_cost: Literal["feedback", "total"] = "feedback",
        max_steps: int = 100_000,
        solver: Literal["dopri8", "tsit5", "dopri5"] = "dopri8",
        gravity: Literal["expanded", "exact"] = "expanded",
    ):
        for name, value, low in (
            ("n_sections", n_sections, 1),
            ("elements_per_section", elements_per_section, 1),
            ("n_modes", n_modes, 1),
            ("quadrature_points", quadrature_points, 2),
            ("max_steps", max_steps, 1),
        ):
            if not isinstance(value, int) or isinstance(value, bool) or value < low:
                raise ValueError(f"Scenario.{name} must be an int >= {low}, got {value!r}.")
        if n_modes > 2 * n_sections * elements_per_section:
            raise ValueError(
                f"Scenario.n_modes={n_modes} exceeds the {2 * n_sections * elements_per_section}"
                " free degrees of freedom of the beam mesh."
            )
        if control_cost not in ("feedback", "total"):
            raise ValueError(
                f"Scenario.control_cost must be 'feedback' or 'total', got {control_cost!r}."
            )
        if solver not in ("dopri8", "tsit5", "dopri5"):
            raise ValueError(
                f"Scenario.solver must be 'dopri8', 'tsit5' or 'dopri5', got {solver!r}."
            )
        if gravity not in ("expanded", "exact"):
            raise ValueError(f"Scenario.gravity must be 'expanded' or 'exact', got {gravity!r}.")
        self.solver = solver
        self.gravity = gravity
        self.n_sections = n_sections
        self.elements_per_section = elements_per_section
        self.n_modes = n_modes
        self.quadrature_points = quadrature_points
        self.geometric_stiffening = bool(geometric_stiffening)
        self.control_cost = control_cost
        self.max_steps = max_steps

        scalars = dict(
            mu=mu,
            orbit_radius=orbit_radius,
            hub_mass=hub_mass,
            hub_inertia=hub_inertia,
            hub_radius=hub_radius,
            beam_length=beam_length,
            area_ref=area_ref,
            density=density,
            youngs_modulus=youngs_modulus,
            inertia_ref=inertia_ref,
            theta0=theta0,
            theta_rate0=theta_rate0,
            slew_angle=slew_angle,
            slew_time=slew_time,
            t_final=t_final,
            mass_weight=mass_weight,
            w_q=w_q,
            w_r=w_r,
            w_s=w_s,
            rtol=rtol,
            atol=atol,
        )
        for name, value in scalars.items():
            setattr(self, name, _check_field(name, value, ()))
        zeros = np.zeros(n_modes)
        self.eta0 = _check_field("eta0", zeros if eta0 is None else eta0, (n_modes,))
        self.eta_rate0 = _check_field(
            "eta_rate0", zeros if eta_rate0 is None else eta_rate0, (n_modes,)
        )
        if _is_concrete(self.t_final) and _is_concrete(self.slew_time):
            if float(self.t_final) < float(self.slew_time):
                raise ValueError(
                    f"Scenario.t_final = {float(self.t_final):g} s must be at least slew_time = "
                    f"{float(self.slew_time):g} s (the reference slew must finish)."
                )

    def checked(self) -> Scenario:
        """This scenario with every value checked again, where it is used.

        `eqx.tree_at` builds a Scenario without `__init__`, so a negative density set that
        way would otherwise only surface as a failed solve. Concrete values raise
        `ValueError` at once; traced ones (under `jit`) raise at run time, naming the field.
        """
        values = {name: _check_field(name, getattr(self, name), ()) for name in _SCALARS}
        values["eta0"] = _check_field("eta0", self.eta0, (self.n_modes,))
        values["eta_rate0"] = _check_field("eta_rate0", self.eta_rate0, (self.n_modes,))
        t_final = values["t_final"]
        if _is_concrete(t_final) and _is_concrete(values["slew_time"]):
            if float(t_final) < float(values["slew_time"]):
                raise ValueError("Scenario.t_final must be at least Scenario.slew_time.")
        else:
            values["t_final"] = eqx.error_if(
                t_final, t_final < values["slew_time"], "Scenario.t_final must be at least Scenario.slew_time."
            )
        names = tuple(values)
        return eqx.tree_at(lambda s: tuple(getattr(s, n) for n in names), self, tuple(values[n] for n in names))

    @property
    def n_elements(self) -> int:
        """Number of beam finite elements."""
        return self.n_sections * self.elements_per_section

    @property
    def n_design(self) -> int:
        """Length of the design vector gamma: `n_sections` areas then 4 gains."""
        return self.n_sections + 4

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


def _check_field(name: str, value, shape: tuple[int, ...]) -> Float[Array, ...]:
    array = jnp.asarray(value, dtype=jnp.float64)
    if array.shape != shape:
        raise ValueError(f"Scenario.{name} must have shape {shape}, got {array.shape}.")
    if _is_concrete(array):
        concrete = np.asarray(array)
        if not np.all(np.isfinite(concrete)):
            raise ValueError(f"Scenario.{name} must be finite, got {concrete}.")
        if name in _POSITIVE and not np.all(concrete > 0):
            raise ValueError(f"Scenario.{name} must be positive, got {concrete}.")
        if name in _NON_NEGATIVE and not np.all(concrete >= 0):
            raise ValueError(f"Scenario.{name} must be non-negative, got {concrete}.")
        return array
    bad = ~jnp.all(jnp.isfinite(array))
    if name in _POSITIVE:
        bad = bad | ~jnp.all(array > 0)
    elif name in _NON_NEGATIVE:
        bad = bad | ~jnp.all(array >= 0)
    return eqx.error_if(array, bad, f"Scenario.{name} is invalid (NaN or out of range).")


_DESIGNS = {
    "uniform": [1.00] * 10,
    "tailored": [1.15, 1.25, 1.25, 1.15, 1.00, 1.00, 1.00, 0.95, 0.78, 0.52],
}
_INITIAL_GAINS = [1.50, 15.0, 0.035, 0.35]


def initial_design(name: Literal["uniform", "tailored"]) -> Float[Array, " 14"]:
    """The paper's Table 2 initial designs.

    **Returns:** gamma, shape `(14,)`: area ratios xi_1 (root) .. xi_10 (tip), then the
    gains G1 (N m/rad), G2 (N m s/rad), G3 (N/m), G4 (N s/m).
    """
    if name not in _DESIGNS:
        raise ValueError(f"initial_design name must be one of {sorted(_DESIGNS)}, got {name!r}.")
    return jnp.asarray(_DESIGNS[name] + _INITIAL_GAINS, dtype=jnp.float64)


def split_design(gamma, scenario: Scenario):
    """Check `gamma`'s shape and split it into areas xi `(n_sections,)` and gains `(4,)`."""
    gamma = jnp.asarray(gamma)
    if gamma.shape != (scenario.n_design,):
        raise ValueError(
            f"gamma must have shape ({scenario.n_design},) = n_sections areas + 4 gains,"
            f" got {gamma.shape}."
        )
    if not jnp.issubdtype(gamma.dtype, jnp.floating):
        gamma = gamma.astype(jnp.float64)
    return gamma[: scenario.n_sections], gamma[scenario.n_sections :]
