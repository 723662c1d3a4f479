"""The optimizer benchmark's SciPy driver on the real J: two SLSQP iterations of case 1 on
a short manoeuvre (the driver's checks do not need the full 180 s)."""

import numpy as np
import pytest

from benchmarks.optimizers import run_scipy

pytestmark = pytest.mark.slow  # the benchmarks' drivers

SHORT = {"t_final": 40.0, "slew_time": 30.0, "rtol": 1e-7, "atol": 1e-7}
# The short manoeuvre takes some 500 solver steps; a limit of 2000 ends SLSQP's far trial
# steps (stiff designs the solver gives up on: J = +inf) early, not after 20 000 steps.
MAX_STEPS = 2_000


def test_scipy_driver_lowers_j_and_reports_the_common_measures():
    row = run_scipy("SLSQP", "1", max_iter=2, max_steps=MAX_STEPS, scenario=SHORT)
    assert row["iterations"] <= 2 and row["gradients"] >= 2
    assert np.isfinite(row["J0"]) and row["Jf"] < row["J0"]  # SLSQP descends from the case's start
    assert np.isfinite(row["pg_norm"]) and row["pg_norm"] > 0


def test_accuracy_settings_change_only_the_solver_and_tighten_with_the_tolerance():
    """`benchmarks.accuracy.with_solver` keeps the scenario but for its solver settings, and
    J converges as the tolerance tightens: an error-controlled Dopri5 solve's global error
    shrinks with rtol (about in proportion), so four decades of rtol cut J's error against
    the Dopri8 rtol 1e-12 reference by far more than one decade."""
    import csid_jax as cj
    from benchmarks.accuracy import _relative, _value_and_steps, with_solver

    scenario = cj.Scenario(t_final=40.0, slew_time=30.0, w_q=2.0)
    gamma = cj.initial_design("uniform")
    loose, tight = (with_solver(scenario, "dopri5", rtol) for rtol in (1e-5, 1e-9))
    assert loose.solver == "dopri5" and float(loose.atol) == 1e-5 and float(loose.w_q) == 2.0
    reference = with_solver(scenario, "dopri8", 1e-12, max_steps=200_000)
    J_ref, _ = _value_and_steps(gamma, reference)
    (J_loose, n_loose), (J_tight, n_tight) = (_value_and_steps(gamma, s) for s in (loose, tight))
    assert int(n_tight) > int(n_loose)
    assert _relative(J_tight, J_ref) < 0.1 * _relative(J_loose, J_ref)


def test_the_appendage_benchmarks_design_and_least_damping():
    """`appendage_design` replaces the tip gains alone (G3 = 0, G4 the passive bound's),
    and `least_damping` reads the closed loop's least damped flexible mode: on a hub of
    10^8 kg at rest one appendage is a clamped beam, undamped without its tip loop (zeta
    0 to round-off) and damped with it (direct velocity feedback, Balas 1979)."""
    import jax.numpy as jnp

    import csid_jax as cj
    from benchmarks.simulation import APPENDAGE_TIP_RATE_GAIN, appendage_design, least_damping

    gamma = cj.initial_design("uniform")
    design = np.asarray(appendage_design(gamma))
    np.testing.assert_array_equal(design[:-2], np.asarray(gamma)[:-2])
    assert design[-2] == 0.0 and design[-1] == APPENDAGE_TIP_RATE_GAIN
    small = dict(n_sections=3, elements_per_section=1, n_modes=2, n_modes_out=2, mu=0.0)
    heavy = dict(hub_mass=1e8, hub_inertia=1e8, hub_inertia_1=1e8, hub_inertia_2=1e8)
    scenario = cj.AppendageScenario(
        (cj.Appendage("beam", mount=(1.0, 0.0, 0.0), axis=(1.0, 0.0, 0.0)),),
        **small, **heavy, slew_angle=0.0, t_final=8.0, slew_time=6.0,
    )  # fmt: skip
    toy = scenario.design.join(jnp.ones(3), jnp.array([1.5, 15.0, 2.0, 3.0]))
    zeta, frequency = least_damping(toy, scenario)
    assert zeta > 0.01 and frequency > 0.1, (zeta, frequency)
    zeta_open, _ = least_damping(toy.at[-2:].set(0.0), scenario)
    assert abs(zeta_open) <= 1e-8, zeta_open
