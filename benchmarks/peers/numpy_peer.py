"""The NumPy/SciPy peer: the same model written with NumPy and SciPy, no csid_jax code.

What a user would write without csid_jax: hub position in inertial Cartesian
coordinates, gravity evaluated directly on each mass point, `scipy.linalg.eigh(K, M)`
for the modes, `scipy.integrate.solve_ivp` (DOP853) integrating piecewise between the
torque switches, and finite differences for gradients. It takes the scenario as plain
numbers (`benchmarks.peers.parameters.numbers()`, a dict); it starts at rest in the
modes and charges the feedback torque only, and refuses numbers that say otherwise.
"""

from __future__ import annotations

import numpy as np
import scipy.integrate
import scipy.linalg

N_GAINS = 4  # G1, G2 (attitude, on the hub) and G3, G4 (tip force): the feedback law below


def _check_modelled(p: dict) -> None:
    """Raise ValueError on numbers this peer does not model."""
    if any(p["eta0"]) or any(p["eta_rate0"]):
        raise ValueError(
            "The NumPy peer starts with the modes at rest: eta0 and eta_rate0 must be zero."
        )
    if p["control_cost"] != "feedback" or not p["geometric_stiffening"]:
        raise ValueError(
            "The NumPy peer models control_cost 'feedback' with geometric stiffening only."
        )


