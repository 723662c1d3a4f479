"""Shared test setup: float64, two session scenarios, and the order in which the
pytest-xdist workers take the test files."""

import os

import jax
import pytest

import csid_jax as cj

jax.config.update("jax_enable_x64", True)


def pytest_collection_modifyitems(config, items):
    """With pytest-xdist (`-n auto --dist loadfile`, pyproject's addopts) each worker
    takes whole files, in collection order, as it becomes free: hand out the files that
    hold `slow` tests first, so that the fast files fill in beside them instead of one
    long file running alone at the end. A serial run (`-n 0`) keeps pytest's order."""
    if "PYTEST_XDIST_WORKER" not in os.environ:  # set in each xdist worker, which collects
        return
    slow_files = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow_files)  # stable: each file's order kept


@pytest.fixture(scope="session")
def nominal():
    return cj.Scenario()


@pytest.fixture(scope="session")
def short():
    """A 40 s horizon (covers both torque switches at t_m = 30 s) with tight tolerances."""
    return cj.Scenario(t_final=40.0, slew_time=30.0, rtol=1e-10, atol=1e-10)
