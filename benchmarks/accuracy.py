"""What accuracy J needs: J's and its gradient's error, and their cost, for the explicit
Runge-Kutta solvers and tolerances a scenario may name, against a tight reference, on
both models.

    python -m benchmarks.accuracy [--quick] [--models planar spatial]
        [--solvers dopri8 tsit5 dopri5] [--rtols 1e-6 1e-7 1e-8 1e-9 1e-10]
        [--repeats R] [--json PATH]

The planar spacecraft is the paper's (`csid_jax.Scenario()`, the uniform design); the 3-D
one is the guide's (`examples/spatial_spacecraft.py`: unequal inertias, a 30 degree slew
about the non-principal hub axis (0.4, 0.4, 1), its `csid_jax.starting_point`). Each
setting takes rtol = atol. The reference is Dopri8 at rtol = atol = 1e-12 (`REFERENCE`).
The errors are relative: |J - J_ref| / |J_ref| and ||g - g_ref|| / ||g_ref||, g the
gradient in the design gamma. The times are the best of `repeats` calls after a compiled
first one, interleaved over the settings of one solver (rtol is traced: one program per
solver and model). `--quick` measures the planar model at two tolerances (a smoke run).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import csid_jax as cj

from ._programs import guide_scenario
from ._timing import (
    add_output_arguments,
    apply_runtime,
    benchmark_parser,
    best_times,
    count,
    parse_arguments,
    write_json,
)

MODELS = ("planar", "spatial")
"""`--models`: the paper's planar spacecraft and the guide's 3-D one."""
RTOLS = (1e-6, 1e-7, 1e-8, 1e-9, 1e-10)
"""`--rtols` by default; atol = rtol at each."""
REFERENCE = ("dopri8", 1e-12)
"""The reference solve: solver and rtol = atol."""
REPORT_DIGITS = 4
"""The sweep's report gives J to 4 decimals: a setting keeps them where its J error is
below half a unit of the 4th decimal (`keeps_report_digits`)."""


def spacecraft(model: str) -> tuple[cj.Scenario, jax.Array]:
    """`(scenario, gamma)` of `model` at the scenario's default solver settings."""
    if model == "planar":
        return cj.Scenario(), cj.initial_design("uniform")
    return cj.starting_point(guide_scenario())


def with_solver(scenario: cj.Scenario, solver: str, rtol: float, max_steps: int | None = None):
    """`scenario` solved by `solver` at rtol = atol = `rtol` (weights and all else kept)."""
    values = dict(solver=solver, rtol=jnp.asarray(rtol), atol=jnp.asarray(rtol))
    if max_steps is not None:
        values["max_steps"] = max_steps
    return dataclasses.replace(scenario, **values)


@eqx.filter_jit
def _value_and_steps(gamma, scenario):
    costs = cj.cost_breakdown(gamma, scenario)
    return costs.total, costs.num_steps


_J = eqx.filter_jit(cj.performance_index)
_grad = eqx.filter_jit(jax.grad(cj.performance_index))


def _relative(value, reference) -> float:
    return float(np.linalg.norm(np.asarray(value) - np.asarray(reference))) / float(
        np.linalg.norm(np.asarray(reference))
    )


