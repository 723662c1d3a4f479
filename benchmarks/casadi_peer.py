"""The peer a practitioner would pick instead: the same model in CasADi, side by side.

    python -m benchmarks.casadi_peer [--quick] [--cases 1,3,5] [--json PATH]

The model is written here a second time, independently of csid_jax, as an engineer in
optimal control would write it with CasADi:

- **Beam:** the same Hermite finite elements assembled with NumPy, the modes by
    `scipy.linalg.eigh(K, M)` (all of them), and their derivatives with respect to the
    section areas by the classical modal expansion (Fox and Kapoor), wrapped as a CasADi
    `Callback` with a Jacobian. The mass points (4 Gauss points per element), their mode
    shapes and foreshortening matrices G(x) are CasADi expressions of the modes.
- **Equations of motion:** Kane's equations in inertial Cartesian hub coordinates
    (r, psi, eta), every partial velocity and convective acceleration by CasADi's symbolic
    differentiation of the point positions, the hub's acceleration taken relative to its
    free fall and the exact inverse-square tidal field g(p) - g(r) summed over the
    points, the rigid reference flown alongside, and the three integrands of J as states.
    Nothing is taken from csid_jax but the scenario's numbers.
- **Integrator:** CVODES (Adams, functional iteration: the problem is not stiff; BDF with
    Newton is measured too) at csid_jax's rtol and atol, each state scaled by the same
    kind of size csid_jax's `state_scales` uses, in three pieces between the torque
    switches. CasADi's fixed-step RK4 (`rk`) is measured beside it.
- **Gradients:** CasADi's reverse mode through CVODES (adjoint sensitivities, CVODES's
    checkpointed backward solve), and its forward mode (forward sensitivities).
- **Optimizers:** IPOPT with the limited-memory Hessian, the box as bounds and the mass
    equality as a linear constraint, over the same variables z = [xi, log G] as csid_jax,
    on (a) CasADi's own J and adjoint gradient, and (b) csid_jax's J and reverse gradient
    through a CasADi `Callback` (a candidate default optimizer). csid_jax's default
    optimizer runs beside them.

JSON: `nominal.{casadi_J, csid_J, J_rel_diff, casadi_J_s, csid_J_s, casadi_grad_s, csid_grad_s,
grad_rel_diff, casadi_setup_s, ...}` and `cases.<id>.{casadi_ipopt, csid_default,
csid_ipopt}.{iterations, evaluations, wall_s, Jf, ...}`.
"""

from __future__ import annotations

import argparse
import math
import time

import casadi as ca
import numpy as np
import scipy.linalg

_NUMBERS = [
    "mu", "orbit_radius", "hub_mass", "hub_inertia", "hub_radius", "beam_length", "area_ref", "density",
    "youngs_modulus", "inertia_ref", "theta0", "theta_rate0", "slew_angle", "slew_time", "t_final",
    "mass_weight", "w_q", "w_r", "w_s", "rtol", "atol",
]


def scenario_numbers(scenario) -> dict:
    """Plain numbers of a csid_jax.Scenario: all the peer takes from csid_jax."""
    if not scenario.geometric_stiffening:
        raise ValueError("The peer models geometric stiffening; use a scenario that keeps it.")
    out = {name: float(getattr(scenario, name)) for name in _NUMBERS}
    out.update(
        n_sections=scenario.n_sections,
        per_section=scenario.elements_per_section,
        n_modes=scenario.n_modes,
        quadrature_points=scenario.quadrature_points,
        control_cost=scenario.control_cost,
        eta0=np.asarray(scenario.eta0, dtype=float).tolist(),
        eta_rate0=np.asarray(scenario.eta_rate0, dtype=float).tolist(),
    )
    return out


# ---------------------------------------------------------------------------------------
# The beam: finite elements, modes and their derivatives (NumPy / SciPy).


def _hermite(s, h):
    """Cubic Hermite shape functions on [0, 1] and their x-derivatives, element length h."""
    n = np.array([1 - 3 * s**2 + 2 * s**3, h * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3, h * (s**3 - s**2)])
    dn = np.array([(-6 * s + 6 * s**2) / h, 1 - 4 * s + 3 * s**2, (6 * s - 6 * s**2) / h, 3 * s**2 - 2 * s])
    return n, dn


