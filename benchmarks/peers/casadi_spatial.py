"""The CasADi peer of the 3-D model: the hub + two-plane bending beam in 3-D, written
independently of csid_jax (only the scenario's numbers are shared), as an engineer in
optimal control would write it with CasADi.

- **Beam:** the planar peer's Hermite finite elements (`casadi_beam.BeamFEA`, modes by
    `scipy.linalg.eigh`, M-normalised, positive tip deflection, derivatives by the modal
    expansion) for each bending family: in the orbit plane (deflection v along a2, E I0
    xi) and out of it (w along a3, E I0 xi times `bending_inertia_ratio`); the mass lumped
    at the 4 Gauss points of each element, the foreshortening s = 1/2 eta^T G(x) eta of
    both deflections (`casadi_beam.point_data`).
- **Equations of motion (Kane):** generalized coordinates x = (r, q, eta), r the hub
    centre's *inertial Cartesian* position (integrated directly, no reference orbit) and q
    the hub's quaternion q_NB (scalar first, C(q) = its rotation matrix divided by |q|^2);
    generalized speeds u = (v, omega, deta), v = dr/dt in *inertial* axes and omega the
    hub's angular velocity in hub axes. Each mass point is p_k = r + C(q) rho_k(eta); its
    velocity is the symbolic time derivative of p_k along dx/dt (`ca.jtimes`), its partial
    velocities `ca.jacobian(v_k, u)`, its acceleration P_k du/dt + d(v_k)/dx dx/dt. Kane's
    equations sum_k m_k P_k^T (a_k - g(p_k)) + hub terms = active forces, with the exact
    inverse-square g on every point, are solved for (dv/dt - g(r), domega/dt, d2eta/dt2):
    the hub's acceleration relative to its own free fall, so only tidal differences
    g(p_k) - g(r) (formed without cancellation) enter the solve.
- **Control and J:** the orbital frame E(r) of each body and its rate by symbolic
    differentiation, the attitude error C_err = C_EBref^T C_EB and its rotation vector by
    the matrix logarithm, the rigid reference (eta = 0, torque T_rb) flown alongside, the
    three integrands as states.
- **Integrator and gradient:** CVODES (Adams; BDF as an option) on states scaled by their
    sizes, in three pieces between the torque switches; CasADi's reverse mode through
    CVODES (adjoint sensitivities) and its forward mode.

`spatial_numbers()` gives the scenario numbers (the planar table `parameters.NOMINAL`
plus the 3-D ones, `SPATIAL_NOMINAL`); `spatial_numbers_of(scenario)` reads them off any
object with those attribute names (a `csid_jax.SpatialScenario`), importing nothing.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from . import parameters
from .casadi_beam import BeamFEA, Modes, point_data, sym_pairs
from .casadi_dynamics import _gravity, _tidal  # g(p), and g(r + d) - g(r) without cancellation

N_GAINS = 4  # G1, G2 (attitude, every axis) and G3, G4 (tip force, both deflections)
QUATERNION_NORM_RATE = 0.1  # 1/s: the k (1 - |q|^2) q term of dq/dt (csid_jax's definition)

SPATIAL_NOMINAL: dict = {
    "hub_inertia_1": 130.0,  # kg m^2, about a1 (along the beam); hub_inertia is J3 about a3
    "hub_inertia_2": 130.0,  # kg m^2, about a2
    "bending_inertia_ratio": 1.0,  # I_y0 / I0: out-of-plane over in-plane second moment
    "n_modes_out": 3,  # out-of-plane bending modes
    "roll0": 0.0,  # rad: initial roll, pitch relative to the orbital frame (3-2-1, yaw theta0)
    "pitch0": 0.0,
    "roll_rate0": 0.0,  # rad/s: initial body rates about a1, a2 relative to the orbital frame
    "pitch_rate0": 0.0,
    "slew_axis": (0.0, 0.0, 1.0),  # body-fixed axis of the reference slew (normalised here)
    "eta0_out": (0.0, 0.0, 0.0),  # initial out-of-plane modal state
    "eta_rate0_out": (0.0, 0.0, 0.0),
}
"""The 3-D numbers beside `parameters.NOMINAL`: the planar motion by default."""


def spatial_numbers(**changes) -> dict:
    """`parameters.numbers()` plus `SPATIAL_NOMINAL`, with `changes`; with `n_modes_out`
    changed and no out-of-plane initial state given, that state is zeros.

    **Raises:** `KeyError` naming an unknown number."""
    planar = {k: v for k, v in changes.items() if k in parameters.NOMINAL}
    spatial = {k: v for k, v in changes.items() if k not in parameters.NOMINAL}
    unknown = sorted(set(spatial) - set(SPATIAL_NOMINAL))
    if unknown:
        raise KeyError(f"unknown scenario numbers {unknown}")
    out = {**parameters.numbers(**planar), **SPATIAL_NOMINAL, **spatial}
    for name in ("eta0_out", "eta_rate0_out"):
        if name not in spatial:
            out[name] = (0.0,) * out["n_modes_out"]
    return out


def spatial_numbers_of(scenario) -> dict:
    """The numbers of `spatial_numbers()` read off `scenario`'s attributes of the same
    names (a `csid_jax.SpatialScenario`; nothing is imported from csid_jax)."""
    values = {}
    for name, nominal_value in {**parameters.NOMINAL, **SPATIAL_NOMINAL}.items():
        value = getattr(scenario, name)
        if isinstance(nominal_value, tuple):
            values[name] = tuple(float(v) for v in np.asarray(value, dtype=float).ravel())
        elif isinstance(nominal_value, float):
            values[name] = float(value)
        else:
            values[name] = value
    return spatial_numbers(**values)


# ---------------------------------------------------------------------------------------
# Rotations (plain CasADi / NumPy, scalar-first quaternions, C = C_NB maps B to N axes).


def quaternion_matrix(q):
    """C(q) of a quaternion of any norm: the rotation matrix of q / |q|."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    n2 = w * w + x * x + y * y + z * z
    rows = [
        ca.horzcat(w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z),
    ]
    return ca.vertcat(*rows) / n2


