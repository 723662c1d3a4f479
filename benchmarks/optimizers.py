"""Optimizers side by side on the study's cases: csid_jax's own against SciPy's.

    python -m benchmarks.optimizers [--cases 1,3,5,7-mass] [--max-iter N] [--json PATH]

Every method minimizes the same J (the sweep's scenario: `max_steps` 20000) over the same
scaled design z = [xi, log G] from the same start, with its adjoint gradient:

- `spg`, `bfgs`: csid_jax's spectral projected gradient and projected BFGS (exact
    projection onto the constraint set), stopped at |P(z - g) - z|_inf <= gtol;
- `slsqp`, `trust-constr`: `scipy.optimize.minimize`, with the box as bounds and the
    mass equality sum(xi) = sum(xi0) as a linear constraint, driven by the JAX gradient
    (trust-constr with a BFGS Hessian approximation).

Reported per case and method: iterations, J + gradient and J-only evaluations, wall time
(compile excluded: J and its gradient are compiled before the clock starts), final J and
the projected-gradient norm at the end (the common yardstick: SciPy's own stopping tests
differ). One run each; the SciPy methods stop on their own tolerances (SLSQP ftol 1e-12,
trust-constr gtol 1e-6) or on `--max-iter`.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np
import scipy.optimize

import csid_jax as cj

from ._programs import case_problem
from ._timing import (
    add_output_arguments,
    apply_runtime,
    benchmark_parser,
    check_cases_argument,
    comma_list,
    count,
    parse_arguments,
    real,
    write_json,
)

_SCIPY = {"slsqp": "SLSQP", "trust-constr": "trust-constr"}


def run_csid(name: str, case_id: str, max_iter: int, gtol: float, max_steps: int) -> dict:
    problem, z0 = case_problem(case_id, max_steps)
    optimizer = cj.OPTIMIZERS[name]()
    optimizer.evaluate(problem, problem.project(z0))  # compile what it evaluates first
    problem.value(problem.project(z0))
    problem.n_values = problem.n_gradients = problem.n_failures = 0
    start = time.perf_counter()
    record = cj.minimize(problem, optimizer, z0, max_iter=max_iter, gtol=gtol)
    wall = time.perf_counter() - start
    last = record["history"][-1]
    return {
        "iterations": record["iteration"],
        "gradients": record["n_gradients"],
        "values": record["n_values"],
        "wall_s": wall,
        "J0": record["history"][0]["f"],
        "Jf": last["f"],
        "pg_norm": last["pg_norm"],
        "stop": record["reason"],
    }


def run_scipy(
    method: str, case_id: str, max_iter: int, max_steps: int, scenario: dict | None = None
) -> dict:
    """`scipy.optimize.minimize` (`method`: "SLSQP" or "trust-constr") on study case
    `case_id` (Scenario fields `scenario` on top, as `case_problem`): iterations,
    evaluations, wall time (s), the start's J0 and the final Jf and projected-gradient norm."""
    problem, z0 = case_problem(case_id, max_steps, scenario)
    n = problem.n_sections
    z0 = problem.project(z0)
    lower, upper = (float(b) for b in problem.constraint.bounds())
    bounds = scipy.optimize.Bounds(
        np.concatenate([np.full(n, lower), np.full(z0.size - n, -np.inf)]),
        np.concatenate([np.full(n, upper), np.full(z0.size - n, np.inf)]),
    )
    constraints = []
    if problem.constraint.mass_fixed:
        row = np.concatenate([np.ones(n), np.zeros(z0.size - n)])
        target = float(problem.constraint.area_sum)
        constraints = [scipy.optimize.LinearConstraint(row[None, :], target, target)]
    j0, _ = problem.value_and_grad(z0)  # compile first
    problem.n_values = problem.n_gradients = problem.n_failures = 0
    cache: dict = {}

    def fun(z):
        key = z.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = problem.value_and_grad(z)
        f, g = cache[key]
        return (f, g) if np.isfinite(f) else (1e30, np.zeros_like(z))

    options = {"maxiter": max_iter}
    if method == "SLSQP":
        options["ftol"] = 1e-12
    else:
        options["gtol"] = 1e-6
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # trust-constr's "delta_grad == 0" notes
        result = scipy.optimize.minimize(
            fun,
            z0,
            jac=True,
            method=method,
            bounds=bounds,
            constraints=constraints,
            hess=scipy.optimize.BFGS() if method == "trust-constr" else None,
            options=options,
        )
    wall = time.perf_counter() - start
    z = problem.project(result.x)  # remove SciPy's constraint tolerance before measuring
    f, g = problem.value_and_grad(z)
    return {
        "iterations": int(result.get("nit", 0)),
        "gradients": problem.n_gradients - 1,
        "values": problem.n_values,
        "wall_s": wall,
        "J0": j0,
        "Jf": f,
        "pg_norm": problem.projected_gradient_norm(z, g),
        "stop": str(result.message),
    }


def make_parser() -> argparse.ArgumentParser:
    parser = benchmark_parser("optimizers", __doc__)
    parser.add_argument(
        "--cases", default="1,3,5,7-mass", help="comma-separated case ids (default: %(default)s)"
    )
    parser.add_argument(
        "--methods",
        default="spg,bfgs,slsqp,trust-constr",
        help="comma-separated csid_jax optimizers and SciPy methods (default: %(default)s)",
    )
    parser.add_argument(
        "--max-iter", type=count(1), default=500, help="iteration limit (default: %(default)s)"
    )
    parser.add_argument(
        "--gtol", type=real(0.0), default=1e-3, help="csid_jax's tolerance (default: %(default)s)"
    )
    parser.add_argument(
        "--max-steps",
        type=count(1),
        default=20_000,
        help="solver step limit (default: %(default)s)",
    )
    add_output_arguments(parser, "the results")
    return parser


def main(argv=None):
    parser = make_parser()
    args = parse_arguments(parser, argv)
    methods = comma_list(parser, "--methods", args.methods, [*cj.OPTIMIZERS, *_SCIPY])
    check_cases_argument(parser, args.cases)
    runtime = apply_runtime(args)
    results: dict = {"runtime": runtime}
    print("| case | method | iterations | J + gradient | J only | wall (s) | Jf | pg norm | stop |")
    print("|---|---|---|---|---|---|---|---|---|")
    for case_id in args.cases.split(","):
        results[case_id] = {}
        for method in methods:
            if method in cj.OPTIMIZERS:
                row = run_csid(method, case_id, args.max_iter, args.gtol, args.max_steps)
            else:
                row = run_scipy(_SCIPY[method], case_id, args.max_iter, args.max_steps)
            results[case_id][method] = row
            print(
                f"| {case_id} | {method} | {row['iterations']} | {row['gradients']} | {row['values']} | "
                f"{row['wall_s']:.1f} | {row['Jf']:.6f} | {row['pg_norm']:.2e} | {row['stop']} |",
                flush=True,
            )
    if args.json:
        write_json(args.json, results, indent=1)


if __name__ == "__main__":
    main()