class BeamFEA:
    """Clamped-free Euler-Bernoulli beam of `n_sections` uniform sections: K(xi) and M(xi)
    are linear in the area ratios xi, so dK/dxi_i, dM/dxi_i are the sections' own
    assembled matrices."""

    def __init__(self, p: dict):
        self.n_sections, self.n_modes = p["n_sections"], p["n_modes"]
        self.n_elements = p["n_sections"] * p["per_section"]
        self.h = h = p["beam_length"] / self.n_elements
        self.section = np.repeat(np.arange(self.n_sections), p["per_section"])
        k_e = np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                        [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]]) / h**3
        m_e = np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                        [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]]) * h / 420
        n_dof = 2 * (self.n_elements + 1)
        d_k = np.zeros((self.n_sections, n_dof, n_dof))
        d_m = np.zeros_like(d_k)
        for e in range(self.n_elements):
            block = slice(2 * e, 2 * e + 4)
            d_k[self.section[e], block, block] += p["youngs_modulus"] * p["inertia_ref"] * k_e
            d_m[self.section[e], block, block] += p["density"] * p["area_ref"] * m_e
        self.d_k, self.d_m = d_k[:, 2:, 2:], d_m[:, 2:, 2:]  # root clamped
        self.n_free = n_dof - 2

    def _eig(self, xi):
        xi = np.asarray(xi, dtype=float)
        # M phi = (1/lam) K phi: Cholesky of K, so the lowest modes are the best-resolved
        # (largest) eigenvalues; eigh(K, M) would resolve the fundamental only relative
        # to the mesh's highest eigenvalue (~1e-9 here).
        compliance, phi = scipy.linalg.eigh(np.tensordot(xi, self.d_m, 1), np.tensordot(xi, self.d_k, 1))
        lam, phi = 1.0 / compliance[::-1], phi[:, ::-1] / np.sqrt(compliance[::-1])  # M-normalised
        return lam, phi * np.sign(phi[-2])  # positive tip deflection

    def mode_vector(self, xi) -> np.ndarray:
        """[lambda_1..nu, vec(phi) column by column] of the lowest `n_modes` modes."""
        lam, phi = self._eig(xi)
        nu = self.n_modes
        return np.concatenate([lam[:nu], phi[:, :nu].ravel(order="F")])

    def mode_jacobian(self, xi) -> np.ndarray:
        """d mode_vector / d xi, `(nu + n_free nu, n_sections)`: for M-normalised modes,
        d lam_j = phi_j^T A phi_j and d phi_j = sum_{k != j} phi_k (phi_k^T A phi_j) /
        (lam_j - lam_k) - 1/2 (phi_j^T dM phi_j) phi_j, A = dK - lam_j dM (all modes kept)."""
        lam, phi = self._eig(xi)
        nu = self.n_modes
        d_lam = np.zeros((nu, self.n_sections))
        d_phi = np.zeros((self.n_free, nu, self.n_sections))
        k_modal = np.einsum("ak,iab,bl->ikl", phi, self.d_k, phi)  # phi^T dK_i phi
        m_modal = np.einsum("ak,iab,bl->ikl", phi, self.d_m, phi)
        for j in range(nu):
            coupling = k_modal[:, :, j] - lam[j] * m_modal[:, :, j]  # (sections, all modes)
            d_lam[j] = coupling[:, j]
            gap = lam[j] - lam
            gap[j] = 1.0
            coefficients = coupling / gap
            coefficients[:, j] = -0.5 * m_modal[:, j, j]
            d_phi[:, j] = phi @ coefficients.T
        return np.concatenate([d_lam, d_phi.transpose(1, 0, 2).reshape(-1, self.n_sections)])


class _Modes(ca.Callback):
    """xi -> mode vector, with its Jacobian: the eigensolve as a CasADi function."""

    def __init__(self, fea: BeamFEA, name: str = "modes"):
        ca.Callback.__init__(self)
        self.fea = fea
        self.n_out = fea.n_modes * (1 + fea.n_free)
        self.construct(name, {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.fea.n_sections, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.n_out, 1)

    def eval(self, arg):
        return [ca.DM(self.fea.mode_vector(np.asarray(arg[0]).ravel()))]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _ModesJacobian(self.fea, self.n_out, name, inames, onames, opts)
        return self._jacobian


class _Jacobian(ca.Callback):
    """The Jacobian function CasADi asks a one-input, one-output `Callback` for: inputs
    (the input, the unused nominal output), one output; subclasses give sparsity and eval."""

    def __init__(self, name, inames, onames, opts):
        ca.Callback.__init__(self)
        self._inames, self._onames = inames, onames
        self.construct(name, opts)

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return self._inames[i]

    def get_name_out(self, i):
        return self._onames[i]


class _ModesJacobian(_Jacobian):
    def __init__(self, fea, n_out, name, inames, onames, opts):
        self.fea, self.n_out = fea, n_out
        super().__init__(name, inames, onames, opts)

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.fea.n_sections if i == 0 else self.n_out, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.n_out, self.fea.n_sections)

    def eval(self, arg):
        return [ca.DM(self.fea.mode_jacobian(np.asarray(arg[0]).ravel()))]


# ---------------------------------------------------------------------------------------
# Mass points of the beam: symbolic in the modes.


def _sym_pairs(nu):
    return [(a, b) for a in range(nu) for b in range(a, nu)]