class PeerModel:
    """Beam modes and mass points of one design, then the ODE right-hand side."""

    def __init__(self, p: dict, xi: np.ndarray):
        self.p = p
        n_el = p["n_sections"] * p["elements_per_section"]
        h = p["beam_length"] / n_el
        ei = p["youngs_modulus"] * p["inertia_ref"] * np.repeat(xi, p["elements_per_section"])
        rho_a = p["density"] * p["area_ref"] * np.repeat(xi, p["elements_per_section"])
        k_e = (
            np.array(
                [
                    [12, 6 * h, -12, 6 * h],
                    [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                    [-12, -6 * h, 12, -6 * h],
                    [6 * h, 2 * h * h, -6 * h, 4 * h * h],
                ]
            )
            / h**3
        )
        m_e = (
            np.array(
                [
                    [156, 22 * h, 54, -13 * h],
                    [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                    [54, 13 * h, 156, -22 * h],
                    [-13 * h, -3 * h * h, -22 * h, 4 * h * h],
                ]
            )
            * h
            / 420
        )
        n_dof = 2 * (n_el + 1)
        K, M = np.zeros((n_dof, n_dof)), np.zeros((n_dof, n_dof))
        for e in range(n_el):
            s = slice(2 * e, 2 * e + 4)
            K[s, s] += ei[e] * k_e
            M[s, s] += rho_a[e] * m_e
        lam, vec = scipy.linalg.eigh(K[2:, 2:], M[2:, 2:], subset_by_index=[0, p["n_modes"] - 1])
        vec = vec * np.sign(vec[-2])
        self.omega = np.sqrt(lam)
        phi = np.vstack([np.zeros((2, p["n_modes"])), vec])

        def shape_fns(s):
            n = np.array(
                [
                    1 - 3 * s**2 + 2 * s**3,
                    h * (s - 2 * s**2 + s**3),
                    3 * s**2 - 2 * s**3,
                    h * (s**3 - s**2),
                ]
            )
            dn = np.array(
                [
                    (-6 * s + 6 * s**2) / h,
                    1 - 4 * s + 3 * s**2,
                    (6 * s - 6 * s**2) / h,
                    3 * s**2 - 2 * s,
                ]
            )
            return n, dn

        gx, gw = np.polynomial.legendre.leggauss(p["quadrature_points"])
        gx, gw = (gx + 1) / 2, gw / 2
        sub_x, sub_w = np.polynomial.legendre.leggauss(3)
        sub_x, sub_w = (sub_x + 1) / 2, sub_w / 2
        xs, ms, psis, gs = [], [], [], []
        g_root = np.zeros((p["n_modes"], p["n_modes"]))
        for e in range(n_el):
            pe = phi[2 * e : 2 * e + 4]

            def slope_integral(upper):
                total = np.zeros_like(g_root)
                for sx, sw in zip(sub_x * upper, sub_w * upper):
                    d = shape_fns(sx)[1] @ pe
                    total += np.outer(d, d) * sw * h
                return total

            for s, w in zip(gx, gw):
                xs.append(e * h + s * h)
                ms.append(rho_a[e] * h * w)
                psis.append(shape_fns(s)[0] @ pe)
                gs.append(g_root + slope_integral(s))
            g_root = g_root + slope_integral(1.0)
        self.x, self.m = np.array(xs), np.array(ms)
        self.psi, self.g = np.array(psis), np.array(gs)
        self.psi_tip, self.slope_tip, self.g_tip = phi[-2], phi[-1], g_root
        self.mass = self.m.sum()

    # --- kinematics in inertial axes -------------------------------------------------
    def _terms(self, r, psi, psi_dot, eta, eta_dot, x, shape, g):
        """Per point: position, Jacobian (2 x dof) and convective acceleration (inertial)."""
        c, s = np.cos(psi), np.sin(psi)
        rot = np.array([[c, -s], [s, c]])
        g_eta = g @ eta
        big_x = self.p["hub_radius"] + x - 0.5 * g_eta @ eta
        big_y = shape @ eta
        x_dot, y_dot = -(g_eta @ eta_dot), shape @ eta_dot
        local = np.stack([big_x, big_y], -1)
        pos = r + local @ rot.T
        perp = np.stack([-big_y, big_x], -1) @ rot.T  # d pos / d psi
        d_eta = np.einsum("ab,pbj->paj", rot, np.stack([-g_eta, shape], 1))
        n = len(x)
        jac = np.concatenate([np.broadcast_to(np.eye(2), (n, 2, 2)), perp[:, :, None], d_eta], -1)
        conv_local = np.stack(
            [
                -np.einsum("pij,i,j->p", g, eta_dot, eta_dot)
                - 2 * psi_dot * y_dot
                - psi_dot**2 * big_x,
                2 * psi_dot * x_dot - psi_dot**2 * big_y,
            ],
            -1,
        )
        return pos, jac, conv_local @ rot.T

    def accelerations(self, r, v, psi, psi_dot, eta, eta_dot, torque, force, rigid=False):
        p = self.p
        nu = 0 if rigid else len(self.omega)
        if rigid:
            eta = eta_dot = np.zeros(len(self.omega))
        dof = 3 + nu
        pos, jac, conv = self._terms(r, psi, psi_dot, eta, eta_dot, self.x, self.psi, self.g)
        jac = jac[:, :, :dof]
        grav = -p["mu"] * pos / np.linalg.norm(pos, axis=1, keepdims=True) ** 3
        mass = np.einsum("p,pai,paj->ij", self.m, jac, jac)
        mass[0, 0] += p["hub_mass"]
        mass[1, 1] += p["hub_mass"]
        mass[2, 2] += p["hub_inertia"]
        rhs = np.einsum("p,pai,pa->i", self.m, jac, grav - conv)
        rhs[:2] += -p["hub_mass"] * p["mu"] * r / np.linalg.norm(r) ** 3
        rhs[2] += torque
        if not rigid:
            rhs[3:] -= self.omega**2 * eta
            tpos, tjac, _ = self._terms(
                r,
                psi,
                psi_dot,
                eta,
                eta_dot,
                np.array([p["beam_length"]]),
                self.psi_tip[None],
                self.g_tip[None],
            )
            theta = self.slope_tip @ eta
            c, s = np.cos(psi), np.sin(psi)
            normal = np.array([[c, -s], [s, c]]) @ np.array([-np.sin(theta), np.cos(theta)])
            rhs += tjac[0].T @ (force * normal)
        return np.linalg.solve(mass, rhs)


def _attitude(y):
    """Theta and dTheta/dt from inertial hub position/velocity and psi."""
    x, yy, psi, vx, vy, psi_dot = y
    phi = np.arctan2(yy, x)
    phi_dot = (x * vy - yy * vx) / (x * x + yy * yy)
    return psi - phi, psi_dot - phi_dot


def peer_cost(gamma, p: dict, rtol=1e-10, atol=1e-12, return_steps=False):
    """J of design gamma `(n_sections + N_GAINS,)` (areas, then the gains G1..G4) for the scenario
    numbers `p` (a dict), by solve_ivp."""
    _check_modelled(p)
    gamma = np.asarray(gamma, dtype=float)
    if gamma.shape != (p["n_sections"] + N_GAINS,):
        raise ValueError(
            f"gamma must have shape ({p['n_sections'] + N_GAINS},): {p['n_sections']} areas, then "
            f"G1..G4, got {gamma.shape}."
        )
    xi, gains = gamma[: p["n_sections"]], gamma[p["n_sections"] :]
    model = PeerModel(p, xi)
    uniform = PeerModel(p, np.ones(p["n_sections"]))
    arm = p["hub_radius"] + uniform.x
    m_tot = p["hub_mass"] + uniform.mass
    i_star = p["hub_inertia"] + uniform.m @ arm**2 - (uniform.m @ arm) ** 2 / m_tot
    t_star = 4 * p["slew_angle"] * i_star / p["slew_time"] ** 2
    nu = len(model.omega)
    lever = p["hub_radius"] + p["beam_length"]
    g1, g2, g3, g4 = gains

    def rhs(t, y, t_rb):
        r, psi, eta = y[0:2], y[2], y[3 : 3 + nu]
        v, psi_dot, eta_dot = y[3 + nu : 5 + nu], y[5 + nu], y[6 + nu : 6 + 2 * nu]
        ref = y[6 + 2 * nu : 12 + 2 * nu]
        theta, theta_dot = _attitude(np.array([r[0], r[1], psi, v[0], v[1], psi_dot]))
        theta_r, theta_r_dot = _attitude(ref)
        err, err_dot = theta - theta_r, theta_dot - theta_r_dot
        torque = t_rb - g1 * err - g2 * err_dot
        force = -g3 * (model.psi_tip @ eta) - g4 * (model.psi_tip @ eta_dot)
        acc = model.accelerations(r, v, psi, psi_dot, eta, eta_dot, torque, force)
        acc_ref = model.accelerations(
            ref[0:2], ref[3:5], ref[2], ref[5], None, None, t_rb, 0.0, rigid=True
        )
        costs = [
            eta_dot @ eta_dot + np.sum((model.omega * eta) ** 2),
            (torque - t_rb) ** 2 + (lever * force) ** 2,
            err**2 + err_dot**2,
        ]
        return np.concatenate(
            [v, [psi_dot], eta_dot, acc[:2], [acc[2]], acc[3:], ref[3:5], [ref[5]], acc_ref, costs]
        )

    r0, n0 = p["orbit_radius"], np.sqrt(p["mu"] / p["orbit_radius"] ** 3)
    hub0 = [r0, 0.0, p["theta0"]]
    rates0 = [0.0, r0 * n0, n0 + p["theta_rate0"]]
    y = np.array(hub0 + [0.0] * nu + rates0 + [0.0] * nu + hub0 + rates0 + [0.0, 0.0, 0.0])
    scale = np.concatenate(
        [
            [r0, r0, 1.0],
            np.full(nu, 1e-3),
            [1.0, 1.0, 1e-2],
            np.full(nu, 1e-3),
            [r0, r0, 1.0, 1.0, 1.0, 1e-2],
            [1e-3, 1e-2, 1e-3],
        ]
    )
    tm = p["slew_time"]
    pieces = [(0.0, tm / 2, t_star), (tm / 2, tm, -t_star), (tm, p["t_final"], 0.0)]
    steps = 0
    for t0, t1, t_rb in pieces:
        if t1 <= t0:
            continue
        sol = scipy.integrate.solve_ivp(
            rhs, (t0, t1), y, method="DOP853", rtol=rtol, atol=atol * scale, args=(t_rb,)
        )
        if not sol.success:
            raise RuntimeError(f"peer solve failed: {sol.message}")
        y, steps = sol.y[:, -1], steps + sol.t.size - 1
    q_int, r_int, s_int = y[-3:]
    j = p["mass_weight"] * model.mass + 0.5 * (
        p["w_q"] * q_int + p["w_r"] * r_int + p["w_s"] * s_int
    )
    return (j, steps) if return_steps else j


def peer_fd_gradient(gamma, p: dict, rel_step=1e-5, **kwargs):
    """Central-difference gradient of the peer's J (two solves per design entry)."""
    gamma = np.asarray(gamma, dtype=float)
    grad = np.zeros_like(gamma)
    for i in range(gamma.size):
        h = rel_step * max(abs(gamma[i]), 1e-2)
        up, down = gamma.copy(), gamma.copy()
        up[i] += h
        down[i] -= h
        grad[i] = (peer_cost(up, p, **kwargs) - peer_cost(down, p, **kwargs)) / (2 * h)
    return grad
