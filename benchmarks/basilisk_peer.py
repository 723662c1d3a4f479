"""Basilisk, the astrodynamics framework, as a peer of csid_jax's 3-D model: its nearest model
of the 3-D guide spacecraft against csid_jax's, run time against J, finite differences
against the adjoint gradient.

    python -m benchmarks.basilisk_peer --basilisk-python .venv-basilisk/bin/python
        [--json docs/data/bench_basilisk.json] [--quick] [--steps 0.1,0.01] [--repeats R]

The spacecraft is examples/spatial_spacecraft.py's (docs/own-spacecraft-3d.md): a 300 kg
hub (150, 220, 260 kg m^2) with a 15 m beam in a 500 km orbit, slewing 30 degrees about
the hub axis (0.4, 0.4, 1) in 60 s, J to 120 s, reference="design", at
`csid_jax.starting_point` (`--quick`: the example's --quick spacecraft, 3 sections, 1 + 1
modes, J to 15 s, one repeat). Basilisk runs in its own environment
(`benchmarks/peers/basilisk-requirements.txt`), in a subprocess
(`benchmarks/peers/basilisk_model.py`); everything it needs from the design is computed
here: the panel that stands for the beam (`panel_parameters`: the beam's mass, first and
second moments about the root, a spring that gives the beam's first clamped frequency),
csid_jax's rigid reference sampled at the task step (`reference_samples`), and both for
each of the 2 n designs of the central finite differences.

Per task step (Basilisk's fixed RK4 step, and its control period): Basilisk's one run
(build, initialize, execute) over csid_jax's compiled J (`run_over_J`), its 2 n-run
central-difference gradient over csid_jax's compiled adjoint gradient
(`fd_grad_over_grad`; >= 1: csid_jax faster), J of both, and the trajectories' peaks.
The csid_jax timings are taken in rounds around each Basilisk call (`best_times`), so the
ratios come from one run. docs/basilisk_peer.md has what maps to what.

JSON: `csid.{J, J_terms, J_s, grad_s, compile_J_s, compile_grad_s, gradient, summary}`,
`peers.basilisk.model.{panel, panel_clamped_frequency, beam_first_frequency, csid,
panel_model}` (the last two: the first flexible pole, `free` and `closed_loop`) and
`peers.basilisk.step_<dt>.{J, J_terms, summary, run_s, execute_s, law_s, fd_s,
fd_gradient, run_over_J, fd_grad_over_grad, J_rel_diff, fd_gradient_cosine}`.
"""

from __future__ import annotations

import json
import math
import subprocess
import tempfile
import time
from pathlib import Path

import diffrax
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
    compile_time,
    count,
    parse_arguments,
    real,
    write_json,
)

MODEL_SCRIPT = Path(__file__).resolve().parent / "peers" / "basilisk_model.py"
"""The Basilisk side, run by the Basilisk environment's Python."""
DEFAULT_PYTHON = ".venv-basilisk/bin/python"
STEPS = (0.1, 0.01)
"""Basilisk's task steps (s): its RK4 step and the control law's period."""
FD_RELATIVE_STEP = 1e-4
"""Central differences over gamma_i +- h_i, h_i = this times |gamma_i|."""
REFERENCE_TOLERANCE = 1e-12
"""rtol = atol of the reference solves: tight, so the step control's choices do not
leak into the finite differences (the reference moves with the areas)."""


def panel_parameters(gamma, scenario: cj.SpatialScenario) -> dict:
    """The hinged rigid panel that stands for the beam of design `gamma` `(n_design,)`.

    From the beam's mass points (x from the root, along a1): mass m = sum m_p, hinge to
    centre d = sum m_p x_p / m, inertia about the hinge I_H = sum m_p x_p^2 (so about its
    centre I_S = I_H - m d^2, about both transverse axes; 0 about a1, as the beam's points
    lie on it), and the spring k = omega_1^2 I_H: the panel, hinged to a clamped hub,
    swings at the beam's first in-plane cantilever frequency omega_1. Floats: `mass` (kg),
    `d` (m), `inertia_cm` (3,) about s1 (a1), s2 (the hinge axis a3), s3 (a2), kg m^2,
    `inertia_hinge`, `k` (N m/rad), `beam_frequency` (rad/s), `first_moment` (kg m),
    `beam_mass` (kg)."""
    xi, _ = scenario.design.split(jnp.asarray(gamma, dtype=jnp.float64))
    beam = cj.spatial_spacecraft(xi, scenario).beam
    mass_p, x = np.asarray(beam.point_mass), np.asarray(beam.point_x)
    mass = float(np.sum(mass_p))
    first = float(np.sum(mass_p * x))
    hinge = float(np.sum(mass_p * x**2))
    d = first / mass
    centre = hinge - mass * d**2
    omega_1 = float(beam.omega[0])  # the in-plane family comes first
    return {
        "mass": mass,
        "d": d,
        "inertia_cm": [0.0, centre, centre],
        "inertia_hinge": hinge,
        "k": omega_1**2 * hinge,
        "beam_frequency": omega_1,
        "first_moment": first,
        "beam_mass": float(beam.mass),
    }