def _point_data(p: dict, fea: BeamFEA):
    """`(function, x)`: the CasADi function (mode vector, xi) -> the ODE's beam parameters
    [omega, m, psi, G (upper triangle), tip psi, tip slope, tip G] and the points'
    undeformed distances x from the root (m). G(x) = int_0^x psi'^T psi' is integrated
    exactly (3-point Gauss on each partial element)."""
    nu, h = fea.n_modes, fea.h
    vec = ca.SX.sym("modes", nu * (1 + fea.n_free))
    xi = ca.SX.sym("xi", fea.n_sections)
    phi = ca.vertcat(ca.SX.zeros(2, nu), ca.reshape(vec[nu:], fea.n_free, nu))
    gx, gw = np.polynomial.legendre.leggauss(p["quadrature_points"])
    gx, gw = (gx + 1) / 2, gw / 2
    sx, sw = np.polynomial.legendre.leggauss(3)
    sx, sw = (sx + 1) / 2, sw / 2
    pairs = _sym_pairs(nu)

    def slope_integral(pe, upper):
        total = ca.SX.zeros(nu, nu)
        for s, w in zip(sx * upper, sw * upper):
            d = ca.mtimes(_hermite(s, h)[1][None, :], pe)  # (1, nu)
            total += ca.mtimes(d.T, d) * (w * h)
        return total

    xs, masses, shapes, stiff = [], [], [], []
    g_root = ca.SX.zeros(nu, nu)
    for e in range(fea.n_elements):
        pe = phi[2 * e : 2 * e + 4, :]
        for s, w in zip(gx, gw):
            xs.append((e + s) * h)
            masses.append(p["density"] * p["area_ref"] * xi[fea.section[e]] * h * w)
            shapes.append(ca.mtimes(_hermite(s, h)[0][None, :], pe).T)
            g = g_root + slope_integral(pe, s)
            stiff.append(ca.vertcat(*[g[a, b] for a, b in pairs]))
        g_root = g_root + slope_integral(pe, 1.0)
    tip = phi[-2, :].T, phi[-1, :].T, ca.vertcat(*[g_root[a, b] for a, b in pairs])
    out = ca.vertcat(ca.sqrt(vec[:nu]), *masses, *shapes, *stiff, *tip)
    return ca.Function("beam_points", [vec, xi], [out]), np.array(xs)


# ---------------------------------------------------------------------------------------
# Equations of motion (Kane's method, CasADi symbolic derivatives).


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
    mass_matrix = ca.vertcat(ca.horzcat(m_total * ca.SX.eye(2), coupling), ca.horzcat(coupling.T, inertia))
    forces = ca.vertcat(ca.mtimes(sum_xy, load), ca.mtimes(jac.T, load))
    forces[2] += torque
    if nu:
        forces[3:] = forces[3:] - beam["omega"] ** 2 * eta
        g_tip = beam["G_tip"]
        tip = ca.mtimes(rot, ca.vertcat(p["hub_radius"] + p["beam_length"] - 0.5 * ca.dot(eta, ca.mtimes(g_tip, eta)),
                                        ca.dot(beam["psi_tip"], eta)))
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


def _state_scales(p: dict, nu: int) -> np.ndarray:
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


def _vector_field(p: dict, nu: int, x: np.ndarray):
    """The scaled closed-loop ODE dz/dtau = duration * D^-1 f(D z) of one torque piece,
    parameters [beam points, gains, T_rb, duration]."""
    n_points = x.size
    n_pairs = len(_sym_pairs(nu))
    omega = ca.SX.sym("omega", nu)
    m = ca.SX.sym("m", n_points)
    psi = ca.SX.sym("psi", nu * n_points)
    stiff = ca.SX.sym("G", n_pairs * n_points)
    psi_tip, slope_tip, g_tip = ca.SX.sym("psi_tip", nu), ca.SX.sym("slope_tip", nu), ca.SX.sym("G_tip", n_pairs)
    gains, t_rb, duration = ca.SX.sym("gains", 4), ca.SX.sym("T_rb"), ca.SX.sym("duration")
    params = ca.vertcat(omega, m, psi, stiff, psi_tip, slope_tip, g_tip, gains, t_rb, duration)

    def symmetric(v):
        g = ca.SX.zeros(nu, nu)
        for k, (a, b) in enumerate(_sym_pairs(nu)):
            g[a, b] = g[b, a] = v[k]
        return g

    beam = {
        "omega": omega, "m": m,
        "psi": [psi[i * nu : (i + 1) * nu] for i in range(n_points)],
        "G": [symmetric(stiff[i * n_pairs : (i + 1) * n_pairs]) for i in range(n_points)],
        "psi_tip": psi_tip, "slope_tip": slope_tip, "G_tip": symmetric(g_tip),
    }
    scales = _state_scales(p, nu)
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
    error_rate = _attitude_rate(r, v, ang, ang_dot) - _attitude_rate(r_ref, v_ref, ang_ref, ang_ref_dot)
    g1, g2, g3, g4 = gains[0], gains[1], gains[2], gains[3]
    torque = t_rb - g1 * error - g2 * error_rate
    force = -g3 * ca.dot(psi_tip, eta) - g4 * ca.dot(psi_tip, eta_dot)
    acc = _body(p, beam, params, x, nu)(r, ang, eta, ang_dot, eta_dot, torque, force, params)
    empty = ca.SX(0, 1)
    acc_ref = _body(p, beam, params, x, 0)(r_ref, ang_ref, empty, ang_ref_dot, empty, t_rb, 0, params)
    t_cost = torque - t_rb if p["control_cost"] == "feedback" else torque
    lever = p["hub_radius"] + p["beam_length"]
    costs = ca.vertcat(
        ca.dot(eta_dot, eta_dot) + ca.dot(omega * eta, omega * eta),
        t_cost**2 + (lever * force) ** 2,
        error**2 + error_rate**2,
    )
    rates = ca.vertcat(
        v, ang_dot, eta_dot, _gravity(p["mu"], r) + acc[0:2], acc[2:],
        v_ref, ang_ref_dot, _gravity(p["mu"], r_ref) + acc_ref[0:2], acc_ref[2],
        costs,
    )
    return {"x": z, "p": params, "ode": duration * rates / ca.DM(scales)}, scales