def quaternion_rate(q, omega):
    """dq/dt = 1/2 q * (0, omega) + k (1 - |q|^2) q, omega in body axes."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    xi = ca.vertcat(
        ca.horzcat(-x, -y, -z), ca.horzcat(w, -z, y), ca.horzcat(z, w, -x), ca.horzcat(-y, x, w)
    )
    return 0.5 * ca.mtimes(xi, omega) + QUATERNION_NORM_RATE * (1 - ca.dot(q, q)) * q


def _vee(s):
    """(s32, s13, s21) of a (near) skew matrix, its antisymmetric part's axial vector."""
    return 0.5 * ca.vertcat(s[2, 1] - s[1, 2], s[0, 2] - s[2, 0], s[1, 0] - s[0, 1])


def rotation_log(c):
    """The rotation vector (angle times axis, |angle| < pi) of the rotation matrix c:
    sin(a) k = vee(c), cos(a) = (tr c - 1)/2, a = atan2; near a = 0, a / sin(a) by its series."""
    axial = _vee(c)
    s2 = ca.dot(axial, axial)
    cos_a = 0.5 * (c[0, 0] + c[1, 1] + c[2, 2] - 1)
    small = s2 < 1e-20
    s = ca.sqrt(ca.if_else(small, 1.0, s2))
    factor = ca.if_else(small, 1 + s2 / 6, ca.atan2(s, cos_a) / s)
    return factor * axial