def panel_frequency(panel: dict) -> float:
    """The panel's clamped frequency sqrt(k / (I_S + m d^2)), rad/s (Basilisk's hinge
    equation with the hub held)."""
    return math.sqrt(panel["k"] / (panel["inertia_cm"][1] + panel["mass"] * panel["d"] ** 2))


def fd_designs(gamma, relative_step: float = FD_RELATIVE_STEP) -> tuple[list, list[float]]:
    """`(designs, steps)`: gamma, then gamma + h_i e_i and gamma - h_i e_i for each i in
    turn (1 + 2 n designs `(n_design,)`), and the steps h_i = relative_step |gamma_i|."""
    gamma = np.asarray(gamma, dtype=float)
    steps = [relative_step * max(abs(g), 1e-12) for g in gamma]
    designs = [gamma]
    for i, h in enumerate(steps):
        for sign in (1.0, -1.0):
            design = gamma.copy()
            design[i] += sign * h
            designs.append(design)
    return designs, steps


def reference_scenario(scenario: cj.SpatialScenario) -> cj.SpatialScenario:
    """`scenario` for the reference solves: one mode per bending family (the rigid
    reference has none; the flexible spacecraft solved beside it then sets no small
    steps) and tight tolerances (`REFERENCE_TOLERANCE`)."""
    values = cj.scenario_to_mapping(scenario)
    values.update(n_modes=1, n_modes_out=1, rtol=REFERENCE_TOLERANCE, atol=REFERENCE_TOLERANCE)
    for name in ("eta0", "eta_rate0", "eta0_out", "eta_rate0_out"):
        values.pop(name, None)
    return cj.scenario_from_mapping(values)


@eqx.filter_jit
def _reference_path(gamma, scenario, ts):
    field = cj.closed_loop(gamma, scenario)
    controller = diffrax.ClipStepSizeController(
        diffrax.PIDController(rtol=scenario.rtol, atol=scenario.atol * cj.state_scales(scenario)),
        jump_ts=cj.model_of(scenario).jump_times(scenario),
    )
    sol = diffrax.diffeqsolve(
        diffrax.ODETerm(field),
        cj.SOLVERS[scenario.solver](),
        0.0,
        scenario.t_final,
        None,
        cj.initial_state(scenario),
        saveat=diffrax.SaveAt(ts=ts),
        stepsize_controller=controller,
        max_steps=scenario.max_steps,
    )
    _, (_, q, _, omega), _ = jax.vmap(field.layout.split)(sol.ys)
    q = q / jnp.linalg.norm(q, axis=1, keepdims=True)
    return q, omega, jax.vmap(field.reference_torque)(ts)


def reference_samples(gamma, scenario: cj.SpatialScenario, ts) -> dict:
    """csid_jax's rigid reference of design `gamma` at the times `ts` (s): `q` (times, 4)
    its q_NB (scalar first), `omega` (times, 3) its inertial angular velocity in its hub
    axes (rad/s), `torque` (times, 3) T_rb in hub axes (N m). Solved by csid_jax's vector
    field on `reference_scenario(scenario)`."""
    q, omega, torque = _reference_path(
        jnp.asarray(gamma, dtype=jnp.float64),
        reference_scenario(scenario),
        jnp.asarray(ts, dtype=jnp.float64),
    )
    return {"q": np.asarray(q), "omega": np.asarray(omega), "torque": np.asarray(torque)}


# ---------------------------------------------------------------------------------------
# The two models' first flexible mode, linearized at rest (mu = 0).