# ---------------------------------------------------------------------------------------
# J(gamma) and its derivatives.

_CVODES_METHODS = {
    "adams": {"linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"},
    "bdf": {"linear_multistep_method": "bdf", "nonlinear_solver_iteration": "newton"},
}


class CasadiPeer:
    """J(gamma) of the scenario numbers `p` (`scenario_numbers`) as CasADi functions.

    `method`: `"adams"` or `"bdf"` (CVODES at `p`'s rtol, atol), or `"rk"` (fixed-step
    RK4, `rk_steps_per_second` steps per second of simulated time). Attributes after
    construction: `cost` (gamma -> J), `value_and_grad` (reverse mode: adjoint
    sensitivities), `forward_gradient` (forward sensitivities, 14 directions), and the
    symbolic `objective(gamma_mx)` for building NLPs.
    """

    def __init__(self, p: dict, *, method: str = "adams", rk_steps_per_second: float = 50.0,
                 max_num_steps: int = 100_000):
        if method not in (*_CVODES_METHODS, "rk"):
            raise ValueError(f"method must be one of {[*_CVODES_METHODS, 'rk']}, got {method!r}.")
        self.p, self.method = p, method
        self.fea = BeamFEA(p)
        nu, n = self.fea.n_modes, self.fea.n_sections
        self.n_design = n + 4
        self.modes = _Modes(self.fea)
        self.points, x = _point_data(p, self.fea)
        dae, self.scales = _vector_field(p, nu, x)
        self._dae = dae
        t_m, t_f = p["slew_time"], p["t_final"]
        self.pieces = [(0.5 * t_m, 1.0), (0.5 * t_m, -1.0)] + ([(t_f - t_m, 0.0)] if t_f > t_m else [])
        if method == "rk":
            self._integrators = [
                ca.integrator(f"rk{i}", "rk", dae, 0.0, 1.0,
                              {"number_of_finite_elements": max(1, math.ceil(rk_steps_per_second * length))})
                for i, (length, _) in enumerate(self.pieces)
            ]
        else:
            opts = {"abstol": p["atol"], "reltol": p["rtol"], "max_num_steps": max_num_steps,
                    **_CVODES_METHODS[method]}
            self._integrators = [ca.integrator("cvodes", "cvodes", dae, 0.0, 1.0, opts)] * len(self.pieces)
        gamma = ca.MX.sym("gamma", self.n_design)
        self._gamma = gamma
        j = self.objective(gamma)
        self.cost = ca.Function("J", [gamma], [j])
        self.value_and_grad = ca.Function("J_grad", [gamma], [j, ca.gradient(j, gamma)])
        # Forward mode: 14 forward-sensitivity directions through CVODES.
        self._forward = self.cost.forward(self.n_design)
        self.forward_gradient = ca.Function(
            "J_fwd", [gamma], [self._forward(gamma, j, ca.DM.eye(self.n_design)).T]
        )

    def initial_state(self) -> np.ndarray:
        p = self.p
        r0 = p["orbit_radius"]
        n0 = math.sqrt(p["mu"] / r0**3)
        body = [r0, 0.0, p["theta0"], *p["eta0"], 0.0, r0 * n0, n0 + p["theta_rate0"], *p["eta_rate0"]]
        reference = [r0, 0.0, p["theta0"], 0.0, r0 * n0, n0 + p["theta_rate0"]]
        return np.array(body + reference + [0.0, 0.0, 0.0]) / self.scales

    def torque_amplitude(self) -> float:
        """T* = 4 dTheta I*/t_m^2 with I* of the nominal uniform rigid spacecraft about its
        mass centre (N m)."""
        p = self.p
        m_b, r_h, length = p["density"] * p["area_ref"] * p["beam_length"], p["hub_radius"], p["beam_length"]
        first, second = m_b * (r_h + length / 2), m_b * (r_h**2 + r_h * length + length**2 / 3)
        inertia = p["hub_inertia"] + second - first**2 / (p["hub_mass"] + m_b)
        return 4 * p["slew_angle"] * inertia / p["slew_time"] ** 2

    def objective(self, gamma):
        """J as a CasADi MX expression of the design `gamma` (MX, `(n_sections + 4,)`)."""
        p, n = self.p, self.fea.n_sections
        xi, gains = gamma[:n], gamma[n:]
        beam = self.points(self.modes(xi), xi)
        z = ca.DM(self.initial_state())
        amplitude = self.torque_amplitude()
        for integrate, (length, sign) in zip(self._integrators, self.pieces):
            z = integrate(x0=z, p=ca.vertcat(beam, gains, sign * amplitude, length))["xf"]
        integrals = z[-3:] * ca.DM(self.scales[-3:])
        beam_mass = p["density"] * p["area_ref"] * p["beam_length"] / n * ca.sum1(xi)
        return p["mass_weight"] * beam_mass + 0.5 * (
            p["w_q"] * integrals[0] + p["w_r"] * integrals[1] + p["w_s"] * integrals[2]
        )


