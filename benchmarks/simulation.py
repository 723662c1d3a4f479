"""Cost of one J evaluation against the integrator floor, compile times, scaling, and the
throughput of sampled J's (robust design) by `jax.vmap` against a Python loop.

    python -m benchmarks.simulation [--quick] [--sections nominal scaling batch appendages]
        [--batch-sizes 1 8 32 128] [--batch-workers 2] [--repeats R] [--json PATH] [--plot PATH]

The floor is the same diffrax solver taking the same number of steps (constant step
size) on the trivial vector field dy/dt = -y of the same state size. The batch section
evaluates J (and the gradient of its mean) on N samples of `csid_jax.paper_uncertainty()`
(Sobol, seed 0) of the nominal scenario at the uniform design, on this process's core
and split over a local Dask cluster's workers, one core each.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import tempfile
import time
from pathlib import Path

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
    best_time,
    best_times,
    compile_time,
    count,
    parse_arguments,
    write_json,
)


def _decay(k, t, y, args):
    return -k * y


def integrator_floor(scenario: cj.Scenario, num_steps: int, size: int):
    """`(floor, floor_gradient, floor_discrete_gradient, args)`: the jitted trivial solve
    dy/dt = -k y with the same solver, steps and state size, and its reverse gradient with
    respect to (y0, k) by diffrax's reverse mode (one checkpoint per step, as J's was) and
    by the discrete adjoint (`csid_jax.solve_final_state`, J's now)."""
    solver = cj.SOLVERS[scenario.solver]()

    def trivial(y0, k, t1):
        sol = diffrax.diffeqsolve(
            diffrax.ODETerm(lambda t, y, k: -k * y),
            solver,
            0.0,
            t1,
            t1 / num_steps,
            y0,
            args=k,
            saveat=diffrax.SaveAt(t1=True),
            stepsize_controller=diffrax.ConstantStepSize(),
            max_steps=num_steps + 2,
        )
        return jnp.sum(sol.ys)

    def trivial_discrete(y0, k, t1):
        field = jax.tree_util.Partial(_decay, k)
        sol = cj.solve_final_state(
            field,
            solver,
            0.0,
            t1,
            y0,
            diffrax.ConstantStepSize(),
            max_steps=num_steps + 2,
            dt0=t1 / num_steps,
        )
        return jnp.sum(sol.ys)

    floor = jax.jit(trivial)
    floor_gradient = jax.jit(jax.grad(trivial, argnums=(0, 1)))
    floor_discrete_gradient = jax.jit(jax.grad(trivial_discrete, argnums=(0, 1)))
    return (
        floor,
        floor_gradient,
        floor_discrete_gradient,
        (jnp.ones(size), jnp.asarray(1e-3), scenario.t_final),
    )


def temp_memory_mb(jitted, *args) -> float:
    """XLA's temporary buffers of the compiled program, MB (`memory_analysis`): what a
    reverse pass keeps between its forward and backward sweeps lives here."""
    analysis = jitted.lower(*args).compile().compiled.memory_analysis()  # eqx wraps jax's Compiled
    return float(analysis.temp_size_in_bytes) / 1e6


def measure(scenario: cj.Scenario, gamma, repeats: int, with_grad: bool = True) -> dict:
    """J, the floor and (`with_grad`) every derivative's time at `gamma`: each compiled
    first, then timed in interleaved rounds (`best_times`), so their ratios come from the
    same rounds."""
    J = eqx.filter_jit(cj.performance_index)
    steps = eqx.filter_jit(lambda g, s: cj.cost_breakdown(g, s).num_steps)
    out = {"compile_J_s": compile_time(J, gamma, scenario)}
    out["num_steps"] = int(steps(gamma, scenario))
    size = cj.StateLayout(scenario.n_modes).size
    floor, floor_gradient, floor_discrete_gradient, args = integrator_floor(
        scenario, out["num_steps"], size
    )
    jax.block_until_ready(floor(*args))
    calls = {"J_s": (J, (gamma, scenario)), "floor_s": (floor, args)}
    if with_grad:
        direction = jnp.linspace(-1.0, 1.0, gamma.shape[0])
        hvp = eqx.filter_jit(
            lambda g, v, s: jax.jvp(lambda x: jax.grad(cj.performance_index)(x, s), (g,), (v,))[1]
        )
        hessian = eqx.filter_jit(jax.hessian(cj.performance_index))
        sens = eqx.filter_jit(cj.sensitivities)
        out["compile_grad_s"] = compile_time(grad, gamma, scenario)
        out["compile_hvp_s"] = compile_time(hvp, gamma, direction, scenario)
        out["compile_hessian_s"] = compile_time(hessian, gamma, scenario)
        out["compile_sensitivities_s"] = compile_time(sens, gamma, scenario)
        for warm in (floor_gradient, floor_discrete_gradient):
            jax.block_until_ready(warm(*args))
        jax.block_until_ready(grad_checkpoint(gamma, scenario))
        calls.update(
            grad_s=(grad, (gamma, scenario)),
            floor_grad_s=(floor_gradient, args),
            floor_discrete_grad_s=(floor_discrete_gradient, args),
            grad_checkpoint_s=(grad_checkpoint, (gamma, scenario)),
            hvp_s=(hvp, (gamma, direction, scenario)),
            hessian_s=(hessian, (gamma, scenario), max(1, repeats // 2)),
            sensitivities_s=(sens, (gamma, scenario)),
        )
    out.update(best_times(calls, repeats))
    out["J_over_floor"] = out["J_s"] / out["floor_s"]
    if with_grad:
        out["grad_over_J"] = out["grad_s"] / out["J_s"]
        out["floor_grad_over_floor"] = out["floor_grad_s"] / out["floor_s"]
        out["floor_discrete_grad_over_floor"] = out["floor_discrete_grad_s"] / out["floor_s"]
        out["backward_s"] = out["grad_s"] - out["J_s"]
        out["backward_over_floor"] = out["backward_s"] / out["floor_s"]
        out["grad_checkpoint_over_J"] = out["grad_checkpoint_s"] / out["J_s"]
        out["grad_memory_MB"] = temp_memory_mb(grad, gamma, scenario)
        out["grad_checkpoint_memory_MB"] = temp_memory_mb(grad_checkpoint, gamma, scenario)
        out["hvp_over_J"] = out["hvp_s"] / out["J_s"]
        out["hessian_over_grad"] = out["hessian_s"] / out["grad_s"]
        out["sensitivities_over_J"] = out["sensitivities_s"] / out["J_s"]
    return out


APPENDAGE_AXES = ((1.0, 0.0, 0.0), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
"""The appendages of `measure_appendages`: the paper's beam on a1, then the same beam on
-a1, then on a2, each clamped at the hub radius."""
APPENDAGES_TARGET = 3.0
"""Target: J with three appendages <= this many times J with one (linear growth)."""


def appendage_scenario(count: int) -> cj.AppendageScenario:
    """The paper's spacecraft in 3-D with `count` copies of its beam (`APPENDAGE_AXES`),
    one set of areas for all, slewing about (0.3, -0.5, 1)."""
    appendages = tuple(
        cj.Appendage(f"beam{k}", mount=axis, axis=axis, areas="beam")
        for k, axis in enumerate(APPENDAGE_AXES[:count])
    )
    return cj.AppendageScenario(appendages, slew_axis=jnp.array([0.3, -0.5, 1.0]))


APPENDAGE_TIP_RATE_GAIN = 0.045
"""G4 (N s/m) of `appendage_design`: within the bound N G4 l^2 / 4 <= G2 for N = 3 tip-rate
loops of arm l = r + L = 21 m and the paper's G2 = 15 N m s/rad (docs/appendages.md,
"Several tip actuators")."""


def appendage_design(gamma) -> jnp.ndarray:
    """The design of `measure_appendages`: `gamma`'s areas and hub gains (G1, G2), no tip
    position feedback (G3 = 0) and G4 = `APPENDAGE_TIP_RATE_GAIN`, so that no flexible mode
    grows with 1, 2 or 3 tip-actuated copies of the beam (three are barely damped). With
    the paper's G3, G4 a mode of two and of three copies grows, and the benchmark timed a
    diverging flight (docs/appendages.md, "Several tip actuators")."""
    gamma = jnp.asarray(gamma)
    return gamma.at[-2:].set(jnp.array([0.0, APPENDAGE_TIP_RATE_GAIN]))


def least_damping(gamma, scenario: cj.Scenario) -> tuple[float, float]:
    """`(zeta, |lambda| rad/s)` of the least damped mode above 0.1 rad/s of the closed
    loop linearized at its initial state (`cj.linearize`): the flexible modes and the
    quaternions' norm (-0.2 1/s, each pulled back to 1 at 0.1 1/s), not the orbit's nor
    the rigid attitude loop's (sqrt(G1 / I), about 0.03-0.05 rad/s on the paper's
    spacecraft); zeta < 0 is a growing mode."""
    lin = cj.linearize(gamma, scenario, "initial")
    least = int(lin.least_damped(above=0.1))
    return float(lin.damping_ratios[least]), float(lin.frequencies[least])


def measure_appendages(gamma, repeats: int, counts=(1, 2, 3)) -> dict:
    """J and its gradient with 1, 2, 3 appendages (`appendage_scenario`) at
    `appendage_design(gamma)`, timed in the same interleaved rounds: `<N>.J_over_one`,
    `<N>.grad_over_one`, the cost per step over one appendage's (`<N>.step_over_one`:
    the vector field's growth, without the change in step count), and the flight's
    stability: `<N>.least_damping_ratio` (with its `least_damped_rad_s`) and
    `<N>.max_tip_m`, the largest tip deflection |(v, w)| over the flight (sampled every
    0.5 s); the same three with `gamma`'s own tip gains in `<N>.own_tip_gains`."""
    given, gamma = jnp.asarray(gamma), appendage_design(gamma)
    J = eqx.filter_jit(cj.performance_index)
    steps = eqx.filter_jit(lambda g, s: cj.cost_breakdown(g, s).num_steps)
    tips = eqx.filter_jit(
        lambda g, s: jnp.max(
            jnp.linalg.norm(
                cj.simulate(g, s, jnp.linspace(0.0, s.t_final, 361)).tip_deflection, axis=-1
            )
        )
    )
    scenarios = {n: appendage_scenario(n) for n in counts}
    out: dict = {str(n): {} for n in counts}
    calls = {}
    for n, scenario in scenarios.items():
        part = out[str(n)]
        part["compile_J_s"] = compile_time(J, gamma, scenario)
        part["compile_grad_s"] = compile_time(grad, gamma, scenario)
        part["num_steps"] = int(steps(gamma, scenario))
        part["n_modes"] = int(cj.closed_loop(gamma, scenario).flexible.n_modes)
        part["least_damping_ratio"], part["least_damped_rad_s"] = least_damping(gamma, scenario)
        part["max_tip_m"] = float(tips(gamma, scenario))
        # The same flight with the given design's own tip gains (the paper's G3, G4).
        zeta, frequency = least_damping(given, scenario)
        part["own_tip_gains"] = {
            "least_damping_ratio": zeta,
            "least_damped_rad_s": frequency,
            "max_tip_m": float(tips(given, scenario)),
        }
        calls[f"{n}.J_s"] = (J, (gamma, scenario))
        calls[f"{n}.grad_s"] = (grad, (gamma, scenario))
    for name, seconds in best_times(calls, repeats).items():
        n, key = name.split(".")
        out[n][key] = seconds
    one = out[str(counts[0])]
    for n in counts:
        part = out[str(n)]
        part["J_over_one"] = part["J_s"] / one["J_s"]
        part["grad_over_one"] = part["grad_s"] / one["grad_s"]
        part["step_over_one"] = (part["J_s"] / part["num_steps"]) / (one["J_s"] / one["num_steps"])
    return out


def measure_spatial(gamma, planar_J_s: float, repeats: int) -> dict:
    """The 3-D model's J and gradient for the paper's in-plane slew (the same tolerances as
    the planar `nominal`, whose J took `planar_J_s`), and J of a 3-axis slew."""
    J = eqx.filter_jit(cj.performance_index)
    steps = eqx.filter_jit(lambda g, s: cj.cost_breakdown(g, s).num_steps)
    in_plane = cj.SpatialScenario()
    three_axis = cj.SpatialScenario(slew_axis=jnp.array([0.3, -0.5, 1.0]), roll0=0.05, pitch0=-0.03)
    out = {"compile_J_s": compile_time(J, gamma, in_plane)}
    out["num_steps"] = int(steps(gamma, in_plane))
    out["compile_grad_s"] = compile_time(grad, gamma, in_plane)
    out["compile_sensitivities_s"] = compile_time(eqx.filter_jit(cj.sensitivities), gamma, in_plane)
    out["three_axis_num_steps"] = int(steps(gamma, three_axis))
    calls = {
        "J_s": (J, (gamma, in_plane)),
        "grad_s": (grad, (gamma, in_plane)),
        "three_axis_J_s": (J, (gamma, three_axis)),
    }
    out.update(best_times(calls, repeats))
    out["J_over_planar_J"] = out["J_s"] / planar_J_s
    out["grad_over_J"] = out["grad_s"] / out["J_s"]
    return out


SECTIONS = ("nominal", "scaling", "batch", "appendages")
"""`--sections`: what `main` measures (all by default; `--quick`: nominal)."""
BATCH_SIZES = (1, 8, 32, 128)
"""The batch section's numbers of samples (`--batch-sizes`)."""
BATCH_TARGET_SIZE = 32
"""The batch size the targets are read at."""
SPEEDUP_TARGET = 4.0
"""Target: the vmapped batch's J per second >= this many times the loop's, per core."""
GRAD_TARGET = 3.0
"""Target: the gradient of the mean over the batch <= this many of the batch's J."""

loop_J = jax.jit(cj.performance_index)
"""The loop's J: one sample's scenario at a time. Its uncertain fields are traced leaves,
so every sample hits the one compiled program (`batch_setup.loop_compiles`)."""
loop_grad = jax.jit(jax.grad(cj.performance_index))
"""The loop's gradient (the discrete adjoint), one sample at a time."""
batch_J = jax.jit(cj.sampled_costs)
"""`(J, num_steps)` of every sample, `jax.vmap` over them (`csid_jax.sampled_costs`)."""


def _mean_J(gamma, scenario, samples):
    return jnp.mean(cj.sampled_costs(gamma, scenario, samples)[0])


batch_grad = jax.jit(jax.grad(_mean_J))
"""The gradient of the samples' mean J: one vmapped forward solve and its reverse pass."""


def _kept(fn, store: list):
    """`fn`, keeping its latest output in `store[0]` (to check it after timing)."""

    def call(*args):
        store[:] = [fn(*args)]
        return store[0]

    return call


def _relative(a, b) -> float:
    a, b = jnp.asarray(a), jnp.asarray(b)
    return float(jnp.max(jnp.abs(a - b)) / jnp.max(jnp.abs(b)))


def _loop_and_batch(per_sample, batched, gamma, scenario, scenarios, samples, repeats):
    """`(loop s, loop outputs, batch compile s, batch s, batch output)`: the best of
    `repeats` wall times of `per_sample` over `scenarios` (compiled once before) and of
    `batched` on `samples` (its compile timed first)."""
    jax.block_until_ready(per_sample(gamma, scenarios[0]))  # compiles on the first batch size only
    loop_out: list = []
    loop_s = best_time(
        _kept(lambda: [per_sample(gamma, s) for s in scenarios], loop_out), repeats=repeats
    )
    batch_out: list = []
    batch = _kept(batched, batch_out)
    compile_s = compile_time(batch, gamma, scenario, samples)
    batch_s = best_time(batch, gamma, scenario, samples, repeats=repeats)
    return loop_s, loop_out[0], compile_s, batch_s, batch_out[0]


def measure_batch(gamma, scenario: cj.Scenario, n: int, repeats: int) -> dict:
    """J per second and gradients per second over `n` samples on this process's core:
    the Python loop over `loop_J` / `loop_grad` against `batch_J` / `batch_grad`, each
    warmed up (compiled) first, then the best of `repeats` (gradients: of
    `max(1, repeats // 2)`) wall times, blocked until ready. The loop's per-sample
    scenarios are built before timing (the loop is timed at its fastest)."""
    samples = cj.paper_uncertainty().sample(scenario, n, method="sobol", seed=0)
    scenarios = [samples.scenario(scenario, samples.values[i]) for i in range(n)]
    grad_repeats = max(1, repeats // 2)
    out = {"n": n}

    loop_s, loop_values, compile_s, vmap_s, (J, steps) = _loop_and_batch(
        loop_J, batch_J, gamma, scenario, scenarios, samples, repeats
    )
    out.update(loop_s=loop_s, compile_vmap_J_s=compile_s, vmap_s=vmap_s)
    out["loop_J_per_s"] = n / loop_s
    out["vmap_J_per_s"] = n / vmap_s
    out["speedup_over_loop"] = out["vmap_J_per_s"] / out["loop_J_per_s"]
    out["J"] = [float(v) for v in J]
    out["vmap_vs_loop_J_rel"] = _relative(J, jnp.stack(loop_values))
    out["steps"] = [int(v) for v in steps]
    out["steps_mean"] = float(jnp.mean(steps))
    out["steps_max"] = int(jnp.max(steps))
    out["steps_max_over_mean"] = out["steps_max"] / out["steps_mean"]

    loop_s, loop_grads, compile_s, vmap_s, grad = _loop_and_batch(
        loop_grad, batch_grad, gamma, scenario, scenarios, samples, grad_repeats
    )
    out.update(loop_grad_s=loop_s, compile_vmap_grad_s=compile_s, vmap_grad_s=vmap_s)
    out["loop_grad_per_s"] = n / loop_s
    out["vmap_grad_per_s"] = n / vmap_s
    out["grad_speedup_over_loop"] = out["vmap_grad_per_s"] / out["loop_grad_per_s"]
    out["grad_mean_over_batch_J"] = out["vmap_grad_s"] / out["vmap_s"]
    out["vmap_vs_loop_grad_rel"] = _relative(grad, jnp.mean(jnp.stack(loop_grads), axis=0))
    return out


_WORKER_SCENARIO: list = []


def cluster_part(gamma, values, names) -> dict:
    """A Dask task: J and steps of the samples `values` (rows over the fields `names`) on
    the nominal scenario by `batch_J` (compiled once per shape in each worker), and the
    worker's own seconds for it."""
    if not _WORKER_SCENARIO:
        _WORKER_SCENARIO.append(cj.Scenario())
    samples = cj.ScenarioSamples(values=jnp.asarray(values), names=tuple(names))
    start = time.perf_counter()
    J, steps = jax.block_until_ready(batch_J(jnp.asarray(gamma), _WORKER_SCENARIO[0], samples))
    return {
        "J": [float(v) for v in J],
        "steps": [int(v) for v in steps],
        "s": time.perf_counter() - start,
    }


def measure_cluster(
    gamma, scenario: cj.Scenario, sizes, workers: int, repeats: int, cores: list[int]
) -> dict:
    """J per second of each batch size split into `workers` parts (`numpy.array_split`;
    fewer where the batch is smaller), each part vmapped on its own worker of a
    `distributed.LocalCluster(n_workers=workers, threads_per_worker=1)`, made and pinned
    (one worker per core of `cores`) by `experiments.engine.cluster.connect`. Each size is run
    once to compile on every worker, then the best of `repeats` round trips from submit
    to gathered results (Dask's own cost included) is timed.

    `cores`: the cores this process could use before `configure_cpu` pinned it; the
    cluster's processes are started from a thread allowed those (then this thread is
    pinned again), since a child inherits the affinity of the thread that starts it."""
    from distributed import wait

    from experiments.engine.cluster import connect

    part = importlib.import_module(
        "benchmarks.simulation"
    ).cluster_part  # by reference, also under -m
    pinned = os.sched_getaffinity(0) if hasattr(os, "sched_setaffinity") else None
    out = {"workers": workers, "sizes": {}}
    with tempfile.TemporaryDirectory() as folder, contextlib.ExitStack() as stack:
        if pinned is not None:
            os.sched_setaffinity(0, cores)
        try:
            client = stack.enter_context(connect(None, workers, Path(folder)))
        finally:
            if pinned is not None:
                os.sched_setaffinity(0, pinned)
        info = client.scheduler_info()["workers"]
        addresses = sorted(
            info, key=lambda a: str(info[a].get("name"))
        )  # workers 0, 1, ...: cores 0, 1, ...
        cores_of = client.run(
            lambda: sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
        )
        out["worker_cores"] = [cores_of[a] for a in addresses]
        gamma_np = np.asarray(gamma)

        def round_trip(parts, names):
            futures = [
                client.submit(part, gamma_np, p, names, workers=[a], pure=False)
                for p, a in zip(parts, addresses)
            ]
            wait(futures)
            return client.gather(futures)

        for n in sizes:
            samples = cj.paper_uncertainty().sample(scenario, n, method="sobol", seed=0)
            parts = [p for p in np.array_split(np.asarray(samples.values), workers) if len(p)]
            start = time.perf_counter()
            first = round_trip(parts, samples.names)  # compiles each part's shape on its worker
            compile_s = time.perf_counter() - start
            best, worker_s = float("inf"), None
            for _ in range(repeats):
                start = time.perf_counter()
                results = round_trip(parts, samples.names)
                elapsed = time.perf_counter() - start
                if elapsed < best:
                    best, worker_s = elapsed, [r["s"] for r in results]
            J = [v for r in first for v in r["J"]]
            out["sizes"][str(n)] = {
                "parts": [len(p) for p in parts],
                "compile_s": compile_s,
                "s": best,
                "J_per_s": n / best,
                "worker_s": worker_s,
                "J": J,
                "steps": [v for r in first for v in r["steps"]],
            }
    return out


def batch_targets(batch: dict) -> dict:
    """The issue's two targets at `BATCH_TARGET_SIZE` samples: measured value, target, met
    (None where that size was not measured)."""
    row = batch.get(str(BATCH_TARGET_SIZE))
    speedup = None if row is None else row["speedup_over_loop"]
    grad = None if row is None else row["grad_mean_over_batch_J"]
    return {
        "size": BATCH_TARGET_SIZE,
        "speedup_over_loop": {
            "value": speedup,
            "target": f">= {SPEEDUP_TARGET:g}",
            "met": None if row is None else speedup >= SPEEDUP_TARGET,
        },
        "grad_mean_over_batch_J": {
            "value": grad,
            "target": f"<= {GRAD_TARGET:g}",
            "met": None if row is None else grad <= GRAD_TARGET,
        },
    }


def print_batch(batch: dict, setup: dict, targets: dict) -> None:
    cluster = setup.get("cluster")
    print(
        f"batch: J over N samples of paper_uncertainty() (sobol, seed 0), uniform design, one core "
        f"{setup['cores']}; loop: {setup['loop_compiles']} compile(s) of jax.jit(performance_index)"
        + (
            f"; {cluster['workers']}-worker Dask cluster, worker cores {cluster['worker_cores']}"
            if cluster
            else ""
        )
    )
    for key, r in batch.items():
        line = (
            f"  N={key}: loop {r['loop_J_per_s']:.2f} J/s, vmap {r['vmap_J_per_s']:.2f} J/s = "
            f"{r['speedup_over_loop']:.2f}x loop; gradients: loop {r['loop_grad_per_s']:.2f}/s, "
            f"vmap {r['vmap_grad_per_s']:.2f}/s, grad of the mean {r['grad_mean_over_batch_J']:.2f} batch J; "
            f"steps {min(r['steps'])}-{r['steps_max']}, max/mean {r['steps_max_over_mean']:.3f} "
            f"(vmap's lockstep work over a loop's)"
        )
        if "cluster_vmap_J_per_s" in r:
            line += (
                f"; cluster {r['cluster_vmap_J_per_s']:.2f} J/s = {r['cluster_over_vmap']:.2f}x one core's vmap, "
                f"{r['cluster_speedup_over_loop_per_core']:.2f}x the loop per core"
            )
        print(line)
    for name, unit in (("speedup_over_loop", "x the loop"), ("grad_mean_over_batch_J", "batch J")):
        t = targets[name]
        if t["met"] is None:
            print(
                f"  target {name} {t['target']} at N={targets['size']}: not measured (N={targets['size']} not in --batch-sizes)"
            )
        else:
            print(
                f"  target {name} {t['target']} at N={targets['size']}: {t['value']:.2f} {unit}, {'met' if t['met'] else 'missed'}"
            )


def run_batch(
    gamma, scenario: cj.Scenario, sizes, workers: int, repeats: int, cores: list[int]
) -> tuple[dict, dict, dict]:
    """`(batch, batch_setup, batch_targets)` of the JSON: `batch[str(N)]` per size."""
    sizes = list(dict.fromkeys(sizes))  # each size once, in the order given
    batch = {str(n): measure_batch(gamma, scenario, n, repeats) for n in sizes}
    setup = {
        "sizes": list(sizes),
        "uncertainty": cj.paper_uncertainty().to_mapping(),
        "method": "sobol",
        "seed": 0,
        "repeats": repeats,
        "grad_repeats": max(1, repeats // 2),
        "cores": sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "loop_compiles": loop_J._cache_size(),
        "loop_grad_compiles": loop_grad._cache_size(),
    }
    if workers > 0:
        cluster = measure_cluster(gamma, scenario, sizes, workers, repeats, cores)
        setup["cluster"] = {"workers": workers, "worker_cores": cluster["worker_cores"]}
        for key, c in cluster["sizes"].items():
            r = batch[key]
            r["cluster_parts"] = c["parts"]
            r["cluster_s"] = c["s"]
            r["cluster_vmap_J_per_s"] = c["J_per_s"]
            r["cluster_worker_s"] = c["worker_s"]
            r["cluster_compile_s"] = c["compile_s"]
            r["cluster_over_vmap"] = c["J_per_s"] / r["vmap_J_per_s"]
            r["cluster_speedup_over_loop_per_core"] = c["J_per_s"] / workers / r["loop_J_per_s"]
            r["cluster_vs_vmap_J_rel"] = _relative(jnp.asarray(c["J"]), jnp.asarray(r["J"]))
    targets = batch_targets(batch)
    return batch, setup, targets


def make_parser() -> argparse.ArgumentParser:
    parser = benchmark_parser("simulation", __doc__)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="the nominal section only (unless --sections), 3 repeats (default: every section, 5)",
    )
    parser.add_argument(
        "--sections",
        nargs="+",
        choices=SECTIONS,
        default=None,
        help="the sections to measure: nominal (J, gradient, Hessian, the longer horizon, the 3-D model), "
        "scaling (modes, mesh, t_f, vmap over designs), batch (sampled J: vmap against a loop, and on a Dask "
        "cluster), appendages (J and gradient with 1, 2, 3 appendages) (default: every section; nominal "
        "only with --quick)",
    )
    parser.add_argument(
        "--batch-sizes",
        nargs="+",
        type=count(1),
        default=list(BATCH_SIZES),
        metavar="N",
        help="the batch section's numbers of samples (default: %(default)s)",
    )
    parser.add_argument(
        "--batch-workers",
        type=count(0),
        default=2,
        metavar="W",
        help="Dask LocalCluster workers (one thread, one core each) the batch section splits each batch "
        "over; 0: no cluster (default: %(default)s)",
    )
    parser.add_argument(
        "--repeats",
        type=count(1),
        default=None,
        help="timed repetitions of each nominal and batch figure, the best kept; the batch's gradients take "
        "half as many, the scaling rows 2 (default: 3 with --quick, else 5)",
    )
    parser.add_argument(
        "--plot", type=str, default=None, help="log-log scaling plot (PNG; default: none)"
    )
    add_output_arguments(parser)
    return parser


def main(argv=None):
    parser = make_parser()
    args = parse_arguments(parser, argv)
    sections = (
        args.sections
        if args.sections is not None
        else (["nominal"] if args.quick else list(SECTIONS))
    )
    cores = (
        sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None
    )  # before pinning
    runtime = apply_runtime(args)
    repeats = args.repeats if args.repeats is not None else (3 if args.quick else 5)
    gamma = cj.initial_design("uniform")
    nominal = cj.Scenario()
    result = {
        "device": str(jax.devices()[0]),
        "runtime": runtime,
        "sections": sections,
        "repeats": repeats,
    }
    if "nominal" in sections:
        _nominal_section(result, gamma, nominal, repeats)
    if "scaling" in sections:
        _scaling_section(result, gamma, nominal, args.plot)
    if "batch" in sections:
        result["batch"], result["batch_setup"], result["batch_targets"] = run_batch(
            gamma, nominal, args.batch_sizes, args.batch_workers, repeats, cores
        )
        print_batch(result["batch"], result["batch_setup"], result["batch_targets"])
    if "appendages" in sections:
        result["appendages"] = measure_appendages(gamma, repeats)
        for n, part in result["appendages"].items():
            print(
                f"{n} appendage(s), {part['n_modes']} modes: J {part['J_s'] * 1e3:.0f} ms "
                f"({part['num_steps']} steps), {part['J_over_one']:.2f} of one appendage's "
                f"(per step {part['step_over_one']:.2f}); gradient {part['grad_s'] * 1e3:.0f} ms, "
                f"{part['grad_over_one']:.2f} of one's; least damping ratio "
                f"{part['least_damping_ratio']:.4f} at {part['least_damped_rad_s']:.3f} rad/s, "
                f"largest tip {part['max_tip_m'] * 100:.2f} cm (with the design's own tip gains: "
                f"{part['own_tip_gains']['least_damping_ratio']:.4f}, {part['own_tip_gains']['max_tip_m']:.3g} m)"
            )
        three = result["appendages"]["3"]["J_over_one"]
        print(
            f"  target appendages.3.J_over_one <= {APPENDAGES_TARGET:g}: {three:.2f} "
            f"({'met' if three <= APPENDAGES_TARGET else 'MISSED'})"
        )
    if args.json:
        write_json(args.json, result, indent=2)
    return result


def _nominal_section(result: dict, gamma, nominal: cj.Scenario, repeats: int) -> None:
    result["nominal"] = measure(nominal, gamma, repeats)
    n = result["nominal"]
    # 12 t_f takes over 4 times the nominal steps (6878 against 1570 measured): the
    # backward pass's memory there, as the issue asks (it is the max_steps buffer either way).
    longer = cj.Scenario(t_final=12 * float(nominal.t_final))
    result["longer"] = {
        "t_final": float(longer.t_final),
        "num_steps": int(
            eqx.filter_jit(lambda g, s: cj.cost_breakdown(g, s).num_steps)(gamma, longer)
        ),
        "grad_memory_MB": temp_memory_mb(grad, gamma, longer),
        "grad_checkpoint_memory_MB": temp_memory_mb(grad_checkpoint, gamma, longer),
    }
    result["longer"]["steps_over_nominal"] = result["longer"]["num_steps"] / n["num_steps"]
    result["spatial"] = measure_spatial(gamma, n["J_s"], repeats)
    # First-call seconds (trace, compile, one run) of each model's J, gradient and
    # sensitivities: `compile.<model>.<program>_s`.
    result["compile"] = {
        model: {name: part[f"compile_{name}"] for name in ("J_s", "grad_s", "sensitivities_s")}
        for model, part in (("planar", n), ("spatial", result["spatial"]))
    }
    print(f"nominal: {n['num_steps']} steps ({nominal.solver}, rtol={float(nominal.rtol):g})")
    print(
        f"  J {n['J_s'] * 1e3:.1f} ms, floor {n['floor_s'] * 1e3:.1f} ms, J/floor {n['J_over_floor']:.2f}"
    )
    print(
        f"  grad {n['grad_s'] * 1e3:.1f} ms, grad/J {n['grad_over_J']:.2f} (discrete adjoint, {n['grad_memory_MB']:.1f} MB); "
        f"diffrax's RecursiveCheckpointAdjoint {n['grad_checkpoint_s'] * 1e3:.1f} ms, /J {n['grad_checkpoint_over_J']:.2f} "
        f"({n['grad_checkpoint_memory_MB']:.1f} MB)"
    )
    print(
        f"  backward-pass memory at t_final = {result['longer']['t_final']:g} s ({result['longer']['num_steps']} steps, "
        f"{result['longer']['steps_over_nominal']:.1f} x nominal): "
        f"{result['longer']['grad_memory_MB']:.1f} MB (diffrax's: {result['longer']['grad_checkpoint_memory_MB']:.1f} MB)"
    )
    print(
        f"  Hessian-vector product {n['hvp_s'] * 1e3:.1f} ms, /J {n['hvp_over_J']:.2f}; "
        f"exact Hessian {n['hessian_s'] * 1e3:.0f} ms, {n['hessian_over_grad']:.2f} gradients"
    )
    print(
        f"  floor's own reverse gradient: diffrax's {n['floor_grad_s'] * 1e3:.1f} ms, "
        f"floor grad/floor {n['floor_grad_over_floor']:.2f}; discrete adjoint {n['floor_discrete_grad_s'] * 1e3:.1f} ms, "
        f"/floor {n['floor_discrete_grad_over_floor']:.2f}; J's backward pass (grad - J) {n['backward_over_floor']:.1f} floors"
    )
    print(
        f"  sensitivities (J, gradient, Gauss-Newton matrix) {n['sensitivities_s'] * 1e3:.1f} ms, "
        f"/J {n['sensitivities_over_J']:.2f}"
    )
    print(
        f"  compile: J {n['compile_J_s']:.1f} s, grad {n['compile_grad_s']:.1f} s, "
        f"sensitivities {n['compile_sensitivities_s']:.1f} s, HVP {n['compile_hvp_s']:.1f} s, "
        f"Hessian {n['compile_hessian_s']:.1f} s"
    )

    sp = result["spatial"]
    print(
        f"3-D model, the in-plane slew: J {sp['J_s'] * 1e3:.1f} ms ({sp['num_steps']} steps), "
        f"{sp['J_over_planar_J']:.2f} planar J; grad {sp['grad_s'] * 1e3:.1f} ms, grad/J {sp['grad_over_J']:.2f}; "
        f"3-axis slew: J {sp['three_axis_J_s'] * 1e3:.1f} ms ({sp['three_axis_num_steps']} steps)"
    )
    print(
        "  compile (first call, s): "
        + "; ".join(
            f"{model} " + ", ".join(f"{k.removesuffix('_s')} {v:.1f}" for k, v in part.items())
            for model, part in result["compile"].items()
        )
    )


def _scaling_section(result: dict, gamma, nominal: cj.Scenario, plot: str | None) -> None:
    sweeps = {
        "n_modes": [dict(n_modes=k) for k in (3, 5, 10)],
        "elements_per_section": [dict(elements_per_section=k) for k in (2, 4, 8)],
        "t_final": [dict(t_final=t) for t in (180.0, 360.0, 720.0)],
    }
    result["scaling"] = {}
    for name, variants in sweeps.items():
        rows = []
        for kw in variants:
            sc = cj.Scenario(**kw)
            m = measure(sc, gamma, repeats=2, with_grad=False)
            rows.append({"value": list(kw.values())[0], **m})
            print(
                f"{name}={rows[-1]['value']}: J {m['J_s'] * 1e3:.1f} ms, {m['num_steps']} steps, J/floor {m['J_over_floor']:.2f}"
            )
        result["scaling"][name] = rows
    batch_rows = []
    batched = eqx.filter_jit(jax.vmap(cj.performance_index, in_axes=(0, None)))
    key = jax.random.PRNGKey(0)
    for batch in (1, 4, 16):
        layout = nominal.design
        xi = jax.random.uniform(key, (batch, layout.n_sections), minval=0.5, maxval=1.5)
        gammas = jnp.concatenate([xi, jnp.tile(layout.gains(gamma), (batch, 1))], axis=1)
        jax.block_until_ready(batched(gammas, nominal))
        t = best_time(batched, gammas, nominal, repeats=2)
        batch_rows.append({"value": batch, "total_s": t, "per_design_s": t / batch})
        print(f"vmap batch={batch}: {t * 1e3:.0f} ms total, {t / batch * 1e3:.1f} ms per design")
    result["scaling"]["vmap_batch"] = batch_rows
    if plot:
        _plot(result["scaling"], plot)


def _plot(scaling: dict, path: str):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(14, 3.2))
    for ax, (name, rows) in zip(axes, scaling.items()):
        x = [r["value"] for r in rows]
        y = [r.get("J_s", r.get("per_design_s")) for r in rows]
        ax.loglog(x, y, "o-")
        ax.set_xlabel(name)
        ax.set_ylabel("s per J")
        ax.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


if __name__ == "__main__":
    main()
