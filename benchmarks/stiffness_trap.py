"""The stiffness trap, measured: what keeping the axial and torsion families costs the
3-D model's solve, and what they change in J.

    python -m benchmarks.stiffness_trap [--json PATH] [--manoeuvres in-plane,...]
                                        [--repeats N] [--no-implicit] [--no-tight]

For the three manoeuvres of the `slew3d` study (experiments/studies/slew3d.py:
in-plane, out-of-plane, eigenaxis) at the uniform design with the paper's gains, J and
its three terms, the solver's steps and the wall time of one jitted J (the best of
`--repeats`, after a compiling call) for

- (a) bending only (3 + 3 modes, today's model),
- (b) + 1 axial + 1 torsion mode (first modes 392.8 and 240.8 rad/s),
- (c) + 2 axial + 2 torsion (second modes 1181 and 724 rad/s),

with the default explicit Dopri8 at the default tolerances (rtol = atol = 1e-8), and
(b) again with diffrax's implicit Kvaerno5 (an L-stable ESDIRK; VeryChord Newton with
the step controller's tolerances; (a) too, to tell its order from the stiffness), which the project's solve path cannot name:
`Scenario.solver` takes only `csid_jax.SOLVERS` (explicit methods). That solve is made
here with the same controller as `csid_jax._solve._simulate.solve` (PID, per-component atol
`atol * state_scales`, told of the torque switches), forward only. With `--tight` (the
default; `--no-tight` skips it) (a), (b) and (c) are also solved at rtol = atol = 1e-10,
so that the model's effect on J can be told from the solver's error at 1e-8.
"""

from __future__ import annotations

import argparse
import time

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import csid_jax as cj
from experiments.studies.slew3d import MANOEUVRES

from ._timing import (
    add_output_arguments,
    apply_runtime,
    benchmark_parser,
    best_time,
    comma_list,
    parse_arguments,
    write_json,
)

VARIANTS = {
    "a": {"n_modes_axial": 0, "n_modes_torsion": 0},
    "b": {"n_modes_axial": 1, "n_modes_torsion": 1},
    "c": {"n_modes_axial": 2, "n_modes_torsion": 2},
}
DEFAULT_TOL = 1e-8
TIGHT_TOL = 1e-10


def scenario_of(manoeuvre: str, variant: str, tol: float = DEFAULT_TOL) -> cj.SpatialScenario:
    fields = {
        k: np.asarray(v) if isinstance(v, list) else v for k, v in MANOEUVRES[manoeuvre].items()
    }
    # The tight solves of (c) take ~1e5 steps or more: room for them.
    steps = {} if tol == DEFAULT_TOL else {"max_steps": 2_000_000}
    return cj.SpatialScenario(**fields, **VARIANTS[variant], rtol=tol, atol=tol, **steps)


@eqx.filter_jit
def explicit_terms(gamma, scenario):
    """`(J, Q, R, S, steps)` by the project's own path (`csid_jax.cost_breakdown`)."""
    c = cj.cost_breakdown(gamma, scenario, throw=False)
    return c.total, c.q, c.r, c.s, c.num_steps


def _weighted(scenario, field, ys, steps):
    q_int, r_int, s_int = ys[-1, field.layout.costs]
    q, r, s = (
        0.5 * w * v
        for w, v in zip((scenario.w_q, scenario.w_r, scenario.w_s), (q_int, r_int, s_int))
    )
    return q + r + s + scenario.mass_weight * field.flexible.beam.mass, q, r, s, steps