# ---------------------------------------------------------------------------------------
# IPOPT on the study's cases.


class _IterationLog(ca.Callback):
    """IPOPT's iterates as they come: (seconds since `start`, J) per iteration."""

    def __init__(self, nx: int, ng: int):
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.start, self.log = time.perf_counter(), []
        self.construct("iterations", {})

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        self.log.append((time.perf_counter() - self.start, float(arg[1])))
        return [0]


class _CsidObjective(ca.Callback):
    """csid_jax's J(z) as a CasADi function, its gradient as the Jacobian: IPOPT driven
    by csid_jax. Evaluations go through a `csid_jax.Problem` (counted; a failed
    simulation is +inf) and the last gradient's J is reused."""

    def __init__(self, problem, n: int):
        ca.Callback.__init__(self)
        self.problem, self.n, self.cache = problem, n, {}
        self.construct("csid_J", {})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.n, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.scalar()

    def value_and_grad(self, z):
        key = z.tobytes()
        if key not in self.cache:
            self.cache = {key: self.problem.value_and_grad(z)}
        return self.cache[key]

    def eval(self, arg):
        z = np.asarray(arg[0], dtype=float).ravel()
        cached = self.cache.get(z.tobytes())
        return [cached[0] if cached is not None else self.problem.value(z)]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._gradient = _CsidGradient(self, name, inames, onames, opts)
        return self._gradient


class _CsidGradient(_Jacobian):
    def __init__(self, objective, name, inames, onames, opts):
        self.objective = objective
        super().__init__(name, inames, onames, opts)

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.objective.n, 1) if i == 0 else ca.Sparsity.scalar()

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self.objective.n)

    def eval(self, arg):
        f, g = self.objective.value_and_grad(np.asarray(arg[0], dtype=float).ravel())
        return [ca.DM(np.where(np.isfinite(g), g, 0.0)).T if math.isfinite(f) else ca.DM.nan(1, self.objective.n)]


def ipopt(objective, z0, constraint, n_sections: int, *, tol: float, max_iter: int, max_wall: float | None = None) -> dict:
    """IPOPT (limited-memory Hessian) on min objective(z), z = [xi, log G], with the
    constraint set's bounds on xi and its mass equality sum(xi) = sum(xi_0) as a linear
    constraint. `objective`: z (MX) -> J (MX); `max_wall`: IPOPT's wall-time limit, s."""
    n = z0.size
    z = ca.MX.sym("z", n)
    lower, upper = (float(b) for b in constraint.bounds())
    lbx = np.concatenate([np.full(n_sections, lower), np.full(n - n_sections, -np.inf)])
    ubx = np.concatenate([np.full(n_sections, upper), np.full(n - n_sections, np.inf)])
    nlp, bounds = {"x": z, "f": objective(z)}, {}
    if constraint.mass_fixed:
        nlp["g"] = ca.sum1(z[:n_sections])
        bounds = {"lbg": float(constraint.area_sum), "ubg": float(constraint.area_sum)}
    log = _IterationLog(n, 1 if constraint.mass_fixed else 0)
    solver = ca.nlpsol("ipopt", "ipopt", nlp, {
        "ipopt.hessian_approximation": "limited-memory",
        "ipopt.tol": tol,
        "ipopt.max_iter": max_iter,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "iteration_callback": log,
    })
    log.start = start = time.perf_counter()
    solution = solver(x0=z0, lbx=lbx, ubx=ubx, **bounds)
    wall = time.perf_counter() - start
    stats = solver.stats()
    return {
        "z": np.asarray(solution["x"]).ravel(),
        "iterations": int(stats["iter_count"]),
        "objective_calls": int(stats.get("n_call_nlp_f", 0)),
        "gradient_calls": int(stats.get("n_call_nlp_grad_f", 0)),
        "wall_s": wall,
        "stop": stats["return_status"],
        "trace": log.log,
    }


