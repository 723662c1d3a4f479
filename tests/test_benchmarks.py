"""The optimizer benchmark's SciPy driver on the real J (two iterations of case 1)."""

import numpy as np

from benchmarks.optimizers import run_scipy


def test_scipy_driver_lowers_j_and_reports_the_common_measures():
    row = run_scipy("SLSQP", "1", max_iter=2, max_steps=20_000)
    assert row["iterations"] <= 2 and row["gradients"] >= 2
    assert row["Jf"] < 111.73  # J0 of case 1
    assert np.isfinite(row["pg_norm"]) and row["pg_norm"] > 0