@eqx.filter_jit
def implicit_terms(gamma, scenario):
    """`(J, Q, R, S, steps)` with diffrax.Kvaerno5 and `solve`'s step-size controller."""
    field = cj.closed_loop(gamma, scenario)
    jump_ts = jnp.stack([0.5 * scenario.slew_time, scenario.slew_time])  # the torque's switches
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(rtol=scenario.rtol, atol=scenario.atol * cj.state_scales(scenario)),
        jump_ts=jump_ts,
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        diffrax.Kvaerno5(),
        t0=0.0,
        t1=scenario.t_final,
        dt0=None,
        y0=cj.initial_state(scenario),
        saveat=diffrax.SaveAt(t1=True),
        stepsize_controller=controller,
        max_steps=scenario.max_steps,
        throw=False,
    )
    ok = sol.result == diffrax.RESULTS.successful
    total, q, r, s, steps = _weighted(scenario, field, sol.ys, sol.stats["num_steps"])
    return jnp.where(ok, total, jnp.nan), q, r, s, steps


def measure(fn, gamma, scenario, repeats: int) -> dict:
    start = time.perf_counter()
    values = jax.block_until_ready(fn(gamma, scenario))
    first = time.perf_counter() - start
    seconds = best_time(fn, gamma, scenario, repeats=repeats) if repeats > 0 else first
    total, q, r, s, steps = (float(v) for v in values)
    return {
        "J": total,
        "Q": q,
        "R": r,
        "S": s,
        "steps": int(steps),
        "J_s": seconds,
        "first_call_s": first,
    }


def run(manoeuvres, repeats: int, implicit: bool, tight: bool) -> dict:
    gamma = cj.initial_design("uniform")
    rows = []
    for m in manoeuvres:
        cases = [(v, "dopri8", DEFAULT_TOL) for v in VARIANTS]
        if implicit:  # (a) too: how much of Kvaerno5's step count is its order, not the stiffness
            cases += [("a", "kvaerno5", DEFAULT_TOL), ("b", "kvaerno5", DEFAULT_TOL)]
        if tight:
            cases += [(v, "dopri8", TIGHT_TOL) for v in VARIANTS]
        for variant, solver, tol in cases:
            scenario = scenario_of(m, variant, tol)
            fn = explicit_terms if solver == "dopri8" else implicit_terms
            row = {
                "manoeuvre": m,
                "variant": variant,
                "solver": solver,
                "rtol": tol,
                **VARIANTS[variant],
            }
            # The tight solves are for J only: their time is the first call's, compiling included.
            row.update(measure(fn, gamma, scenario, repeats if tol == DEFAULT_TOL else 0))
            rows.append(row)
            print(_line(row), flush=True)
    for row in rows:  # relative J difference against (a), same manoeuvre and tolerance, Dopri8
        base = next(
            r
            for r in rows
            if r["manoeuvre"] == row["manoeuvre"]
            and r["variant"] == "a"
            and r["solver"] == "dopri8"
            and r["rtol"] == row["rtol"]
        )
        row["dJ_rel_vs_a"] = (row["J"] - base["J"]) / base["J"]
        for term in ("Q", "R", "S"):
            row[f"d{term}_rel_vs_a"] = (row[term] - base[term]) / base[term] if base[term] else None
        row["steps_over_a"] = row["steps"] / base["steps"]
        row["time_over_a"] = row["J_s"] / base["J_s"]
        tight_row = next(
            (
                r
                for r in rows
                if r["manoeuvre"] == row["manoeuvre"]
                and r["variant"] == row["variant"]
                and r["solver"] == "dopri8"
                and r["rtol"] == TIGHT_TOL
            ),
            None,
        )
        row["J_rel_vs_tight_same_variant"] = (
            None if tight_row is None else (row["J"] - tight_row["J"]) / tight_row["J"]
        )
    return {"rows": rows}


def _line(r) -> str:
    mark = "" if r["rtol"] == DEFAULT_TOL else "*"
    return (
        f"{r['manoeuvre']:<13}{r['variant']:>3} {r['solver']:<9}{r['rtol']:>7.0e}{r['J']:>16.9f}{r['Q']:>14.7f}"
        f"{r['R']:>14.7f}{r['S']:>14.7f}{r['steps']:>8d}{r['J_s']:>9.2f}{mark}"
    )