def _csid_default(case, max_iter: int, gtol: float, max_steps: int) -> dict:
    import csid_jax as cj
    from benchmarks.optimizers import _problem

    problem, z0 = _problem(case.case_id, max_steps)
    optimizer = cj.OPTIMIZERS[case.default_optimizer]()
    optimizer.evaluate(problem, problem.project(z0))  # compile what it evaluates first
    problem.value(problem.project(z0))
    problem.n_values = problem.n_gradients = problem.n_failures = 0
    start = time.perf_counter()
    record = cj.minimize(problem, optimizer, z0, max_iter=max_iter, gtol=gtol)
    wall = time.perf_counter() - start
    return {
        "method": case.default_optimizer,
        "z": np.array(record["history"][-1]["z"]),
        "iterations": record["iteration"],
        "objective_calls": record["n_values"],
        "gradient_calls": record["n_gradients"],
        "wall_s": wall,
        "stop": str(record["reason"]),
        "trace": [(h["time"], h["f"]) for h in record["history"]],
    }


def _csid_ipopt(case, tol: float, max_iter: int, max_steps: int) -> dict:
    from benchmarks.optimizers import _problem

    problem, z0 = _problem(case.case_id, max_steps)
    z0 = problem.project(z0)
    problem.value_and_grad(z0)  # compile first
    problem.value(z0)
    problem.n_values = problem.n_gradients = problem.n_failures = 0
    objective = _CsidObjective(problem, z0.size)
    out = ipopt(objective, z0, problem.constraint, problem.n_sections, tol=tol, max_iter=max_iter)
    out.update(objective_calls=problem.n_values, gradient_calls=problem.n_gradients)
    return out


def _casadi_ipopt(case, tol: float, max_iter: int, max_steps: int, max_wall: float | None = None) -> dict:
    import csid_jax as cj

    scenario = case.scenario(max_steps=max_steps)
    gamma0 = np.asarray(case.initial_design({}))
    peer = CasadiPeer(scenario_numbers(scenario), max_num_steps=max_steps)
    n = scenario.n_sections

    def objective(z):
        return peer.objective(ca.vertcat(z[:n], ca.exp(z[n:])))

    constraint = case.constraint(gamma0)
    return ipopt(objective, cj.to_scaled(gamma0, n), constraint, n, tol=tol, max_iter=max_iter, max_wall=max_wall)


METHODS = ("csid_default", "csid_ipopt", "casadi_ipopt")


def optimize_case(
    case_id: str,
    *,
    tol: float,
    max_iter: int,
    gtol: float,
    max_steps: int,
    casadi_max_wall: float | None = None,
    methods: tuple[str, ...] | None = None,
) -> dict:
    """The three optimizations of one case, each final design measured by csid_jax
    (J and the projected-gradient norm |P(z - g) - z|_inf, the common yardstick)."""
    from benchmarks.optimizers import _problem
    from experiments.cases import get_case

    case = get_case(case_id)
    methods = methods or METHODS
    make = {
        "csid_default": lambda: _csid_default(case, max_iter, gtol, max_steps),
        "csid_ipopt": lambda: _csid_ipopt(case, tol, max_iter, max_steps),
        "casadi_ipopt": lambda: _casadi_ipopt(case, tol, max_iter, max_steps, casadi_max_wall),
    }
    runs = {name: make[name]() for name in methods}
    problem, _ = _problem(case_id, max_steps)
    for run in runs.values():
        z = problem.project(run.pop("z"))
        f, g = problem.value_and_grad(z)
        run.update(Jf=f, pg_norm=problem.projected_gradient_norm(z, g), evaluations=run["objective_calls"] + run["gradient_calls"])
    best = min(run["Jf"] for run in runs.values())
    for run in runs.values():
        # Time to the best J any method found, to 1e-6 relative: the three stop on
        # different tests, so their own stops are not comparable.
        reached = [t for t, f in run.pop("trace") if f <= best * (1 + 1e-6)]
        run["time_to_best_s"] = reached[0] if reached else None
    return runs


# ---------------------------------------------------------------------------------------
# Side by side.


def _best(fn, repeats: int) -> float:
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - start)
    return best


