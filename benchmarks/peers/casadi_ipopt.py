"""IPOPT through CasADi, the optimizer a practitioner would pick: the limited-memory
Hessian, the box as bounds and the mass equality as a linear constraint, over the scaled
design z = [xi, log G]; on the CasADi peer's own J (`CasadiPeer.objective`) or on
csid_jax's J through a `Callback` (`CsidObjective`)."""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from .casadi_callback import JacobianCallback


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


class CsidObjective(ca.Callback):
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


class _CsidGradient(JacobianCallback):
    def __init__(self, objective, name, inames, onames, opts):
        self.objective = objective
        super().__init__(name, inames, onames, opts)

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.objective.n, 1) if i == 0 else ca.Sparsity.scalar()

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(1, self.objective.n)

    def eval(self, arg):
        f, g = self.objective.value_and_grad(np.asarray(arg[0], dtype=float).ravel())
        return [
            ca.DM(np.where(np.isfinite(g), g, 0.0)).T
            if math.isfinite(f)
            else ca.DM.nan(1, self.objective.n)
        ]


def ipopt(
    objective,
    z0,
    constraint,
    n_sections: int,
    *,
    tol: float,
    max_iter: int,
    max_wall: float | None = None,
) -> dict:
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
    options = {
        "ipopt.hessian_approximation": "limited-memory",
        "ipopt.tol": tol,
        "ipopt.max_iter": max_iter,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "print_time": False,
        "iteration_callback": log,
    }
    if max_wall is not None:
        options["ipopt.max_wall_time"] = float(max_wall)
    solver = ca.nlpsol("ipopt", "ipopt", nlp, options)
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