def _first_flexible_pole(eigenvalues, weights, near: float) -> dict:
    """Frequency |lambda| (rad/s) and damping ratio of the pole nearest `near` among the
    oscillatory ones whose eigenvector is mostly the first in-plane mode (`weights`)."""
    candidates = [
        (abs(abs(lam) - near), lam)
        for lam, w in zip(eigenvalues, weights, strict=True)
        if lam.imag > 1e-9 and w > 0.5
    ]
    lam = min(candidates, key=lambda c: c[0])[1]
    return {"frequency": float(abs(lam)), "damping": float(-lam.real / abs(lam))}


@eqx.filter_jit
def _jacobian(field, t, y):
    return jax.jacfwd(lambda state: field(t, state, None))(y)


def csid_first_mode(gamma, scenario: cj.SpatialScenario) -> dict:
    """csid_jax's first in-plane flexible pole, hub free and no gravity (mu = 0),
    linearized at rest after the slew: `free` with the gains zero, `closed_loop` with the
    design's (the Jacobian of the flexible spacecraft's vector field; the rigid reference
    held)."""
    still = eqx.tree_at(lambda s: s.mu, scenario, 0.0)
    xi, gains = scenario.design.split(jnp.asarray(gamma, dtype=jnp.float64))
    n = scenario.n_modes + scenario.n_modes_out
    omega_1 = float(cj.spatial_spacecraft(xi, scenario).beam.omega[0])
    out = {}
    for name, g in (("free", jnp.zeros_like(gains)), ("closed_loop", gains)):
        field = cj.closed_loop(scenario.design.join(xi, g), still)
        size = field.layout.n_flexible
        jac = _jacobian(field, still.t_final, cj.initial_state(still))
        values, vectors = np.linalg.eig(np.asarray(jac)[:size, :size])
        eta = np.abs(vectors[7 : 7 + n])  # after delta (3) and q (4)
        weights = eta[0] / np.maximum(np.sum(eta, 0), 1e-300)
        out[name] = _first_flexible_pole(values, weights, omega_1)
    return out


def panel_first_mode(gamma, scenario: cj.SpatialScenario, panel: dict) -> dict:
    """The panel model's flexible pole, linearized at rest in the plane (hub translation
    along a2, its rotation about a3, the hinge angle; mu = 0): `free` and `closed_loop`
    as `csid_first_mode`. The tip force enters by the generalized forces Basilisk's run
    applies (basilisk_model.py)."""
    _, (g1, g2, g3, g4) = scenario.design.split(np.asarray(gamma, dtype=float))
    r_h, length = float(scenario.hub_radius), float(scenario.beam_length)
    a = np.array([1.0, r_h + panel["d"], panel["d"]])  # the panel centre's a2 motion
    b = np.array([0.0, 1.0, 1.0])  # the panel's rotation about a3
    mass = np.diag([float(scenario.hub_mass), float(scenario.hub_inertia), 0.0])
    mass = mass + panel["mass"] * np.outer(a, a) + panel["inertia_cm"][1] * np.outer(b, b)
    out = {}
    for name, (k1, k2, k3, k4) in (("free", (0, 0, 0, 0)), ("closed_loop", (g1, g2, g3, g4))):
        stiffness = np.diag([0.0, k1, panel["k"]])
        damping = np.diag([0.0, k2, 0.0])
        arms = length * np.array([1.0, r_h + length, length])  # F's generalized forces per unit v
        stiffness[:, 2] += k3 * arms
        damping[:, 2] += k4 * arms
        inverse = np.linalg.inv(mass)
        system = np.block(
            [[np.zeros((3, 3)), np.eye(3)], [-inverse @ stiffness, -inverse @ damping]]
        )
        values = np.linalg.eigvals(system)
        out[name] = _first_flexible_pole(values, np.ones(values.size), panel["beam_frequency"])
    return out


# ---------------------------------------------------------------------------------------
# Side by side.