def _rel(a, b) -> float:
    """|a - b|_inf / |b|_inf."""
    a, b = np.atleast_1d(np.asarray(a, dtype=float)), np.atleast_1d(np.asarray(b, dtype=float))
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def random_design(seed: int = 3) -> np.ndarray:
    """Areas uniform in [0.5, 1.5], gains the Table 2 gains times e^U(-1, 1)."""
    import csid_jax as cj

    rng = np.random.default_rng(seed)
    gains = np.asarray(cj.initial_design("uniform"))[10:] * np.exp(rng.uniform(-1, 1, 4))
    return np.concatenate([rng.uniform(0.5, 1.5, 10), gains])


def nominal(repeats: int = 3) -> dict:
    """J and gradient, time and agreement, of CasADi and csid_jax at the nominal scenario
    (uniform design) and the agreement at a random design."""
    import equinox as eqx
    import jax

    import csid_jax as cj
    from benchmarks._timing import best_time, compile_time

    scenario = cj.Scenario()
    p = scenario_numbers(scenario)
    gamma = np.asarray(cj.initial_design("uniform"))
    value = eqx.filter_jit(cj.performance_index)
    grad = eqx.filter_jit(jax.grad(cj.performance_index))
    out = {"csid_compile_J_s": compile_time(value, gamma, scenario),
           "csid_compile_grad_s": compile_time(grad, gamma, scenario)}
    out["csid_J"] = float(value(gamma, scenario))
    csid_grad = np.asarray(grad(gamma, scenario))
    out["csid_J_s"] = best_time(value, gamma, scenario, repeats=5)
    out["csid_grad_s"] = best_time(grad, gamma, scenario, repeats=repeats)

    start = time.perf_counter()
    peer = CasadiPeer(p)
    out["casadi_construct_s"] = time.perf_counter() - start
    start = time.perf_counter()
    out["casadi_J"] = float(peer.cost(gamma))
    j_first = time.perf_counter() - start
    start = time.perf_counter()
    j, g = peer.value_and_grad(gamma)
    grad_first = time.perf_counter() - start
    casadi_grad = np.asarray(g).ravel()
    out["casadi_J_s"] = _best(lambda: peer.cost(gamma), repeats)
    out["casadi_grad_s"] = _best(lambda: peer.value_and_grad(gamma), max(1, repeats - 1))
    # Setup: construction plus what the first J and gradient cost beyond a warm call.
    out["casadi_setup_s"] = (out["casadi_construct_s"] + max(0.0, j_first - out["casadi_J_s"])
                             + max(0.0, grad_first - out["casadi_grad_s"]))
    start = time.perf_counter()
    forward = np.asarray(peer.forward_gradient(gamma)).ravel()
    out["casadi_forward_grad_s"] = time.perf_counter() - start
    out["J_rel_diff"] = abs(out["casadi_J"] - out["csid_J"]) / abs(out["csid_J"])
    out["grad_rel_diff"] = _rel(casadi_grad, csid_grad)
    out["forward_grad_rel_diff"] = _rel(forward, csid_grad)
    out["grad_max_component_rel_diff"] = float(np.max(np.abs(casadi_grad - csid_grad) / np.abs(csid_grad)))
    out["casadi_gradient"], out["csid_gradient"] = casadi_grad.tolist(), csid_grad.tolist()
    out["csid_grad_over_casadi_grad"] = out["csid_grad_s"] / out["casadi_grad_s"]
    out["csid_J_over_casadi_J"] = out["csid_J_s"] / out["casadi_J_s"]

    other = random_design()
    j_other, g_other = peer.value_and_grad(other)
    out["random_J_rel_diff"] = abs(float(j_other) - float(value(other, scenario))) / abs(float(value(other, scenario)))
    out["random_grad_rel_diff"] = _rel(np.asarray(g_other).ravel(), np.asarray(grad(other, scenario)))

    bdf = CasadiPeer(p, method="bdf")
    bdf.cost(gamma)
    out["casadi_bdf_J_s"] = _best(lambda: bdf.cost(gamma), repeats)
    out["casadi_bdf_J_rel_diff"] = abs(float(bdf.cost(gamma)) - out["csid_J"]) / out["csid_J"]
    for rate in (25, 50):
        rk = CasadiPeer(p, method="rk", rk_steps_per_second=rate)
        rk.cost(gamma)
        out[f"casadi_rk4_{rate}_J_s"] = _best(lambda: rk.cost(gamma), max(1, repeats - 1))
        out[f"casadi_rk4_{rate}_J_rel_diff"] = abs(float(rk.cost(gamma)) - out["csid_J"]) / out["csid_J"]
    return out


