"""The scenario numbers both peers run on: the paper's spacecraft, orbit, manoeuvre and
weights, written here as plain numbers (SI units, angles in radians).

They are the peers' own copy of the model data, independent of csid_jax's code; a test
(`tests/test_peer.py`) checks that they equal `csid_jax.Scenario()`'s defaults, so a
change on either side is seen. A variant is `numbers(slew_time=16.0, t_final=24.0)`.
"""

from __future__ import annotations

import math

NOMINAL: dict = {
    "mu": 3.986004418e14,  # Earth's gravitational parameter, m^3/s^2
    "orbit_radius": 6_778_137.0,  # R0, m: a 400 km circular orbit
    "hub_mass": 120.0,  # kg
    "hub_inertia": 130.0,  # kg m^2, about the hub centre
    "hub_radius": 1.0,  # r_h, m: the beam's root from the hub centre
    "beam_length": 20.0,  # L, m
    "area_ref": 7.143e-5,  # A0, m^2 (section i has area xi_i A0)
    "density": 2800.0,  # rho, kg/m^3
    "youngs_modulus": 70e9,  # E, Pa
    "inertia_ref": 1.4286e-8,  # I0, m^4 (EI_i = E I0 xi_i)
    "theta0": math.pi / 4,  # attitude at t = 0, rad
    "theta_rate0": 0.0,  # attitude rate relative to the orbit at t = 0, rad/s
    "eta0": (0.0, 0.0, 0.0),  # modal amplitudes at t = 0
    "eta_rate0": (0.0, 0.0, 0.0),  # modal rates at t = 0, 1/s
    "slew_angle": -math.pi / 4,  # rad
    "slew_time": 60.0,  # t_m, s: bang-bang torque switches at t_m / 2 and t_m
    "t_final": 180.0,  # s
    "mass_weight": 0.0,  # weight of the beam mass in J, 1/kg
    # Weights of the three integrals of J, calibrated so that each term is a third of the
    # paper's J0 = 111.73 at the uniform design (csid_jax.calibrate_weights).
    "w_q": 831.6683975732645,
    "w_r": 51.016800083609134,
    "w_s": 2721.254453883733,
    "rtol": 1e-8,  # integrator tolerances
    "atol": 1e-8,
    "n_sections": 10,  # design sections of the beam, root to tip
    "elements_per_section": 2,  # Hermite finite elements per section
    "n_modes": 3,  # flexible modes kept
    "quadrature_points": 4,  # Gauss points per element for the mass points
    "control_cost": "feedback",  # the torque term of J: the feedback part only
    "geometric_stiffening": True,  # the foreshortening G(x) of the deflected beam
}
"""The nominal scenario: the paper's numbers."""

GAINS = (1.50, 15.0, 0.035, 0.35)
"""The paper's Table 2 initial gains: G1 (N m/rad), G2 (N m s/rad), G3 (N/m), G4 (N s/m)."""

AREAS = {
    "uniform": (1.00,) * NOMINAL["n_sections"],
    "tailored": (1.15, 1.25, 1.25, 1.15, 1.00, 1.00, 1.00, 0.95, 0.78, 0.52),
}
"""The paper's Table 2 initial area ratios xi_1 (root) .. xi_n (tip) of the nominal beam."""


def numbers(**changes) -> dict:
    """A copy of `NOMINAL` with `changes`; with `n_modes` changed and no initial modal
    state given, that state is zeros of the new length.

    **Raises:** `KeyError` naming an unknown number."""
    unknown = sorted(set(changes) - set(NOMINAL))
    if unknown:
        raise KeyError(f"unknown scenario numbers {unknown}; they are {sorted(NOMINAL)}")
    out = {**NOMINAL, **changes}
    for name in ("eta0", "eta_rate0"):
        if name not in changes:
            out[name] = (0.0,) * out["n_modes"]
    return out


def design(name: str) -> list[float]:
    """The Table 2 initial design `name` ("uniform" or "tailored"): areas, then gains."""
    return [*AREAS[name], *GAINS]
