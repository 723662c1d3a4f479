"""The CasADi peer's equations of motion: Kane's equations in inertial Cartesian hub
coordinates (r, psi, eta), every partial velocity and convective acceleration by CasADi's
symbolic differentiation of the point positions, the hub's acceleration taken relative to
its free fall and the exact inverse-square tidal field g(p) - g(r) summed over the
points, the rigid reference flown alongside, and the three integrands of J as states."""

from __future__ import annotations

import casadi as ca
import numpy as np

from .casadi_beam import sym_pairs

N_GAINS = 4  # G1, G2 (attitude, on the hub) and G3, G4 (tip force): the feedback law below


def _rotation(angle):
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s), ca.horzcat(s, c))


def _tidal(mu, r, d):
    """g(r + d) - g(r) for g(p) = -mu p/|p|^3, with no subtraction of O(|g|) terms."""
    p = r + d
    r2, p2 = ca.dot(r, r), ca.dot(p, p)
    r1, p1 = ca.sqrt(r2), ca.sqrt(p2)
    r_minus_p = -(2 * ca.dot(r, d) + ca.dot(d, d)) / (r1 + p1)
    inv_cube_diff = r_minus_p * (r2 + r1 * p1 + p2) / (r2 * r1 * p2 * p1)  # 1/|p|^3 - 1/|r|^3
    return -mu * (d / (p2 * p1) + r * inv_cube_diff)


def _gravity(mu, r):
    return -mu * r / ca.dot(r, r) ** 1.5


def _body(p, beam, params, x, nu):
    """The function (r, psi, eta, dpsi, deta, T, F, params) -> (a - g(r), d2psi, d2eta) of
    the hub + beam from Kane's equations, a the hub centre's inertial acceleration
    (`nu = 0`: the rigid body, no tip force)."""
    r, psi, psi_dot = ca.SX.sym("r", 2), ca.SX.sym("psi"), ca.SX.sym("psi_dot")
    eta, eta_dot = ca.SX.sym("eta", nu), ca.SX.sym("eta_dot", nu)
    torque, tip_force = ca.SX.sym("T"), ca.SX.sym("F")
    qq, uu = ca.vertcat(psi, eta), ca.vertcat(psi_dot, eta_dot)
    rot = _rotation(psi)
    positions = []  # of the points relative to the hub centre, inertial axes
    for i in range(x.size):
        big_x = p["hub_radius"] + x[i]
        big_y = 0
        if nu:
            big_x = big_x - 0.5 * ca.dot(eta, ca.mtimes(beam["G"][i], eta))
            big_y = ca.dot(beam["psi"][i], eta)
        positions.append(ca.mtimes(rot, ca.vertcat(big_x, big_y)))
    d = ca.vertcat(*positions)  # (2 points,)
    jac = ca.jacobian(d, qq)  # partial velocities, (2 points, 1 + nu)
    convective = ca.mtimes(ca.jacobian(ca.mtimes(jac, uu), qq), uu)
    m2 = ca.reshape(ca.repmat(beam["m"].T, 2, 1), -1, 1)  # m of each coordinate row
    sum_xy = ca.DM(np.kron(np.ones((1, x.size)), np.eye(2)))  # sums x rows, y rows
    tidal = ca.vertcat(*[_tidal(p["mu"], r, positions[i]) for i in range(x.size)])
    load = m2 * (tidal - convective)
    weighted = m2 * jac
    m_total = p["hub_mass"] + ca.sum1(beam["m"])
    coupling = ca.mtimes(sum_xy, weighted)  # (2, 1 + nu)
    inertia = ca.mtimes(jac.T, weighted)
    inertia[0, 0] += p["hub_inertia"]
    mass_matrix = ca.vertcat(
        ca.horzcat(m_total * ca.SX.eye(2), coupling), ca.horzcat(coupling.T, inertia)
    )
    forces = ca.vertcat(ca.mtimes(sum_xy, load), ca.mtimes(jac.T, load))
    forces[2] += torque
    if nu:
        forces[3:] = forces[3:] - beam["omega"] ** 2 * eta
        g_tip = beam["G_tip"]
        tip = ca.mtimes(
            rot,
            ca.vertcat(
                p["hub_radius"] + p["beam_length"] - 0.5 * ca.dot(eta, ca.mtimes(g_tip, eta)),
                ca.dot(beam["psi_tip"], eta),
            ),
        )
        slope = ca.dot(beam["slope_tip"], eta)
        normal = ca.mtimes(rot, ca.vertcat(-ca.sin(slope), ca.cos(slope)))
        tip_jac = ca.horzcat(ca.SX.eye(2), ca.jacobian(tip, qq))
        forces += ca.mtimes(tip_jac.T, tip_force * normal)
    inputs = [r, psi, eta, psi_dot, eta_dot, torque, tip_force, params]
    return ca.Function("kane", inputs, [ca.solve(mass_matrix, forces)])


def _attitude_rate(r, v, psi, psi_dot):
    """dTheta/dt = dpsi/dt - dPhi/dt, Phi the orbit angle of the hub centre at r (m), v (m/s)."""
    phi_dot = (r[0] * v[1] - r[1] * v[0]) / ca.dot(r, r)
    return psi_dot - phi_dot


