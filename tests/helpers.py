import equinox as eqx
import jax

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


def run_study(study, folder, plan):
    """Run `study` (`experiments.studies.<name>`) under `plan` (the tests' reduced
    `study.Plan`) on an in-process one-worker Dask cluster. **Returns:** `(settings,
    written paths)`."""
    from distributed import Client, LocalCluster

    import csid_jax as cj
    from experiments.studies._common import StudySettings

    settings = StudySettings(folder=folder, scenario=cj.Scenario(), progress=False)
    with LocalCluster(n_workers=1, processes=False, threads_per_worker=1, dashboard_address=":0") as cluster:
        with Client(cluster) as client:
            written = study.run(client, settings, plan)
    return settings, written
