"""Gradient of J over every design variable: autodiff against finite differences.

    python -m benchmarks.gradients [--quick] [--json PATH]

Methods: reverse mode (jax.grad through J's default, the discrete adjoint), diffrax's own
reverse mode (`reverse_checkpoint`, `csid_jax.checkpoint_adjoint`), forward mode
(jax.jacfwd through diffrax.ForwardMode), forward differences (n + 1 solves for n design
variables, as the paper) and central differences (2 n solves) at several relative steps.
Accuracy is measured against a reference gradient: Richardson-extrapolated central
differences at tightened solver tolerances (rtol = atol = 1e-12; 1e-9 with --quick),
which removes the O(h^2) truncation error and most of the solver noise; the table also
shows how far autodiff at those tolerances is from it. J's noise floor is the scatter of
J about a straight line under perturbations of 1e-9 relative; it sets the best FD steps
(sqrt(noise) forward, noise^(1/3) central).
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

from ._programs import grad, grad_checkpoint
from ._timing import (
    add_output_arguments,
    apply_runtime,
    benchmark_parser,
    best_times,
    compile_time,
    parse_arguments,
    write_json,
)
from .peers import parameters
from .peers.numpy_peer import peer_cost, peer_fd_gradient

_J = eqx.filter_jit(cj.performance_index)
_jacfwd = eqx.filter_jit(
    jax.jacfwd(lambda g, s: cj.performance_index(g, s, adjoint=diffrax.ForwardMode()))
)


def _steps(gamma, rel):
    return rel * np.maximum(np.abs(np.asarray(gamma)), 1e-2)


def forward_difference(gamma, scenario, rel):
    h = _steps(gamma, rel)
    j0 = float(_J(gamma, scenario))
    return np.array(
        [(float(_J(gamma.at[i].add(h[i]), scenario)) - j0) / h[i] for i in range(gamma.size)]
    )


def central_difference(gamma, scenario, rel):
    h = _steps(gamma, rel)
    return np.array(
        [
            (
                float(_J(gamma.at[i].add(h[i]), scenario))
                - float(_J(gamma.at[i].add(-h[i]), scenario))
            )
            / (2 * h[i])
            for i in range(gamma.size)
        ]
    )


def reference_gradient(gamma, scenario, rel=1e-3, tol=1e-12):
    tight = eqx.tree_at(lambda s: (s.rtol, s.atol), scenario, (jnp.asarray(tol), jnp.asarray(tol)))
    coarse = central_difference(gamma, tight, 2 * rel)
    fine = central_difference(gamma, tight, rel)
    return (4 * fine - coarse) / 3, tight


def noise_floor(gamma, scenario, n=11, rel=1e-9):
    """Relative scatter of J about its linear trend along a random direction."""
    direction = np.asarray(jax.random.normal(jax.random.PRNGKey(1), gamma.shape))
    direction = rel * direction * np.maximum(np.abs(np.asarray(gamma)), 1e-2)
    ks = np.arange(n) - n // 2
    values = np.array([float(_J(gamma + k * direction, scenario)) for k in ks])
    residual = values - np.polyval(np.polyfit(ks, values, 1), ks)
    return float(np.std(residual) / abs(values[n // 2]))


def _timed(fn, *args):
    start = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - start


def _error(g, ref):
    g, ref = np.asarray(g), np.asarray(ref)
    return {
        "rel_norm_error": float(np.linalg.norm(g - ref) / np.linalg.norm(ref)),
        "max_component_rel_error": float(
            np.max(np.abs(g - ref) / np.maximum(np.abs(ref), 1e-3 * np.abs(ref).max()))
        ),
    }


def benchmark_design(gamma, scenario, steps, repeats, reference_tol=1e-12) -> dict:
    out = {"gamma": [float(v) for v in gamma]}
    out["compile_J_s"] = compile_time(_J, gamma, scenario)
    out["J"] = float(_J(gamma, scenario))
    out["compile_reverse_s"] = compile_time(grad, gamma, scenario)
    out["compile_forward_s"] = compile_time(_jacfwd, gamma, scenario)
    reverse = np.asarray(grad(gamma, scenario))
    forward = np.asarray(_jacfwd(gamma, scenario))
    checkpoint = np.asarray(grad_checkpoint(gamma, scenario))
    out["reverse_vs_checkpoint_rel"] = float(
        np.linalg.norm(reverse - checkpoint) / np.linalg.norm(checkpoint)
    )
    ref, tight = reference_gradient(gamma, scenario, tol=reference_tol)
    out["reference_tol"] = reference_tol
    out["reference_gradient"] = [float(v) for v in ref]
    out["autodiff_at_tight_tolerance_vs_reference"] = _error(grad(gamma, tight), ref)
    # J and the autodiff gradients in the same interleaved rounds, for their ratios.
    timed = {"J": _J, "reverse": grad, "reverse_checkpoint": grad_checkpoint, "forward": _jacfwd}
    times = best_times({name: (fn, (gamma, scenario)) for name, fn in timed.items()}, repeats)
    out["J_s"] = times["J"]
    methods = {
        "reverse": (reverse, times["reverse"]),
        "reverse_checkpoint": (checkpoint, times["reverse_checkpoint"]),
        "forward": (forward, times["forward"]),
    }
    for rel in steps:
        methods[f"forward_fd_{rel:g}"] = _timed(forward_difference, gamma, scenario, rel)
        methods[f"central_fd_{rel:g}"] = _timed(central_difference, gamma, scenario, rel)
    out["methods"] = {
        name: {
            "time_s": t,
            "time_over_J": t / out["J_s"],
            **_error(g, ref),
            "gradient": [float(v) for v in g],
        }
        for name, (g, t) in methods.items()
    }
    rev_t = out["methods"]["reverse"]["time_s"]
    for name in out["methods"]:
        out["methods"][name]["time_over_reverse"] = out["methods"][name]["time_s"] / rev_t
    noise = noise_floor(gamma, scenario)
    out["noise_floor_rel"] = noise
    out["best_forward_step_rel"] = float(np.sqrt(noise))
    out["best_central_step_rel"] = float(np.cbrt(noise))
    return out


def peer_speed(gamma, reverse_s, j_s, full: bool) -> dict:
    """The NumPy/SciPy peer's J and central-FD gradient at the nominal scenario (its own
    numbers, `benchmarks.peers.parameters`) against csid_jax's J and adjoint."""
    p = parameters.numbers()
    rtol = p["rtol"]
    (j_peer, steps), t_j = _timed(
        lambda: peer_cost(np.asarray(gamma), p, rtol=rtol, atol=rtol, return_steps=True)
    )
    out = {
        "peer_J": j_peer,
        "peer_steps": steps,
        "peer_J_s": t_j,
        "csid_J_s": j_s,
        "csid_reverse_s": reverse_s,
    }
    if full:
        _, t_g = _timed(lambda: peer_fd_gradient(np.asarray(gamma), p, rtol=rtol, atol=rtol))
        out["peer_fd_gradient_measured"] = True
    else:
        t_g = 2 * np.size(gamma) * t_j  # 2 n solves of the same cost
        out["peer_fd_gradient_measured"] = False
    out["peer_fd_gradient_s"] = t_g
    out["peer_J_over_csid_J"] = t_j / j_s
    out["peer_fd_gradient_over_csid_reverse"] = t_g / reverse_s
    return out