HEADER = (
    f"{'manoeuvre':<13}{'var':>3} {'solver':<9}{'rtol':>7}{'J':>16}{'Q':>14}{'R':>14}{'S':>14}"
    f"{'steps':>8}{'J (s)':>9}"
)


def table(result) -> str:
    lines = [HEADER]
    lines += [_line(r) for r in result["rows"]]
    lines.append(
        "J (s): one jitted J, best of the repeats; * the first call, compiling included (tight solves)."
    )
    lines.append("")
    lines.append(
        f"{'manoeuvre':<13}{'var':>3} {'solver':<9}{'rtol':>7}{'dJ/J vs (a)':>13}{'dQ/Q':>11}{'dR/R':>11}"
        f"{'dS/S':>11}{'J vs tight':>12}{'steps/(a)':>10}{'time/(a)':>10}"
    )
    for r in result["rows"]:
        if r["variant"] == "a" and r["solver"] == "dopri8":
            rel = r["J_rel_vs_tight_same_variant"]
            lines.append(
                f"{r['manoeuvre']:<13}{'a':>3} {r['solver']:<9}{r['rtol']:>7.0e}{'':>13}{'':>11}{'':>11}{'':>11}"
                f"{'' if rel is None else f'{rel:.2e}':>12}{1.0:>10.2f}{1.0:>10.2f}"
            )
            continue
        rel = r["J_rel_vs_tight_same_variant"]
        lines.append(
            f"{r['manoeuvre']:<13}{r['variant']:>3} {r['solver']:<9}{r['rtol']:>7.0e}{r['dJ_rel_vs_a']:>13.2e}"
            f"{r['dQ_rel_vs_a']:>11.2e}{r['dR_rel_vs_a']:>11.2e}{r['dS_rel_vs_a']:>11.2e}"
            f"{'' if rel is None else f'{rel:.2e}':>12}{r['steps_over_a']:>10.2f}{r['time_over_a']:>10.2f}"
        )
    return "\n".join(lines)


def make_parser() -> argparse.ArgumentParser:
    parser = benchmark_parser("stiffness_trap", __doc__)
    parser.add_argument(
        "--manoeuvres",
        default=",".join(MANOEUVRES),
        help="comma-separated, of " + ", ".join(MANOEUVRES),
    )
    parser.add_argument(
        "--repeats",
        type=int,
        default=2,
        help="timed calls after the compiling one (best of; 0: the first call's time)",
    )
    parser.add_argument(
        "--no-implicit",
        dest="implicit",
        action="store_false",
        help="skip the Kvaerno5 solve of (b)",
    )
    parser.add_argument(
        "--no-tight", dest="tight", action="store_false", help="skip the rtol = 1e-10 solves"
    )
    add_output_arguments(parser)
    return parser


def main(argv=None):
    parser = make_parser()
    args = parse_arguments(parser, argv)
    manoeuvres = comma_list(parser, "--manoeuvres", args.manoeuvres, MANOEUVRES)
    if args.repeats < 0:
        parser.error("--repeats must be >= 0")
    runtime = apply_runtime(args)
    print(HEADER, flush=True)
    result = run(manoeuvres, args.repeats, args.implicit, args.tight)
    import os

    result.update(
        load_average_after=os.getloadavg(),
        device=str(jax.devices()[0]),
        runtime=runtime,
        design="uniform (paper Table 2, paper gains)",
        hub_inertias=[float(v) for v in scenario_of(manoeuvres[0], "a").hub_inertias],
        manoeuvres={m: MANOEUVRES[m] for m in manoeuvres},
        variants=VARIANTS,
        note="J_s: wall time of one jitted J (best of repeats; the tight solves: one call after compiling)",
    )
    print()
    print(table(result))
    if args.json:
        write_json(args.json, result, indent=1)
    return result


if __name__ == "__main__":
    main()