def trajectory_summary(trajectory: cj.SpatialTrajectory) -> dict:
    """The figures Basilisk's run reports too (basilisk_model.py), from csid_jax's
    trajectory: peak hub torque per axis and its norm (N m), peak tip deflection in the
    orbit plane (and out of it, which the panel does not have; m), peak tip force (N),
    final and peak attitude error |phi| (deg)."""
    torque = np.asarray(trajectory.torque)
    tip = np.abs(np.asarray(trajectory.tip_deflection))
    phi = np.linalg.norm(np.asarray(trajectory.attitude_error), axis=1)
    return {
        "samples": int(torque.shape[0]),
        "peak_torque": np.max(np.abs(torque), 0).tolist(),
        "peak_torque_norm": float(np.max(np.linalg.norm(torque, axis=1))),
        "peak_tip_deflection": float(np.max(tip[:, 0])),
        "peak_tip_deflection_out_of_plane": float(np.max(tip[:, 1])),
        "peak_tip_force": float(np.max(np.linalg.norm(np.asarray(trajectory.force), axis=1))),
        "final_attitude_error_deg": float(np.degrees(phi[-1])),
        "peak_attitude_error_deg": float(np.degrees(np.max(phi))),
    }


def basilisk_input(scenario, step: float, panels, designs, fd_steps, reference_of, **options):
    """The input of basilisk_model.py for task step `step` (s): the scenario's numbers,
    each design's gains, panel and reference index; `options` (`reference_file`,
    `repeats`, `fd`, `panel_model`, ...) on top."""
    n = scenario.design.n_sections
    return {
        "step": step,
        "t_final": float(scenario.t_final),
        "mu": float(scenario.mu),
        "orbit_radius": float(scenario.orbit_radius),
        "hub": {
            "mass": float(scenario.hub_mass),
            "inertia": np.asarray(scenario.hub_inertias, dtype=float).tolist(),
            "radius": float(scenario.hub_radius),
        },
        "beam_length": float(scenario.beam_length),
        "lever_arm": float(scenario.lever_arm),
        "weights": {
            name: float(getattr(scenario, name)) for name in ("w_q", "w_r", "w_s", "mass_weight")
        },
        "designs": [
            {
                "gains": np.asarray(design[n:], dtype=float).tolist(),
                "panel": {key: panel[key] for key in ("mass", "d", "inertia_cm", "k")},
                "beam_mass": panel["beam_mass"],
                "reference": index,
            }
            for design, panel, index in zip(designs, panels, reference_of, strict=True)
        ],
        "fd_steps": list(fd_steps),
        **options,
    }