def state_scales(p: dict, nu: int) -> np.ndarray:
    """Sizes of the state components (the absolute tolerance is atol times these): hub
    position by the orbit radius, its velocity by R0 times 1e-3 rad/s, angles 1 rad,
    attitude rates 1e-2 rad/s, modal coordinates and rates 1e-3, the cost integrals by
    1/weight (their tolerance in units of J)."""
    r0 = p["orbit_radius"]
    weights = np.array([p["w_q"], p["w_r"], p["w_s"]])
    costs = np.where(weights > 0, 1.0 / np.where(weights > 0, weights, 1.0), 1e30)
    body = [r0, r0, 1.0] + [1e-3] * nu + [1e-3 * r0, 1e-3 * r0, 1e-2] + [1e-3] * nu
    reference = [r0, r0, 1.0, 1e-3 * r0, 1e-3 * r0, 1e-2]
    return np.concatenate([body, reference, costs])


def vector_field(p: dict, nu: int, x: np.ndarray):
    """The scaled closed-loop ODE dz/dtau = duration * D^-1 f(D z) of one torque piece,
    parameters [beam points, gains, T_rb, duration]."""
    n_points = x.size
    n_pairs = len(sym_pairs(nu))
    omega = ca.SX.sym("omega", nu)
    m = ca.SX.sym("m", n_points)
    psi = ca.SX.sym("psi", nu * n_points)
    stiff = ca.SX.sym("G", n_pairs * n_points)
    psi_tip, slope_tip, g_tip = (
        ca.SX.sym("psi_tip", nu),
        ca.SX.sym("slope_tip", nu),
        ca.SX.sym("G_tip", n_pairs),
    )
    gains, t_rb, duration = ca.SX.sym("gains", N_GAINS), ca.SX.sym("T_rb"), ca.SX.sym("duration")
    params = ca.vertcat(omega, m, psi, stiff, psi_tip, slope_tip, g_tip, gains, t_rb, duration)

    def symmetric(v):
        g = ca.SX.zeros(nu, nu)
        for k, (a, b) in enumerate(sym_pairs(nu)):
            g[a, b] = g[b, a] = v[k]
        return g

    beam = {
        "omega": omega,
        "m": m,
        "psi": [psi[i * nu : (i + 1) * nu] for i in range(n_points)],
        "G": [symmetric(stiff[i * n_pairs : (i + 1) * n_pairs]) for i in range(n_points)],
        "psi_tip": psi_tip,
        "slope_tip": slope_tip,
        "G_tip": symmetric(g_tip),
    }
    scales = state_scales(p, nu)
    z = ca.SX.sym("z", scales.size)
    y = z * ca.DM(scales)
    n = 3 + nu
    r, ang, eta = y[0:2], y[2], y[3:n]
    v, ang_dot, eta_dot = y[n : n + 2], y[n + 2], y[n + 3 : 2 * n]
    ref = y[2 * n : 2 * n + 6]
    r_ref, ang_ref, v_ref, ang_ref_dot = ref[0:2], ref[2], ref[3:5], ref[5]
    # Theta - Theta_ref = (psi - psi_ref) - (Phi - Phi_ref), the orbit angles' difference
    # taken from the two positions directly (no cancellation of two ~1 rad angles).
    cross = r_ref[0] * r[1] - r_ref[1] * r[0]
    error = (ang - ang_ref) - ca.atan2(cross, ca.dot(r_ref, r))
    error_rate = _attitude_rate(r, v, ang, ang_dot) - _attitude_rate(
        r_ref, v_ref, ang_ref, ang_ref_dot
    )
    g1, g2, g3, g4 = gains[0], gains[1], gains[2], gains[3]
    torque = t_rb - g1 * error - g2 * error_rate
    force = -g3 * ca.dot(psi_tip, eta) - g4 * ca.dot(psi_tip, eta_dot)
    acc = _body(p, beam, params, x, nu)(r, ang, eta, ang_dot, eta_dot, torque, force, params)
    empty = ca.SX(0, 1)
    acc_ref = _body(p, beam, params, x, 0)(
        r_ref, ang_ref, empty, ang_ref_dot, empty, t_rb, 0, params
    )
    t_cost = torque - t_rb if p["control_cost"] == "feedback" else torque
    lever = p["hub_radius"] + p["beam_length"]
    costs = ca.vertcat(
        ca.dot(eta_dot, eta_dot) + ca.dot(omega * eta, omega * eta),
        t_cost**2 + (lever * force) ** 2,
        error**2 + error_rate**2,
    )
    rates = ca.vertcat(
        v,
        ang_dot,
        eta_dot,
        _gravity(p["mu"], r) + acc[0:2],
        acc[2:],
        v_ref,
        ang_ref_dot,
        _gravity(p["mu"], r_ref) + acc_ref[0:2],
        acc_ref[2],
        costs,
    )
    return {"x": z, "p": params, "ode": duration * rates / ca.DM(scales)}, scales
