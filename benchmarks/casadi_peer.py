"""The peer a practitioner would pick instead: the CasADi peer side by side with csid_jax.

    python -m benchmarks.casadi_peer [--quick] [--cases 1,3,5] [--json PATH]

The peer (`benchmarks/peers/casadi_model.py`, with its beam and equations of motion in
`casadi_beam.py` and `casadi_dynamics.py`) is the model written a second time,
independently of csid_jax, as an engineer in optimal control would write it with CasADi:
the same Hermite beam with the modes by `scipy.linalg.eigh` and their derivatives by the
modal expansion, Kane's equations in inertial Cartesian hub coordinates by CasADi's
symbolic differentiation, CVODES (Adams; BDF measured too) at csid_jax's rtol and atol,
CasADi's fixed-step RK4 beside it, and CasADi's reverse (adjoint) and forward
sensitivities. Nothing is taken from csid_jax but the scenario's numbers
(`benchmarks/peers/parameters.py`).

- **Nominal:** J and its gradient at the nominal scenario, time and agreement.
- **Optimizers:** IPOPT with the limited-memory Hessian (`benchmarks/peers/casadi_ipopt.py`),
    the box as bounds and the mass equality as a linear constraint, over the same
    variables z = [xi, log G] as csid_jax, on (a) CasADi's own J and adjoint gradient, and
    (b) csid_jax's J and reverse gradient through a CasADi `Callback` (a candidate default
    optimizer). csid_jax's default optimizer runs beside them.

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

import csid_jax as cj

from ._programs import case_problem
from ._timing import (
    add_output_arguments,
    apply_runtime,
    benchmark_parser,
    best_time,
    check_cases_argument,
    comma_list,
    compile_time,
    count,
    parse_arguments,
    real,
    write_json,
)
from .peers import parameters
from .peers.casadi_ipopt import CsidObjective, ipopt
from .peers.casadi_model import CasadiPeer


def numbers_of(scenario: cj.Scenario) -> dict:
    """The peer's scenario numbers (`parameters.NOMINAL`'s names) with the values of
    `scenario`, a study case's: the bridge from csid_jax's case to the peer."""
    values = {}
    for name, nominal_value in parameters.NOMINAL.items():
        value = getattr(scenario, name)
        if isinstance(nominal_value, tuple):
            values[name] = tuple(float(v) for v in np.asarray(value, dtype=float))
        elif isinstance(nominal_value, float):
            values[name] = float(value)
        else:
            values[name] = value
    return parameters.numbers(**values)


def _csid_default(case, max_iter: int, gtol: float, max_steps: int) -> dict:
    problem, z0 = case_problem(case.case_id, max_steps)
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
    problem, z0 = case_problem(case.case_id, max_steps)
    z0 = problem.project(z0)
    problem.value_and_grad(z0)  # compile first
    problem.value(z0)
    problem.n_values = problem.n_gradients = problem.n_failures = 0
    objective = CsidObjective(problem, z0.size)
    out = ipopt(objective, z0, problem.constraint, problem.n_sections, tol=tol, max_iter=max_iter)
    out.update(objective_calls=problem.n_values, gradient_calls=problem.n_gradients)
    return out


def _casadi_ipopt(
    case, tol: float, max_iter: int, max_steps: int, max_wall: float | None = None
) -> dict:
    scenario = case.scenario(max_steps=max_steps)
    gamma0 = np.asarray(case.initial_design({}))
    peer = CasadiPeer(numbers_of(scenario), max_num_steps=max_steps)
    n = scenario.n_sections

    def objective(z):
        return peer.objective(ca.vertcat(z[:n], ca.exp(z[n:])))

    constraint = case.constraint(gamma0)
    return ipopt(
        objective,
        scenario.design.to_scaled(gamma0),
        constraint,
        n,
        tol=tol,
        max_iter=max_iter,
        max_wall=max_wall,
    )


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
    from experiments.paper import get_case

    case = get_case(case_id)
    methods = methods or METHODS
    make = {
        "csid_default": lambda: _csid_default(case, max_iter, gtol, max_steps),
        "csid_ipopt": lambda: _csid_ipopt(case, tol, max_iter, max_steps),
        "casadi_ipopt": lambda: _casadi_ipopt(case, tol, max_iter, max_steps, casadi_max_wall),
    }
    runs = {name: make[name]() for name in methods}
    problem, _ = case_problem(case_id, max_steps)
    for run in runs.values():
        z = problem.project(run.pop("z"))
        f, g = problem.value_and_grad(z)
        run.update(
            Jf=f,
            pg_norm=problem.projected_gradient_norm(z, g),
            evaluations=run["objective_calls"] + run["gradient_calls"],
        )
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


def random_design(seed: int = 3, layout: cj.DesignLayout | None = None) -> np.ndarray:
    """Areas uniform in [0.5, 1.5], gains the Table 2 gains times e^U(-1, 1), in the
    nominal scenario's layout unless `layout` is given."""
    layout = layout or cj.Scenario().design
    rng = np.random.default_rng(seed)
    table_2 = np.asarray(layout.gains(cj.initial_design("uniform")))
    gains = table_2 * np.exp(rng.uniform(-1, 1, layout.n_gains))
    return layout.join(rng.uniform(0.5, 1.5, layout.n_sections), gains)