def _axis_rotation(axis: int, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    m = np.eye(3)
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def quaternion_of_matrix(c: np.ndarray) -> np.ndarray:
    """A unit quaternion of the rotation matrix c (Shepperd's method)."""
    t = np.trace(c)
    k = int(np.argmax([t, c[0, 0], c[1, 1], c[2, 2]]))
    if k == 0:
        w = 0.5 * math.sqrt(1 + t)
        return np.array(
            [
                w,
                (c[2, 1] - c[1, 2]) / (4 * w),
                (c[0, 2] - c[2, 0]) / (4 * w),
                (c[1, 0] - c[0, 1]) / (4 * w),
            ]
        )
    i, j, m = [(0, 1, 2), (1, 2, 0), (2, 0, 1)][k - 1]
    v = np.zeros(3)
    v[i] = 0.5 * math.sqrt(1 + c[i, i] - c[j, j] - c[m, m])
    v[j] = (c[i, j] + c[j, i]) / (4 * v[i])
    v[m] = (c[i, m] + c[m, i]) / (4 * v[i])
    return np.array([(c[m, j] - c[j, m]) / (4 * v[i]), *v])


def euler321_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """C_EB of yaw about a3, then pitch about the new a2, then roll about the new a1."""
    return _axis_rotation(2, yaw) @ _axis_rotation(1, pitch) @ _axis_rotation(0, roll)


def orbital_frame(r):
    """C_NE (columns e_r, e_t, e_n): e_r = r/|r|, e_n = N3 made normal to e_r, e_t = e_n x e_r."""
    e_r = r / ca.norm_2(r)
    normal = ca.DM([0.0, 0.0, 1.0]) - e_r[2] * e_r
    e_n = normal / ca.norm_2(normal)
    return ca.horzcat(e_r, ca.cross(e_n, e_r), e_n)


def orbital_frame_and_rate() -> ca.Function:
    """(r, v) -> (C_NE, omega_E in N axes): the frame's inertial angular velocity from the
    symbolic time derivative of C_NE(r) along dr/dt = v (dC/dt C^T = [omega_E x])."""
    r, v = ca.SX.sym("r", 3), ca.SX.sym("v", 3)
    frame = orbital_frame(r)
    rate = ca.reshape(ca.jtimes(ca.reshape(frame, 9, 1), r, v), 3, 3)
    return ca.Function("orbital_frame", [r, v], [frame, _vee(ca.mtimes(rate, frame.T))])


# ---------------------------------------------------------------------------------------
# The beam's parameters, as symbols.


class _BeamSymbols:
    """The ODE's beam parameters of one bending family (`point_data`'s layout):
    [omega (nu), m (points), psi (points x nu), G upper triangles (points x pairs), tip
    psi (nu), tip slope (nu), tip G (pairs)]."""

    def __init__(self, name: str, nu: int, n_points: int):
        self.nu, self.n_points = nu, n_points
        pairs = sym_pairs(nu)
        self.size = nu + n_points + n_points * nu + n_points * len(pairs) + 2 * nu + len(pairs)
        self.sym = v = ca.SX.sym(name, self.size)
        cut = np.cumsum([0, nu, n_points, n_points * nu, n_points * len(pairs), nu, nu, len(pairs)])
        part = [v[cut[i] : cut[i + 1]] for i in range(len(cut) - 1)]
        self.omega, self.m = part[0], part[1]
        self.psi = [part[2][i * nu : (i + 1) * nu] for i in range(n_points)]
        self.g = [
            self._symmetric(part[3][i * len(pairs) : (i + 1) * len(pairs)]) for i in range(n_points)
        ]
        self.psi_tip, self.slope_tip, self.g_tip = part[4], part[5], self._symmetric(part[6])

    def _symmetric(self, upper):
        g = ca.SX.zeros(self.nu, self.nu)
        for k, (a, b) in enumerate(sym_pairs(self.nu)):
            g[a, b] = g[b, a] = upper[k]
        return g


def _tip_normals(slope_v, slope_w):
    """(n2, n3) of the deformed tip section in hub axes: the section turned by
    theta_y = -w'(L) about a2, then by theta_z = v'(L) about a3."""
    tz, ty = slope_v, -slope_w
    rz = ca.vertcat(
        ca.horzcat(ca.cos(tz), -ca.sin(tz), 0),
        ca.horzcat(ca.sin(tz), ca.cos(tz), 0),
        ca.horzcat(0, 0, 1),
    )
    ry = ca.vertcat(
        ca.horzcat(ca.cos(ty), 0, ca.sin(ty)),
        ca.horzcat(0, 1, 0),
        ca.horzcat(-ca.sin(ty), 0, ca.cos(ty)),
    )
    section = ca.mtimes(rz, ry)
    return section[:, 1], section[:, 2]


def kane(
    p: dict,
    x_points: np.ndarray,
    beam_v: _BeamSymbols | None,
    beam_w: _BeamSymbols | None,
    m_points,
):
    """`(inputs, z)`: the symbols [r, q, eta, v, omega, deta, T (3), F (2)] and z =
    (dv/dt - g(r), domega/dt, d2eta/dt2) of the hub + beam from Kane's equations in
    inertial Cartesian coordinates, an expression of them and of the beam's symbols
    (`beam_v = beam_w = None`: the rigid spacecraft, eta = 0, no tip force). `m_points`:
    the points' mass symbols."""
    nv = beam_v.nu if beam_v else 0
    nw = beam_w.nu if beam_w else 0
    nu = nv + nw
    r, q, v, omega = ca.SX.sym("r", 3), ca.SX.sym("q", 4), ca.SX.sym("v", 3), ca.SX.sym("omega", 3)
    eta, eta_dot = ca.SX.sym("eta", nu), ca.SX.sym("eta_dot", nu)
    torque, tip_force = ca.SX.sym("T", 3), ca.SX.sym("F", 2)
    coords, speeds = ca.vertcat(r, q, eta), ca.vertcat(v, omega, eta_dot)
    coords_dot = ca.vertcat(v, quaternion_rate(q, omega), eta_dot)
    c_nb = quaternion_matrix(q)
    eta_v, eta_w = eta[:nv], eta[nv:]

    def rho(x, psi_v, psi_w, g_v, g_w):
        """The point's position from A* in hub axes."""
        axial = p["hub_radius"] + x
        lateral_v = lateral_w = 0
        if nv:
            axial = axial - 0.5 * ca.dot(eta_v, ca.mtimes(g_v, eta_v))
            lateral_v = ca.dot(psi_v, eta_v)
        if nw:
            axial = axial - 0.5 * ca.dot(eta_w, ca.mtimes(g_w, eta_w))
            lateral_w = ca.dot(psi_w, eta_w)
        return ca.vertcat(axial, lateral_v, lateral_w)

    n_points = x_points.size
    offsets = []  # p_k - r, inertial axes
    for k in range(n_points):
        offsets.append(
            ca.mtimes(
                c_nb,
                rho(
                    x_points[k],
                    beam_v.psi[k] if nv else None,
                    beam_w.psi[k] if nw else None,
                    beam_v.g[k] if nv else None,
                    beam_w.g[k] if nw else None,
                ),
            )
        )
    d = ca.vertcat(*offsets)  # (3 points,)
    positions = ca.repmat(r, n_points, 1) + d
    velocities = ca.jtimes(positions, coords, coords_dot)  # d p_k / dt
    partial = ca.jacobian(velocities, speeds)  # (3 points, 6 + nu)
    convective = ca.jtimes(velocities, coords, coords_dot)  # a_k - P_k du/dt
    tidal = ca.vertcat(*[_tidal(p["mu"], r, offsets[k]) for k in range(n_points)])
    m3 = ca.reshape(ca.repmat(ca.reshape(m_points, 1, -1), 3, 1), -1, 1)  # m of each row
    weighted = partial * ca.repmat(m3, 1, 6 + nu)
    # sum_k m_k P_k^T P_k, its upper triangle formed once (the sums dominate the cost).
    mass_matrix = ca.SX.zeros(6 + nu, 6 + nu)
    for i in range(6 + nu):
        for j in range(i, 6 + nu):
            mass_matrix[i, j] = mass_matrix[j, i] = ca.dot(partial[:, i], weighted[:, j])
    forces = ca.mtimes(weighted.T, tidal - convective)
    # The hub: a point mass at A* and a rigid body of principal inertias I_A in hub axes,
    # with its own gravity-gradient torque 3 mu / |r|^5 (C^T r) x I_A (C^T r).
    inertia = ca.DM([p["hub_inertia_1"], p["hub_inertia_2"], p["hub_inertia"]])
    mass_matrix[0:3, 0:3] += p["hub_mass"] * ca.DM.eye(3)
    mass_matrix[3:6, 3:6] += ca.diag(inertia)
    r_body = ca.mtimes(c_nb.T, r)
    gravity_gradient = 3 * p["mu"] / ca.dot(r, r) ** 2.5 * ca.cross(r_body, inertia * r_body)
    forces[3:6] += torque - ca.cross(omega, inertia * omega) + gravity_gradient
    if nu:
        forces[6:] += (
            -(
                ca.vertcat(beam_v.omega if nv else ca.SX(0, 1), beam_w.omega if nw else ca.SX(0, 1))
                ** 2
            )
            * eta
        )
        tip_rho = ca.vertcat(
            p["hub_radius"]
            + p["beam_length"]
            - 0.5 * (ca.dot(eta_v, ca.mtimes(beam_v.g_tip, eta_v)) if nv else 0)
            - 0.5 * (ca.dot(eta_w, ca.mtimes(beam_w.g_tip, eta_w)) if nw else 0),
            ca.dot(beam_v.psi_tip, eta_v) if nv else 0,
            ca.dot(beam_w.psi_tip, eta_w) if nw else 0,
        )
        tip_velocity = ca.jtimes(r + ca.mtimes(c_nb, tip_rho), coords, coords_dot)
        tip_partial = ca.jacobian(tip_velocity, speeds)
        n2, n3 = _tip_normals(
            ca.dot(beam_v.slope_tip, eta_v) if nv else 0,
            ca.dot(beam_w.slope_tip, eta_w) if nw else 0,
        )
        force = ca.mtimes(c_nb, tip_force[0] * n2 + tip_force[1] * n3)  # inertial axes
        forces += ca.mtimes(tip_partial.T, force)
    return [r, q, eta, v, omega, eta_dot, torque, tip_force], ca.solve(mass_matrix, forces)


# ---------------------------------------------------------------------------------------
# The closed loop.


def state_scales(p: dict, nu: int) -> np.ndarray:
    """Sizes of the state components (absolute tolerance = atol times these): r by the
    orbit radius, q 1, eta 1e-3, v by R0 1e-3 /s, omega 1e-2 rad/s, deta 1e-3; the cost
    integrals by 1/weight (their tolerance in units of J)."""
    r0 = p["orbit_radius"]
    weights = np.array([p["w_q"], p["w_r"], p["w_s"]])
    costs = np.where(weights > 0, 1.0 / np.where(weights > 0, weights, 1.0), 1e30)
    rigid = [r0] * 3 + [1.0] * 4
    rates = [1e-3 * r0] * 3 + [1e-2] * 3
    body = rigid + [1e-3] * nu + rates + [1e-3] * nu
    return np.concatenate([body, rigid + rates, costs])


def reference_inertia(p: dict) -> np.ndarray:
    """I* (kg m^2, hub axes): the nominal uniform rigid spacecraft's inertia tensor about
    its mass centre, the beam along a1 from r_h to r_h + L (a continuum)."""
    m_b, r_h, length = (
        p["density"] * p["area_ref"] * p["beam_length"],
        p["hub_radius"],
        p["beam_length"],
    )
    first, second = m_b * (r_h + length / 2), m_b * (r_h**2 + r_h * length + length**2 / 3)
    transverse = second - first**2 / (p["hub_mass"] + m_b)
    return np.diag(
        [p["hub_inertia_1"], p["hub_inertia_2"] + transverse, p["hub_inertia"] + transverse]
    )


def vector_field(p: dict, nv: int, nw: int, x_points: np.ndarray):
    """The scaled closed-loop ODE dz/dtau = duration D^-1 f(D z) of one piece, tau in
    [0, 1], parameters [beam_v, beam_w, gains, alpha, rate at tau = 0, its change over
    the piece, duration]: T_rb = alpha I* k + rate^2 k x (I* k), the reference slew's
    angular acceleration alpha and rate about the body-fixed axis k."""
    n_points = x_points.size
    beam_v, beam_w = _BeamSymbols("beam_v", nv, n_points), _BeamSymbols("beam_w", nw, n_points)
    gains = ca.SX.sym("gains", N_GAINS)
    alpha, rate0, rate_change, duration = (
        ca.SX.sym(n) for n in ("alpha", "rate0", "rate_change", "duration")
    )
    params = ca.vertcat(beam_v.sym, beam_w.sym, gains, alpha, rate0, rate_change, duration)
    flex_in, flex_out = kane(p, x_points, beam_v, beam_w, beam_v.m)
    flexible = ca.Function("kane", [*flex_in, params], [flex_out])
    rigid_in, rigid_out = kane(p, x_points, None, None, beam_v.m)
    rigid = ca.Function(
        "kane_rigid", [*rigid_in[:2], *rigid_in[3:5], rigid_in[6], params], [rigid_out]
    )

    nu = nv + nw
    scales = state_scales(p, nu)
    tau, zs, parts, phi, rate_error = state_and_errors(scales, nu)
    r, q, eta, v, omega, eta_dot, r_ref, q_ref, v_ref, w_ref = parts
    # The reference torque and the feedback.
    inertia = reference_inertia(p)
    k = np.asarray(p["slew_axis"], dtype=float)
    k = k / np.linalg.norm(k)
    i_k = inertia @ k
    rate = rate0 + rate_change * tau
    t_rb = alpha * ca.DM(i_k) + rate**2 * ca.DM(np.cross(k, i_k))
    g1, g2, g3, g4 = gains[0], gains[1], gains[2], gains[3]
    torque = t_rb - g1 * phi - g2 * rate_error
    tip_psi = ca.SX.zeros(2, nu)
    tip_psi[0, :nv] = beam_v.psi_tip.T
    tip_psi[1, nv:] = beam_w.psi_tip.T
    force = -g3 * ca.mtimes(tip_psi, eta) - g4 * ca.mtimes(tip_psi, eta_dot)
    acc = flexible(r, q, eta, v, omega, eta_dot, torque, force, params)
    acc_ref = rigid(r_ref, q_ref, v_ref, w_ref, t_rb, params)
    omegas = ca.vertcat(beam_v.omega, beam_w.omega)
    lever = p["hub_radius"] + p["beam_length"]
    controls = (torque, t_rb, force, lever**2 * ca.dot(force, force))
    symbols, errors = (zs, params, tau, duration), (phi, rate_error)
    return closed_loop_ode(p, symbols, scales, parts, errors, controls, (acc, acc_ref), omegas)


def state_and_errors(scales: np.ndarray, nu: int):
    """The scaled state's symbols and its parts, and the attitude errors of the body
    relative to the rigid reference, each relative to its own orbital frame: `(tau, zs,
    (r, q, eta, v, omega, eta_dot, r_ref, q_ref, v_ref, w_ref), phi, rate_error)`."""
    tau = ca.SX.sym("tau")
    zs = ca.SX.sym("z", scales.size)
    y = zs * ca.DM(scales)
    cut = np.cumsum([0, 3, 4, nu, 3, 3, nu, 3, 4, 3, 3, 3])
    parts = tuple(y[cut[i] : cut[i + 1]] for i in range(len(cut) - 2))  # the integrals last
    r, q, _, v, omega, _, r_ref, q_ref, v_ref, w_ref = parts
    c_nb, c_nb_ref = quaternion_matrix(q), quaternion_matrix(q_ref)
    frame = orbital_frame_and_rate()
    c_ne, w_e = frame(r, v)
    c_ne_ref, w_e_ref = frame(r_ref, v_ref)
    c_err = ca.mtimes([c_nb_ref.T, c_ne_ref, c_ne.T, c_nb])  # C_EBref^T C_EB: B to Bref axes
    phi = rotation_log(c_err)
    rate_error = (omega - ca.mtimes(c_nb.T, w_e)) - ca.mtimes(
        c_err.T, w_ref - ca.mtimes(c_nb_ref.T, w_e_ref)
    )
    return tau, zs, parts, phi, rate_error


def closed_loop_ode(p, symbols, scales, parts, errors, controls, accelerations, omegas):
    """`(dae, scales, diagnostics)` of the closed loop: the state rates of `parts` (as
    `state_and_errors` splits them) with the hub and reference `accelerations` `(acc,
    acc_ref)`, and the integrands of J's Q, R, S. `symbols`: `(zs, params, tau,
    duration)`; `errors`: `(phi, rate_error)`; `controls`: `(T, T_rb, F, the tip forces'
    share of R, that is sum (lever F)^2)`; `omegas`: the modes' frequencies, rad/s."""
    zs, params, tau, duration = symbols
    r, q, eta, v, omega, eta_dot, r_ref, q_ref, v_ref, w_ref = parts
    phi, rate_error = errors
    torque, t_rb, force, force_cost = controls
    acc, acc_ref = accelerations
    t_cost = torque - t_rb if p["control_cost"] == "feedback" else torque
    costs = ca.vertcat(
        ca.dot(eta_dot, eta_dot) + ca.dot(omegas * eta, omegas * eta),
        ca.dot(t_cost, t_cost) + force_cost,
        ca.dot(phi, phi) + ca.dot(rate_error, rate_error),
    )
    rates = ca.vertcat(
        v,
        quaternion_rate(q, omega),
        eta_dot,
        _gravity(p["mu"], r) + acc[0:3],
        acc[3:6],
        acc[6:],
        v_ref,
        quaternion_rate(q_ref, w_ref),
        _gravity(p["mu"], r_ref) + acc_ref[0:3],
        acc_ref[3:6],
        costs,
    )
    dae = {"x": zs, "p": params, "t": tau, "ode": duration * rates / ca.DM(scales)}
    diagnostics = ca.Function(
        "diagnostics",
        [zs, params, tau],
        [rates, phi, rate_error, torque, t_rb, force, costs],
        ["z", "p", "tau"],
        ["rates", "phi", "rate_error", "T", "T_rb", "F", "integrands"],
    )
    return dae, scales, diagnostics


def slew_pieces(p: dict) -> list[tuple[float, float, float, float]]:
    """The bang-bang reference's pieces, each `(duration, alpha, rate at its start, change
    of the rate over it)` (s, rad/s^2, rad/s, rad/s): accelerating, braking, coasting
    (when t_final > slew_time)."""
    t_m, t_f = p["slew_time"], p["t_final"]
    a = 4 * p["slew_angle"] / t_m**2
    half = 0.5 * t_m
    pieces = [(half, a, 0.0, a * half), (half, -a, a * half, -a * half)]
    if t_f > t_m:
        pieces.append((t_f - t_m, 0.0, 0.0, 0.0))
    return pieces


_CVODES_METHODS = {
    "adams": {"linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"},
    "bdf": {"linear_multistep_method": "bdf", "nonlinear_solver_iteration": "newton"},
}


def cvodes_options(p: dict, method: str, rtol, atol, max_num_steps: int) -> dict:
    """CVODES's options over one piece: `method` `"adams"` or `"bdf"`, the tolerances
    `p`'s where `rtol`, `atol` are None. **Raises** `ValueError` for another method, or
    for numbers `p` without geometric stiffening (the peers always model it)."""
    if method not in _CVODES_METHODS:
        raise ValueError(f"method must be one of {list(_CVODES_METHODS)}, got {method!r}.")
    if not p["geometric_stiffening"]:
        raise ValueError("The CasADi peer models geometric stiffening; use numbers that keep it.")
    return {
        "abstol": p["atol"] if atol is None else atol,
        "reltol": p["rtol"] if rtol is None else rtol,
        "max_num_steps": max_num_steps,
        **_CVODES_METHODS[method],
    }


def compile_peer(peer, dae, opts: dict) -> None:
    """Give `peer` (with `n_design`, `scales` and `objective`) its CVODES integrator over
    one piece, `_integrator`, and its functions of gamma: `cost` (J), `final_state` (the
    unscaled state at t_final) and `value_and_grad` (J and dJ/dgamma by CVODES's adjoint
    sensitivities)."""
    peer._integrator = ca.integrator("cvodes", "cvodes", dae, 0.0, 1.0, opts)
    gamma = ca.MX.sym("gamma", peer.n_design)
    j, zf = peer.objective(gamma, final_state=True)
    peer.cost = ca.Function("J", [gamma], [j])
    peer.final_state = ca.Function("final_state", [gamma], [zf * ca.DM(peer.scales)])
    peer.value_and_grad = ca.Function("J_grad", [gamma], [j, ca.gradient(j, gamma)])


def initial_state(p: dict, eta, eta_dot, scales: np.ndarray) -> np.ndarray:
    """The scaled state at t = 0: A* on the circular orbit at R0 N1 (E(0) = N), attitude
    (roll0, pitch0, theta0) 3-2-1 relative to E, body rates relative to E plus E's own,
    the modes at `eta`, `eta_dot`."""
    r0 = p["orbit_radius"]
    n0 = math.sqrt(p["mu"] / r0**3)
    c_eb = euler321_matrix(p["roll0"], p["pitch0"], p["theta0"])
    q0 = quaternion_of_matrix(c_eb)
    omega0 = c_eb.T @ np.array([0.0, 0.0, n0]) + np.array(
        [p["roll_rate0"], p["pitch_rate0"], p["theta_rate0"]]
    )
    r, v = [r0, 0.0, 0.0], [0.0, r0 * n0, 0.0]
    body = [*r, *q0, *eta, *v, *omega0, *eta_dot]
    reference = [*r, *q0, *v, *omega0]
    return np.array(body + reference + [0.0, 0.0, 0.0]) / scales


def flown_cost(p: dict, integrator, z0, scales, parameters, gains, structural_mass):
    """`(J, the scaled final state)` as MX expressions: the pieces flown in turn from the
    scaled state `z0` with the beam `parameters` and `gains`, then J = mass_weight *
    `structural_mass` + 1/2 (w_Q Q + w_R R + w_S S)."""
    z = ca.DM(z0)
    for length, alpha, rate0, change in slew_pieces(p):
        z = integrator(x0=z, p=ca.vertcat(parameters, gains, alpha, rate0, change, length))["xf"]
    integrals = z[-3:] * ca.DM(scales[-3:])
    j = p["mass_weight"] * structural_mass + 0.5 * (
        p["w_q"] * integrals[0] + p["w_r"] * integrals[1] + p["w_s"] * integrals[2]
    )
    return j, z


class CasadiSpatialPeer:
    """J(gamma) of the 3-D scenario numbers `p` (`spatial_numbers()`) as CasADi functions.

    `method`: `"adams"` or `"bdf"` (CVODES); `rtol`, `atol` default to `p`'s. Attributes:
    `cost` (gamma -> J), `value_and_grad` (gamma -> (J, dJ/dgamma) by CVODES's adjoint
    sensitivities), `forward_gradient(gamma)` (forward sensitivities, one direction per
    design entry), `objective(gamma_mx)` (J as an MX expression), `final_state(gamma)`,
    and `diagnostics` (state rates, errors, controls at one scaled state). Keep the peer
    alive while using them: they call its eigensolve callbacks."""

    def __init__(
        self,
        p: dict,
        *,
        method: str = "adams",
        rtol: float | None = None,
        atol: float | None = None,
        max_num_steps: int = 200_000,
    ):
        opts = cvodes_options(p, method, rtol, atol, max_num_steps)
        self.p = p
        self.fea_v = BeamFEA(p)
        self.fea_w = BeamFEA(
            {
                **p,
                "n_modes": p["n_modes_out"],
                "inertia_ref": p["inertia_ref"] * p["bending_inertia_ratio"],
            }
        )
        self.nv, self.nw = self.fea_v.n_modes, self.fea_w.n_modes
        self.n_sections = self.fea_v.n_sections
        self.n_design = self.n_sections + N_GAINS
        self.modes_v, self.modes_w = Modes(self.fea_v, "modes_v"), Modes(self.fea_w, "modes_w")
        self.points_v, x_points = point_data(p, self.fea_v)
        self.points_w, _ = point_data(p, self.fea_w)
        dae, self.scales, self.diagnostics = vector_field(p, self.nv, self.nw, x_points)
        self.x_points = x_points
        compile_peer(self, dae, opts)
        self._forward = None

    def forward_gradient(self, gamma):
        """dJ/dgamma by forward sensitivities (one direction per design entry)."""
        if self._forward is None:
            g = ca.MX.sym("gamma", self.n_design)
            fwd = self.cost.forward(self.n_design)
            self._forward = ca.Function(
                "J_fwd", [g], [fwd(g, self.cost(g), ca.DM.eye(self.n_design)).T]
            )
        return self._forward(gamma)

    def initial_state(self) -> np.ndarray:
        """The scaled state at t = 0 (`initial_state`), the beam at eta0, eta_rate0."""
        p = self.p
        eta, eta_dot = [*p["eta0"], *p["eta0_out"]], [*p["eta_rate0"], *p["eta_rate0_out"]]
        return initial_state(p, eta, eta_dot, self.scales)

    def beam_parameters(self, xi):
        """The ODE's beam parameters [beam_v, beam_w] of areas xi (MX or numbers)."""
        return ca.vertcat(self.points_v(self.modes_v(xi), xi), self.points_w(self.modes_w(xi), xi))

    def objective(self, gamma, final_state: bool = False):
        """J as a CasADi MX expression of `gamma` `(n_sections + 4,)` (and the scaled final
        state with `final_state`)."""
        p, n = self.p, self.n_sections
        xi, gains = gamma[:n], gamma[n:]
        beam_mass = p["density"] * p["area_ref"] * p["beam_length"] / n * ca.sum1(xi)
        z0 = self.initial_state()
        j, z = flown_cost(
            p, self._integrator, z0, self.scales, self.beam_parameters(xi), gains, beam_mass
        )
        return (j, z) if final_state else j
