"""Shared test setup: float64, hypothesis' profiles, two session scenarios, and the order in
which the pytest-xdist workers take the test files."""

import os

import jax
import pytest
from hypothesis import HealthCheck, settings

import csid_jax as cj

jax.config.update("jax_enable_x64", True)

# Property tests (tests/test_properties.py): a bounded number of examples in the
# development loop, more in CI (`CI=true`, as .ci/run's environment sets it). No deadline:
# the first example of a test compiles.
_PROPERTY = dict(deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("dev", max_examples=15, **_PROPERTY)
settings.register_profile("ci", max_examples=60, **_PROPERTY)
settings.load_profile("ci" if os.environ.get("CI") == "true" else "dev")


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