def run_basilisk(python: str, spec: dict, folder: Path, timeout: float = 3600.0) -> dict:
    """basilisk_model.py on `spec` under the Basilisk environment's `python`: its output."""
    spec_path, out_path = folder / "basilisk_input.json", folder / "basilisk_output.json"
    spec_path.write_text(json.dumps(spec))
    done = subprocess.run(
        [python, str(MODEL_SCRIPT), str(spec_path), "--out", str(out_path)],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    if done.returncode != 0:
        raise RuntimeError(f"basilisk_model.py failed ({done.returncode}):\n{done.stderr[-3000:]}")
    return json.loads(out_path.read_text())


def write_references(path: Path, references: list[dict], sample_step: float) -> None:
    """The reference samples as the .npz basilisk_model.py reads."""
    np.savez(
        path,
        q=np.stack([r["q"] for r in references]),
        omega=np.stack([r["omega"] for r in references]),
        torque=np.stack([r["torque"] for r in references]),
        sample_step=sample_step,
    )


def _cosine(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


def measure(args) -> dict:
    """Everything `main` reports (the JSON's layout: the module docstring)."""
    steps = sorted(args.steps, reverse=True)
    sample_step = min(steps)
    clock = time.perf_counter()
    scenario, gamma = cj.starting_point(guide_scenario(args.quick))
    gamma = np.asarray(gamma)
    n_samples = int(round(float(scenario.t_final) / sample_step)) + 1
    ts = np.arange(n_samples) * sample_step
    results = {"scenario": {"quick": args.quick, "n_design": int(gamma.size), "steps": steps}}
    results["scenario"]["starting_point_s"] = time.perf_counter() - clock

    # The csid side of every Basilisk run: panels and references of the 1 + 2 n designs.
    clock = time.perf_counter()
    designs, fd_steps = fd_designs(gamma)
    panels = [panel_parameters(design, scenario) for design in designs]
    n = scenario.design.n_sections
    reference_of = [0] + [1 + j if j // 2 < n else 0 for j in range(2 * gamma.size)]
    area_designs = [designs[0]] + designs[1 : 1 + 2 * n]
    references = [reference_samples(design, scenario, ts) for design in area_designs]
    results["scenario"]["references_s"] = time.perf_counter() - clock

    J = eqx.filter_jit(cj.performance_index)
    grad = eqx.filter_jit(jax.grad(cj.performance_index))
    simulate = eqx.filter_jit(cj.simulate)
    csid = {"compile_J_s": compile_time(J, gamma, scenario)}
    csid["compile_grad_s"] = compile_time(grad, gamma, scenario)
    trajectory = simulate(jnp.asarray(gamma), scenario, jnp.asarray(ts))
    costs = np.asarray(trajectory.costs)[-1]
    csid["J"] = float(J(gamma, scenario))
    csid["J_terms"] = {
        name: 0.5 * float(getattr(scenario, w)) * float(c)
        for name, w, c in zip("QRS", ("w_q", "w_r", "w_s"), costs, strict=True)
    }
    csid["gradient"] = np.asarray(grad(gamma, scenario)).tolist()
    csid["summary"] = trajectory_summary(trajectory)
    calls = {"J_s": (J, (gamma, scenario)), "grad_s": (grad, (gamma, scenario))}

    def csid_round():
        for name, value in best_times(calls, 1).items():
            csid[name] = min(csid.get(name, math.inf), value)

    panel = panels[0]
    model = {
        "panel": panel,
        "panel_clamped_frequency": panel_frequency(panel),
        "beam_first_frequency": panel["beam_frequency"],
        "csid": csid_first_mode(gamma, scenario),
        "panel_model": panel_first_mode(gamma, scenario, panel),
    }
    peer = {"model": model}
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        write_references(folder / "references.npz", references, sample_step)
        for step in steps:
            csid_round()
            spec = basilisk_input(
                scenario,
                step,
                panels,
                designs,
                fd_steps,
                reference_of,
                reference_file=str(folder / "references.npz"),
                repeats=args.repeats,
                fd=not args.no_fd,
            )
            out = run_basilisk(args.basilisk_python, spec, folder, args.timeout)
            csid_round()
            peer[f"step_{step:g}"] = out
    for step in steps:
        out = peer[f"step_{step:g}"]
        out["run_over_J"] = out["run_s"] / csid["J_s"]
        out["J_rel_diff"] = (out["J"] - csid["J"]) / csid["J"]
        if "fd" in out:
            out["fd_s"] = out["fd"]["wall_s"]
            out["fd_gradient"] = out["fd"]["gradient"]
            out["fd_grad_over_grad"] = out["fd_s"] / csid["grad_s"]
            out["fd_gradient_cosine"] = _cosine(out["fd_gradient"], csid["gradient"])
    results["csid"] = csid
    results["peers"] = {"basilisk": peer}
    return results


def print_tables(results: dict) -> None:
    """The side-by-side tables of `results` (markdown)."""
    csid, peer = results["csid"], results["peers"]["basilisk"]
    steps = results["scenario"]["steps"]
    runs = [peer[f"step_{s:g}"] for s in steps]
    model = peer["model"]
    print("\n| first in-plane flexible mode | csid_jax beam | Basilisk panel |")
    print("|---|---|---|")
    print(
        f"| clamped hub, frequency (rad/s) | {model['beam_first_frequency']:.6f} | "
        f"{model['panel_clamped_frequency']:.6f} |"
    )
    for name in ("free", "closed_loop"):
        c, p = model["csid"][name], model["panel_model"][name]
        print(
            f"| {name.replace('_', ' ')} hub, mu = 0: frequency (rad/s), damping | "
            f"{c['frequency']:.4f}, {c['damping']:.4f} | {p['frequency']:.4f}, {p['damping']:.4f} |"
        )
    head = " | ".join(f"Basilisk, step {s:g} s" for s in steps)
    print(f"\n| quantity | csid_jax | {head} |")
    print("|---|---|" + "---|" * len(steps))

    def row(label, value, peer_values):
        print(f"| {label} | {value} | " + " | ".join(peer_values) + " |")

    row("J", f"{csid['J']:.6g}", [f"{r['J']:.6g} ({r['J_rel_diff']:+.1%})" for r in runs])
    for term in "QRS":
        row(
            f"J's {term} term",
            f"{csid['J_terms'][term]:.5g}",
            [f"{r['J_terms'][term]:.5g}" for r in runs],
        )
    cs = csid["summary"]
    row(
        "peak hub torque per axis (N m)",
        ", ".join(f"{v:.4g}" for v in cs["peak_torque"]),
        [", ".join(f"{v:.4g}" for v in r["summary"]["peak_torque"]) for r in runs],
    )
    for key, label in (
        ("peak_torque_norm", "peak |hub torque| (N m)"),
        ("peak_tip_deflection", "peak tip deflection in the orbit plane (m)"),
        ("peak_tip_force", "peak |tip force| (N)"),
        ("peak_attitude_error_deg", "peak attitude error (deg)"),
        ("final_attitude_error_deg", "final attitude error (deg)"),
    ):
        row(label, f"{cs[key]:.4g}", [f"{r['summary'][key]:.4g}" for r in runs])
    row(
        "peak tip deflection out of the plane (m)",
        f"{cs['peak_tip_deflection_out_of_plane']:.4g}",
        ["0 (no such motion)" for _ in runs],
    )
    row(
        "one J (s): csid compiled J; Basilisk build + run",
        f"{csid['J_s']:.3f}",
        [f"{r['run_s']:.3f} (law {r['law_s']:.3f})" for r in runs],
    )
    row("run_over_J", "1", [f"**{r['run_over_J']:.3g}**" for r in runs])
    if all("fd" in r for r in runs):
        n = len(runs[0]["fd_gradient"])
        row(
            f"gradient (s): csid adjoint; Basilisk {2 * n}-run central FD",
            f"{csid['grad_s']:.3f}",
            [f"{r['fd_s']:.2f}" for r in runs],
        )
        row("fd_grad_over_grad", "1", [f"**{r['fd_grad_over_grad']:.3g}**" for r in runs])
        row(
            "cosine(FD gradient, csid gradient)",
            "1",
            [f"{r['fd_gradient_cosine']:.3f}" for r in runs],
        )
    print(
        f"\ncsid_jax compile: J {csid['compile_J_s']:.1f} s, gradient {csid['compile_grad_s']:.1f} s; "
        f"starting point {results['scenario']['starting_point_s']:.1f} s, "
        f"panels and references {results['scenario']['references_s']:.1f} s."
    )


def _steps(text: str) -> list[float]:
    """`--steps`: comma-separated task steps > 0, s."""
    import argparse

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be comma-separated numbers, got {text!r}") from None
    if not values or any(not (math.isfinite(v) and v > 0) for v in values):
        raise argparse.ArgumentTypeError(f"every step must be a number > 0, got {text!r}")
    return values


def make_parser():
    parser = benchmark_parser("basilisk_peer", __doc__)
    parser.add_argument(
        "--basilisk-python",
        default=DEFAULT_PYTHON,
        help="the Basilisk environment's Python (default: %(default)s)",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="the example's --quick spacecraft (3 sections, 1 + 1 modes, J to 15 s), 1 repeat",
    )
    parser.add_argument(
        "--steps",
        type=_steps,
        default=",".join(f"{s:g}" for s in STEPS),
        help="Basilisk's task steps, s, each a multiple of the smallest (default: %(default)s)",
    )
    parser.add_argument(
        "--repeats", type=count(1), default=None, help="timing repeats (default: 3; --quick: 1)"
    )
    parser.add_argument(
        "--no-fd", action="store_true", help="skip Basilisk's finite-difference gradient"
    )
    parser.add_argument(
        "--timeout",
        type=real(0.0, above=True),
        default=3600.0,
        help="limit of one Basilisk subprocess, s (default: %(default)s)",
    )
    add_output_arguments(parser, "the results")
    return parser


def main(argv=None):
    parser = make_parser()
    args = parse_arguments(parser, argv)
    if not Path(args.basilisk_python).exists():
        parser.error(
            f"--basilisk-python {args.basilisk_python} not found; set the environment up with "
            "python -m venv .venv-basilisk && .venv-basilisk/bin/pip install -r "
            "benchmarks/peers/basilisk-requirements.txt"
        )
    smallest = min(args.steps)
    if any(abs(s / smallest - round(s / smallest)) > 1e-9 for s in args.steps):
        parser.error(f"--steps: each step must be a multiple of the smallest, {smallest:g} s")
    args.repeats = args.repeats or (1 if args.quick else 3)
    results = {"runtime": apply_runtime(args), "settings": vars(args)}
    results.update(measure(args))
    print_tables(results)
    if args.json:
        write_json(args.json, results, indent=1)


if __name__ == "__main__":
    main()