def nominal(repeats: int = 3) -> dict:
    """J and gradient, time and agreement, of CasADi and csid_jax at the nominal scenario
    (uniform design) and the agreement at a random design."""
    import equinox as eqx
    import jax

    scenario = cj.Scenario()
    p = (
        parameters.numbers()
    )  # the peer's own numbers: tests/test_peer.py checks they are Scenario()'s
    gamma = np.asarray(cj.initial_design("uniform"))
    value = eqx.filter_jit(cj.performance_index)
    grad = eqx.filter_jit(jax.grad(cj.performance_index))
    out = {
        "csid_compile_J_s": compile_time(value, gamma, scenario),
        "csid_compile_grad_s": compile_time(grad, gamma, scenario),
    }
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
    out["casadi_setup_s"] = (
        out["casadi_construct_s"]
        + max(0.0, j_first - out["casadi_J_s"])
        + max(0.0, grad_first - out["casadi_grad_s"])
    )
    start = time.perf_counter()
    forward = np.asarray(peer.forward_gradient(gamma)).ravel()
    out["casadi_forward_grad_s"] = time.perf_counter() - start
    out["J_rel_diff"] = abs(out["casadi_J"] - out["csid_J"]) / abs(out["csid_J"])
    out["grad_rel_diff"] = _rel(casadi_grad, csid_grad)
    out["forward_grad_rel_diff"] = _rel(forward, csid_grad)
    out["grad_max_component_rel_diff"] = float(
        np.max(np.abs(casadi_grad - csid_grad) / np.abs(csid_grad))
    )
    out["casadi_gradient"], out["csid_gradient"] = casadi_grad.tolist(), csid_grad.tolist()
    out["csid_grad_over_casadi_grad"] = out["csid_grad_s"] / out["casadi_grad_s"]
    out["csid_J_over_casadi_J"] = out["csid_J_s"] / out["casadi_J_s"]

    other = random_design()
    j_other, g_other = peer.value_and_grad(other)
    out["random_J_rel_diff"] = abs(float(j_other) - float(value(other, scenario))) / abs(
        float(value(other, scenario))
    )
    out["random_grad_rel_diff"] = _rel(
        np.asarray(g_other).ravel(), np.asarray(grad(other, scenario))
    )

    bdf = CasadiPeer(p, method="bdf")
    bdf.cost(gamma)
    out["casadi_bdf_J_s"] = _best(lambda: bdf.cost(gamma), repeats)
    out["casadi_bdf_J_rel_diff"] = abs(float(bdf.cost(gamma)) - out["csid_J"]) / out["csid_J"]
    for rate in (25, 50):
        rk = CasadiPeer(p, method="rk", rk_steps_per_second=rate)
        rk.cost(gamma)
        out[f"casadi_rk4_{rate}_J_s"] = _best(lambda: rk.cost(gamma), max(1, repeats - 1))
        out[f"casadi_rk4_{rate}_J_rel_diff"] = (
            abs(float(rk.cost(gamma)) - out["csid_J"]) / out["csid_J"]
        )
    return out


