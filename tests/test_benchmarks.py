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
