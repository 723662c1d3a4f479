"""The CasADi peer: the same model in CasADi, written independently of csid_jax, as an
engineer in optimal control would write it.

- **Beam** (`casadi_beam`): Hermite finite elements with NumPy, the modes by
    `scipy.linalg.eigh(K, M)` (all of them) and their area derivatives by the classical
    modal expansion (Fox and Kapoor), wrapped as a CasADi `Callback` with a Jacobian.
- **Equations of motion** (`casadi_dynamics`): Kane's equations in inertial Cartesian
    hub coordinates with CasADi's symbolic derivatives, the exact inverse-square tidal
    field, the rigid reference flown alongside, and the integrands of J as states.
- **Integrator:** CVODES (Adams, functional iteration: the problem is not stiff; BDF
    with Newton as an option) at the scenario's rtol and atol, each state scaled by its
    size, in three pieces between the torque switches; or CasADi's fixed-step RK4.
- **Gradients:** CasADi's reverse mode through CVODES (adjoint sensitivities, CVODES's
    checkpointed backward solve), and its forward mode (forward sensitivities).

It takes the scenario as plain numbers (`benchmarks.peers.parameters.numbers()`).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .casadi_beam import BeamFEA, Modes, point_data
from .casadi_dynamics import N_GAINS, vector_field

_CVODES_METHODS = {
    "adams": {"linear_multistep_method": "adams", "nonlinear_solver_iteration": "functional"},
    "bdf": {"linear_multistep_method": "bdf", "nonlinear_solver_iteration": "newton"},
}


class CasadiPeer:
    """J(gamma) of the scenario numbers `p` (`parameters.numbers()`) as CasADi functions.

    `method`: `"adams"` or `"bdf"` (CVODES at `p`'s rtol, atol), or `"rk"` (fixed-step
    RK4, `rk_steps_per_second` steps per second of simulated time). Attributes after
    construction: `cost` (gamma -> J), `value_and_grad` (reverse mode: adjoint
    sensitivities), `forward_gradient` (forward sensitivities, one direction per design entry), and the
    symbolic `objective(gamma_mx)` for building NLPs.
    """

    def __init__(
        self,
        p: dict,
        *,
        method: str = "adams",
        rk_steps_per_second: float = 50.0,
        max_num_steps: int = 100_000,
    ):
        if method not in (*_CVODES_METHODS, "rk"):
            raise ValueError(f"method must be one of {[*_CVODES_METHODS, 'rk']}, got {method!r}.")
        if not p["geometric_stiffening"]:
            raise ValueError(
                "The CasADi peer models geometric stiffening; use numbers that keep it."
            )
        self.p, self.method = p, method
        self.fea = BeamFEA(p)
        nu, n = self.fea.n_modes, self.fea.n_sections
        self.n_design = n + N_GAINS
        self.modes = Modes(self.fea)
        self.points, x = point_data(p, self.fea)
        dae, self.scales = vector_field(p, nu, x)
        self._dae = dae
        t_m, t_f = p["slew_time"], p["t_final"]
        self.pieces = [(0.5 * t_m, 1.0), (0.5 * t_m, -1.0)] + (
            [(t_f - t_m, 0.0)] if t_f > t_m else []
        )
        if method == "rk":
            self._integrators = [
                ca.integrator(
                    f"rk{i}",
                    "rk",
                    dae,
                    0.0,
                    1.0,
                    {"number_of_finite_elements": max(1, math.ceil(rk_steps_per_second * length))},
                )
                for i, (length, _) in enumerate(self.pieces)
            ]
        else:
            opts = {
                "abstol": p["atol"],
                "reltol": p["rtol"],
                "max_num_steps": max_num_steps,
                **_CVODES_METHODS[method],
            }
            self._integrators = [ca.integrator("cvodes", "cvodes", dae, 0.0, 1.0, opts)] * len(
                self.pieces
            )
        gamma = ca.MX.sym("gamma", self.n_design)
        self._gamma = gamma
        j = self.objective(gamma)
        self.cost = ca.Function("J", [gamma], [j])
        self.value_and_grad = ca.Function("J_grad", [gamma], [j, ca.gradient(j, gamma)])
        # Forward mode: one forward-sensitivity direction per design entry, through CVODES.
        self._forward = self.cost.forward(self.n_design)
        self.forward_gradient = ca.Function(
            "J_fwd", [gamma], [self._forward(gamma, j, ca.DM.eye(self.n_design)).T]
        )

    def initial_state(self) -> np.ndarray:
        p = self.p
        r0 = p["orbit_radius"]
        n0 = math.sqrt(p["mu"] / r0**3)
        body = [
            r0,
            0.0,
            p["theta0"],
            *p["eta0"],
            0.0,
            r0 * n0,
            n0 + p["theta_rate0"],
            *p["eta_rate0"],
        ]
        reference = [r0, 0.0, p["theta0"], 0.0, r0 * n0, n0 + p["theta_rate0"]]
        return np.array(body + reference + [0.0, 0.0, 0.0]) / self.scales

    def torque_amplitude(self) -> float:
        """T* = 4 dTheta I*/t_m^2 with I* of the nominal uniform rigid spacecraft about its
        mass centre (N m)."""
        p = self.p
        m_b, r_h, length = (
            p["density"] * p["area_ref"] * p["beam_length"],
            p["hub_radius"],
            p["beam_length"],
        )
        first, second = m_b * (r_h + length / 2), m_b * (r_h**2 + r_h * length + length**2 / 3)
        inertia = p["hub_inertia"] + second - first**2 / (p["hub_mass"] + m_b)
        return 4 * p["slew_angle"] * inertia / p["slew_time"] ** 2

    def objective(self, gamma):
        """J as a CasADi MX expression of the design `gamma` (MX, `(n_sections + N_GAINS,)`)."""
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