def _print_nominal(n: dict) -> None:
    print("| quantity | CasADi (CVODES Adams, SX) | csid_jax | csid_jax / CasADi |")
    print("|---|---|---|---|")
    print(
        f"| J (s) | {n['casadi_J_s']:.3f} | {n['csid_J_s']:.4f} | {n['csid_J_over_casadi_J']:.3f} |"
    )
    print(
        f"| gradient, reverse (s) | {n['casadi_grad_s']:.2f} | {n['csid_grad_s']:.3f} | {n['csid_grad_over_casadi_grad']:.3f} |"
    )
    print(f"| gradient, forward (s) | {n['casadi_forward_grad_s']:.1f} | | |")
    print(
        f"| setup / compile (s) | {n['casadi_setup_s']:.1f} | {n['csid_compile_J_s']:.1f} + {n['csid_compile_grad_s']:.1f} | |"
    )
    print(f"| J | {n['casadi_J']:.10f} | {n['csid_J']:.10f} | rel. diff {n['J_rel_diff']:.1e} |")
    print(
        f"| gradient rel. diff (inf norm) | reverse {n['grad_rel_diff']:.1e}, forward {n['forward_grad_rel_diff']:.1e} | | |"
    )
    print(
        f"| random design: J, gradient rel. diff | {n['random_J_rel_diff']:.1e}, {n['random_grad_rel_diff']:.1e} | | |"
    )
    print(
        f"| CasADi CVODES BDF J (s) | {n['casadi_bdf_J_s']:.3f} (rel. diff {n['casadi_bdf_J_rel_diff']:.1e}) | | |"
    )
    for rate in (25, 50):
        print(
            f"| CasADi RK4, {rate} steps/s, J (s) | {n[f'casadi_rk4_{rate}_J_s']:.3f} "
            f"(rel. diff {n[f'casadi_rk4_{rate}_J_rel_diff']:.1e}) | | |"
        )


def make_parser() -> argparse.ArgumentParser:
    parser = benchmark_parser("casadi_peer", __doc__)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="nominal figures only, a few minutes (default: the optimizations too)",
    )
    parser.add_argument("--cases", default="1,3,5", help="cases to optimize (default: %(default)s)")
    parser.add_argument(
        "--ipopt-tol",
        type=real(0.0, above=True),
        default=1e-5,
        help="IPOPT's tol (default: %(default)s)",
    )
    parser.add_argument(
        "--gtol",
        type=real(0.0),
        default=1e-3,
        help="csid_jax's gradient tolerance (default: %(default)s)",
    )
    parser.add_argument(
        "--max-iter",
        type=count(1),
        default=300,
        help="iteration limit of every method (default: %(default)s)",
    )
    parser.add_argument(
        "--max-steps",
        type=count(1),
        default=20_000,
        help="solver step limit (default: %(default)s)",
    )
    parser.add_argument(
        "--casadi-max-wall",
        type=real(0.0, above=True),
        default=None,
        help="wall-time limit of CasADi + IPOPT per case, s (IPOPT's max_wall_time; default: none)",
    )
    parser.add_argument(
        "--methods", default=",".join(METHODS), help="optimizations per case (default: %(default)s)"
    )
    parser.add_argument(
        "--repeats", type=count(1), default=3, help="timing repeats (default: %(default)s)"
    )
    add_output_arguments(parser, "the results")
    return parser


def main(argv=None):
    parser = make_parser()
    args = parse_arguments(parser, argv)
    methods = comma_list(parser, "--methods", args.methods, METHODS)
    check_cases_argument(parser, args.cases)
    results = {"runtime": apply_runtime(args), "settings": vars(args)}
    results["nominal"] = nominal(args.repeats)
    _print_nominal(results["nominal"])
    if not args.quick:
        results["cases"] = {}
        print(
            "\n| case | method | iterations | J calls | gradient calls | wall (s) | time to best J (s) | Jf | pg norm | stop |"
        )
        print("|---|---|---|---|---|---|---|---|---|---|")
        for case_id in args.cases.split(","):
            runs = optimize_case(
                case_id,
                tol=args.ipopt_tol,
                max_iter=args.max_iter,
                gtol=args.gtol,
                max_steps=args.max_steps,
                casadi_max_wall=args.casadi_max_wall,
                methods=tuple(methods),
            )
            results["cases"][case_id] = runs
            for name, r in runs.items():
                to_best = (
                    "not reached" if r["time_to_best_s"] is None else f"{r['time_to_best_s']:.1f}"
                )
                print(
                    f"| {case_id} | {name} | {r['iterations']} | {r['objective_calls']} | {r['gradient_calls']} | "
                    f"{r['wall_s']:.1f} | {to_best} | {r['Jf']:.6f} | {r['pg_norm']:.1e} | {r['stop']} |",
                    flush=True,
                )
    if args.json:
        write_json(args.json, results, indent=1)


if __name__ == "__main__":
    main()