def make_parser() -> argparse.ArgumentParser:
    parser = benchmark_parser("gradients", __doc__)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="nominal design only, one FD step, reference at rtol 1e-9 (default: the full comparison)",
    )
    add_output_arguments(parser)
    return parser


def main(argv=None):
    parser = make_parser()
    args = parse_arguments(parser, argv)
    runtime = apply_runtime(args)
    scenario = cj.Scenario()
    designs = {"uniform": cj.initial_design("uniform")}
    if not args.quick:
        layout = scenario.design
        k1, k2 = jax.random.split(jax.random.PRNGKey(0))
        xi = jax.random.uniform(k1, (layout.n_sections,), minval=0.5, maxval=1.5)
        noise = jnp.exp(jax.random.uniform(k2, (layout.n_gains,), minval=-0.5, maxval=0.5))
        designs["random"] = layout.join(xi, layout.gains(cj.initial_design("uniform")) * noise)
    steps = (1e-3,) if args.quick else (1e-2, 1e-3, 1e-4, 1e-6, 1e-8)
    result = {
        "device": str(jax.devices()[0]),
        "runtime": runtime,
        "rtol": float(scenario.rtol),
        "designs": {},
    }
    for name, gamma in designs.items():
        r = benchmark_design(
            gamma,
            scenario,
            steps,
            repeats=1 if args.quick else 3,
            reference_tol=1e-9 if args.quick else 1e-12,
        )
        result["designs"][name] = r
        print(
            f"\n{name} design: J = {r['J']:.6f}, J time {r['J_s'] * 1e3:.0f} ms, noise floor {r['noise_floor_rel']:.1e} "
            f"(best step: forward {r['best_forward_step_rel']:.0e}, central {r['best_central_step_rel']:.0e})"
        )
        a = r["autodiff_at_tight_tolerance_vs_reference"]
        print(
            f"autodiff at rtol={r['reference_tol']:g} vs reference: rel error {a['rel_norm_error']:.1e}"
        )
        print(
            f"discrete adjoint vs diffrax's reverse mode: rel error {r['reverse_vs_checkpoint_rel']:.1e}"
        )
        print(
            f"{'method':<22}{'time (s)':>10}{'/ J':>8}{'/ reverse':>11}{'rel error':>12}{'max comp err':>14}"
        )
        for m, v in r["methods"].items():
            print(
                f"{m:<22}{v['time_s']:>10.3f}{v['time_over_J']:>8.1f}{v['time_over_reverse']:>11.2f}"
                f"{v['rel_norm_error']:>12.1e}{v['max_component_rel_error']:>14.1e}"
            )
        print(
            f"compile: J {r['compile_J_s']:.1f} s, reverse {r['compile_reverse_s']:.1f} s, forward {r['compile_forward_s']:.1f} s"
        )
    if args.quick:  # the peer's solves alone take ~10 s per J; run it in the full benchmark
        print("\npeer: skipped with --quick")
        return _write(result, args.json)
    nominal = result["designs"]["uniform"]
    peer = peer_speed(
        designs["uniform"], nominal["methods"]["reverse"]["time_s"], nominal["J_s"], True
    )
    result["peer"] = peer
    print(
        f"\npeer (NumPy + solve_ivp DOP853, rtol {float(scenario.rtol):g}): J = {peer['peer_J']:.6f} in "
        f"{peer['peer_J_s']:.2f} s ({peer['peer_steps']} steps); FD gradient {peer['peer_fd_gradient_s']:.1f} s"
        f" ({'measured' if peer['peer_fd_gradient_measured'] else '2 n x J'})"
    )
    print(
        f"peer J / csid_jax J = {peer['peer_J_over_csid_J']:.1f}; peer FD gradient / csid_jax adjoint gradient = "
        f"{peer['peer_fd_gradient_over_csid_reverse']:.0f}"
    )
    return _write(result, args.json)


def _write(result, path):
    if path:
        write_json(path, result, indent=2)
    return result


if __name__ == "__main__":
    main()