def measure_model(model: str, solvers, rtols, repeats: int) -> dict:
    """Every `(solver, rtol)` of `model`: J, its error and steps, the gradient's error, and
    the seconds of J and of the gradient."""
    scenario, gamma = spacecraft(model)
    reference = with_solver(scenario, REFERENCE[0], REFERENCE[1], max_steps=400_000)
    J_ref, steps_ref = _value_and_steps(gamma, reference)
    grad_ref = _grad(gamma, reference)
    out = {
        "reference": {
            "solver": REFERENCE[0],
            "rtol": REFERENCE[1],
            "J": float(J_ref),
            "num_steps": int(steps_ref),
        },
        "default": {"solver": scenario.solver, "rtol": float(scenario.rtol)},
        "settings": {},
    }
    half_unit = 0.5 * 10.0**-REPORT_DIGITS
    for solver in solvers:
        settings = {rtol: with_solver(scenario, solver, rtol) for rtol in rtols}
        calls = {}
        for rtol, s in settings.items():
            J, steps = _value_and_steps(gamma, s)
            g = _grad(gamma, s)
            jax.block_until_ready(_J(gamma, s))  # compiled (once per solver) before timing
            key = f"{solver}@{rtol:g}"
            out["settings"][key] = {
                "solver": solver,
                "rtol": rtol,
                "J": float(J),
                "num_steps": int(steps),
                "J_rel_error": _relative(J, J_ref),
                "grad_rel_error": _relative(g, grad_ref),
                "keeps_report_digits": bool(abs(float(J) - float(J_ref)) < half_unit),
            }
            calls[key, "J_s"] = (_J, (gamma, s))
            calls[key, "grad_s"] = (_grad, (gamma, s), max(1, repeats // 2))
        for (key, what), seconds in best_times(calls, repeats).items():
            out["settings"][key][what] = seconds
        print_model(model, out, solver)
    default = f"{scenario.solver}@{float(scenario.rtol):g}"
    if default in out["settings"]:
        base = out["settings"][default]
        for entry in out["settings"].values():
            entry["J_s_over_default"] = entry["J_s"] / base["J_s"]
            entry["grad_s_over_default"] = entry["grad_s"] / base["grad_s"]
    return out


def print_model(model: str, out: dict, solver: str) -> None:
    ref = out["reference"]
    print(
        f"{model}: reference {ref['solver']} rtol {ref['rtol']:g}, J = {ref['J']:.10f}, "
        f"{ref['num_steps']} steps"
    )
    print(
        f"  {'setting':<14} {'steps':>7} {'J rel err':>10} {'grad rel err':>12} {'J s':>8} {'grad s':>8}"
    )
    for key, e in out["settings"].items():
        if e["solver"] != solver or "J_s" not in e:
            continue
        print(
            f"  {key:<14} {e['num_steps']:>7} {e['J_rel_error']:>10.2e} "
            f"{e['grad_rel_error']:>12.2e} {e['J_s']:>8.3f} {e['grad_s']:>8.3f}"
        )


def make_parser():
    parser = benchmark_parser("accuracy", __doc__)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="planar model, Dopri8, rtol 1e-6 and 1e-8 (a smoke run)",
    )
    parser.add_argument(
        "--models",
        nargs="+",
        choices=MODELS,
        default=None,
        help="the spacecraft (default: both; --quick: planar)",
    )
    parser.add_argument(
        "--solvers",
        nargs="+",
        choices=tuple(cj.SOLVERS),
        default=None,
        help="the solvers (default: dopri8 tsit5 dopri5; --quick: dopri8)",
    )
    parser.add_argument(
        "--rtols",
        nargs="+",
        type=float,
        default=None,
        help="rtol = atol of each setting, in (0, 1) (default: 1e-6 to 1e-10; --quick: 1e-6 1e-8)",
    )
    parser.add_argument(
        "--repeats",
        type=count(1),
        default=None,
        help="timing repeats of J; the gradient's are half (default: 3; --quick: 1)",
    )
    add_output_arguments(parser)
    return parser


def main(argv=None):
    parser = make_parser()
    args = parse_arguments(parser, argv)
    for rtol in args.rtols or ():
        if not 0.0 < rtol < 1.0:
            parser.error(f"--rtols: each must lie in (0, 1), got {rtol!r}")
    runtime = apply_runtime(args)
    models = args.models or (["planar"] if args.quick else list(MODELS))
    solvers = args.solvers or (["dopri8"] if args.quick else ["dopri8", "tsit5", "dopri5"])
    rtols = args.rtols or ([1e-6, 1e-8] if args.quick else list(RTOLS))
    repeats = args.repeats or (1 if args.quick else 3)
    result = {"device": str(jax.devices()[0]), "runtime": runtime, "repeats": repeats}
    for model in models:
        result[model] = measure_model(model, solvers, rtols, repeats)
    if args.json:
        write_json(args.json, result, indent=2)
    return result


if __name__ == "__main__":
    main()
