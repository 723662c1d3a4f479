"""The CasADi peer's beam: Hermite finite elements assembled with NumPy, the modes by
`scipy.linalg.eigh` with their derivatives with respect to the section areas (Fox and
Kapoor's modal expansion) as a CasADi `Callback`, and the mass points (Gauss points of
each element) with their mode shapes and foreshortening matrices G(x) as CasADi
expressions of the modes."""

from __future__ import annotations

import casadi as ca
import numpy as np
import scipy.linalg

from .casadi_callback import JacobianCallback


def _hermite(s, h):
    """Cubic Hermite shape functions on [0, 1] and their x-derivatives, element length h."""
    n = np.array(
        [1 - 3 * s**2 + 2 * s**3, h * (s - 2 * s**2 + s**3), 3 * s**2 - 2 * s**3, h * (s**3 - s**2)]
    )
    dn = np.array(
        [(-6 * s + 6 * s**2) / h, 1 - 4 * s + 3 * s**2, (6 * s - 6 * s**2) / h, 3 * s**2 - 2 * s]
    )
    return n, dn


class BeamFEA:
    """Clamped-free Euler-Bernoulli beam of `n_sections` uniform sections: K(xi) and M(xi)
    are linear in the area ratios xi, so dK/dxi_i, dM/dxi_i are the sections' own
    assembled matrices."""

    def __init__(self, p: dict):
        self.n_sections, self.n_modes = p["n_sections"], p["n_modes"]
        self.n_elements = p["n_sections"] * p["elements_per_section"]
        self.h = h = p["beam_length"] / self.n_elements
        self.section = np.repeat(np.arange(self.n_sections), p["elements_per_section"])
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
        compliance, phi = scipy.linalg.eigh(
            np.tensordot(xi, self.d_m, 1), np.tensordot(xi, self.d_k, 1)
        )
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


class Modes(ca.Callback):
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


class _ModesJacobian(JacobianCallback):
    def __init__(self, fea, n_out, name, inames, onames, opts):
        self.fea, self.n_out = fea, n_out
        super().__init__(name, inames, onames, opts)

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.fea.n_sections if i == 0 else self.n_out, 1)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.n_out, self.fea.n_sections)

    def eval(self, arg):
        return [ca.DM(self.fea.mode_jacobian(np.asarray(arg[0]).ravel()))]


# Mass points of the beam: symbolic in the modes.


def sym_pairs(nu):
    """The (a, b), a <= b, of a symmetric nu x nu matrix's upper triangle, row by row."""
    return [(a, b) for a in range(nu) for b in range(a, nu)]


def point_data(p: dict, fea: BeamFEA):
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
    pairs = sym_pairs(nu)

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