def _print_nominal(n: dict) -> None:
    print("| quantity | CasADi (CVODES Adams, SX) | csid_jax | csid_jax / CasADi |")
    print("|---|---|---|---|")
    print(f"| J (s) | {n['casadi_J_s']:.3f} | {n['csid_J_s']:.4f} | {n['csid_J_over_casadi_J']:.3f} |")
    print(f"| gradient, reverse (s) | {n['casadi_grad_s']:.2f} | {n['csid_grad_s']:.3f} | {n['csid_grad_over_casadi_grad']:.3f} |")
    print(f"| gradient, forward (s) | {n['casadi_forward_grad_s']:.1f} | | |")
    print(f"| setup / compile (s) | {n['casadi_setup_s']:.1f} | {n['csid_compile_J_s']:.1f} + {n['csid_compile_grad_s']:.1f} | |")
    print(f"| J | {n['casadi_J']:.10f} | {n['csid_J']:.10f} | rel. diff {n['J_rel_diff']:.1e} |")
    print(f"| gradient rel. diff (inf norm) | reverse {n['grad_rel_diff']:.1e}, forward {n['forward_grad_rel_diff']:.1e} | | |")
    print(f"| random design: J, gradient rel. diff | {n['random_J_rel_diff']:.1e}, {n['random_grad_rel_diff']:.1e} | | |")
    print(f"| CasADi CVODES BDF J (s) | {n['casadi_bdf_J_s']:.3f} (rel. diff {n['casadi_bdf_J_rel_diff']:.1e}) | | |")
    for rate in (25, 50):
        print(f"| CasADi RK4, {rate} steps/s, J (s) | {n[f'casadi_rk4_{rate}_J_s']:.3f} "
              f"(rel. diff {n[f'casadi_rk4_{rate}_J_rel_diff']:.1e}) | | |")


def make_parser() -> argparse.ArgumentParser:
    from benchmarks._timing import add_runtime_argument, count, real

    parser = argparse.ArgumentParser(
        prog="python -m benchmarks.casadi_peer", description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--quick", action="store_true", help="nominal figures only, a few minutes (default: the optimizations too)"
    )
    parser.add_argument("--cases", default="1,3,5", help="cases to optimize (default: %(default)s)")
    parser.add_argument("--ipopt-tol", type=real(0.0, above=True), default=1e-5, help="IPOPT's tol (default: %(default)s)")
    parser.add_argument("--gtol", type=real(0.0), default=1e-3, help="csid_jax's gradient tolerance (default: %(default)s)")
    parser.add_argument("--max-iter", type=count(1), default=300, help="iteration limit of every method (default: %(default)s)")
    parser.add_argument("--max-steps", type=count(1), default=20_000, help="solver step limit (default: %(default)s)")
    parser.add_argument(
        "--casadi-max-wall",
        type=real(0.0, above=True),
        default=None,
        help="wall-time limit of CasADi + IPOPT per case, s (IPOPT's max_wall_time; default: none)",
    )
    parser.add_argument(
        "--methods", default=",".join(METHODS), help="optimizations per case (default: %(default)s)"
    )
    parser.add_argument("--repeats", type=count(1), default=3, help="timing repeats (default: %(default)s)")
    parser.add_argument(
        "--json", default=None, help="write the results to this file, checked before running (default: print only)"
    )
    add_runtime_argument(parser)
    return parser


def main(argv=None):
    from benchmarks._timing import (
        apply_runtime,
        check_cases_argument,
        check_json_argument,
        write_json,
    )

    parser = make_parser()
    args = parser.parse_args(argv)
    check_json_argument(parser, args.json)
    unknown = set(args.methods.split(",")) - set(METHODS)
    if unknown:
        parser.error(f"--methods: unknown {sorted(unknown)}; choose from {', '.join(METHODS)}")
    check_cases_argument(parser, args.cases)
    results = {"runtime": apply_runtime(args), "settings": vars(args)}
    results["nominal"] = nominal(args.repeats)
    _print_nominal(results["nominal"])
    if not args.quick:
        results["cases"] = {}
        print("\n| case | method | iterations | J calls | gradient calls | wall (s) | time to best J (s) | Jf | pg norm | stop |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        for case_id in args.cases.split(","):
            runs = optimize_case(
                case_id,
                tol=args.ipopt_tol,
                max_iter=args.max_iter,
                gtol=args.gtol,
                max_steps=args.max_steps,
                casadi_max_wall=args.casadi_max_wall,
                methods=tuple(args.methods.split(",")),
            )
            results["cases"][case_id] = runs
            for name, r in runs.items():
                to_best = "not reached" if r["time_to_best_s"] is None else f"{r['time_to_best_s']:.1f}"
                print(f"| {case_id} | {name} | {r['iterations']} | {r['objective_calls']} | {r['gradient_calls']} | "
                      f"{r['wall_s']:.1f} | {to_best} | {r['Jf']:.6f} | {r['pg_norm']:.1e} | {r['stop']} |", flush=True)
    if args.json:
        write_json(args.json, results, indent=1)


if __name__ == "__main__":
    main()
