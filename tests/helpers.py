import equinox as eqx
import jax
import jax.numpy as jnp

import csid_jax as cj

# One jitted function per public entry point, shared by all tests: the scenario is an
# argument (its floats are traced), so changing t_final or a weight does not recompile.
breakdown = eqx.filter_jit(cj.cost_breakdown)
J = eqx.filter_jit(cj.performance_index)
grad_J = eqx.filter_jit(jax.grad(cj.performance_index))
simulate = eqx.filter_jit(cj.simulate)


def central_difference(f, x, i, rel_step=1e-5):
    """Central difference of scalar f along coordinate i, step scaled to |x_i|."""
    h = rel_step * max(abs(float(x[i])), 1e-2)
    return (f(x.at[i].add(h)) - f(x.at[i].add(-h))) / (2 * h)


# The paper's spacecraft on a short manoeuvre (two modes a plane, 30 s slew, 40 s in all)
# for the studies' wiring tests: every code path of a study at a fifth of its cost.
SHORT_MANOEUVRE = dict(n_modes=2, t_final=40.0, slew_time=30.0)


# The protocol battery's 3-D toy (tests/test_protocol.py): 3 sections of one element, 2
# modes a plane, an 8 s manoeuvre about a non-principal axis.
TOY_3D = dict(
    n_sections=3,
    elements_per_section=1,
    n_modes=2,
    n_modes_out=2,
    t_final=8.0,
    slew_time=6.0,
    slew_axis=(0.2, 0.3, 1.0),
)
# The same with a hub of unequal inertias, for the appendage tests and their CasADi peer.
SMALL_3D = TOY_3D | dict(hub_inertia_1=110.0, hub_inertia_2=120.0)


def run_study(study, folder, plan, scenario=None):
    """Run `study` (`experiments.studies.<name>`) under `plan` (the tests' reduced
    `study.Plan`) for `scenario` (default the paper's spacecraft) on a one-worker Dask
    cluster of its own, as the studies run: a worker process (not a thread of the test
    process), set up by the sweep's `WorkerSetup` (unpinned: the test workers share the
    cores). **Returns:** `(settings, written paths)`."""
    import logging

    from distributed import Client, LocalCluster

    import csid_jax as cj
    from experiments.engine.cluster import WorkerSetup
    from experiments.studies._common import StudySettings

    scenario = cj.Scenario() if scenario is None else scenario
    settings = StudySettings(folder=folder, scenario=scenario, progress=False)
    with LocalCluster(
        n_workers=1,
        processes=True,
        threads_per_worker=1,
        dashboard_address=":0",
        silence_logs=logging.ERROR,
    ) as cluster:
        with Client(cluster) as client:
            client.register_plugin(WorkerSetup())
            written = study.run(client, settings, plan)
    return settings, written


def free_tumble(t_final: float, **fields) -> cj.SpatialScenario:
    """The 3-D free tumble: mu = 0 (the orbit radius is then only where the hub sits), no
    slew, a 3-axis tumble with both bending planes vibrating, over `t_final` s; `fields`
    the rest (tolerances, other families)."""
    return cj.SpatialScenario(
        mu=0.0,
        orbit_radius=1.0,
        slew_angle=0.0,
        roll_rate0=0.02,
        pitch_rate0=-0.015,
        theta_rate0=0.03,
        roll0=0.2,
        pitch0=-0.1,
        eta0=jnp.array([0.02, -0.003, 0.001]),
        eta0_out=jnp.array([-0.015, 0.002, 0.0]),
        eta_rate0_out=jnp.array([0.01, 0.0, 0.0]),
        t_final=t_final,
        slew_time=t_final,
        **fields,
    )
