"""Shared test setup: one compilation cache for the whole run, float64, hypothesis'
profiles, two session scenarios, and the order in which the pytest-xdist workers take the
test files."""

import os
from pathlib import Path

# Compile once, not once per test: most of the suite's time is XLA compiling the same
# solves (J, its gradient, a trajectory) in every test, worker and subprocess. JAX's
# persistent cache (here `.jax_cache/`, shared by the workers, by the sweeps and studies
# that tests start in subprocesses, and by their Dask workers) keeps every program without
# a host callback. Equinox's runtime checks (`eqx.error_if`: the design checks, diffrax's
# step limit) are one when they raise, so the tests run them as NaN (EQX_ON_ERROR=nan,
# diffrax issue #664): a failed check inside jit gives NaN instead of an error, and the
# solves are cached. The tests of those checks themselves carry
# `@pytest.mark.raises_in_jit`, which restores the raise for them (`_checks_raise` below).
# `EQX_ON_ERROR=raise python -m pytest` runs everything raising (no solve cached).
os.environ.setdefault("EQX_ON_ERROR", "nan")
os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / ".jax_cache")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_ENTRY_SIZE_BYTES", "0")
# The subprocesses that tests start write the cache from a forked child too (below).
_SUBPROCESS_SITE = str(Path(__file__).resolve().parent / "subprocess_site")
if _SUBPROCESS_SITE not in os.environ.get("PYTHONPATH", "").split(os.pathsep):
    os.environ["PYTHONPATH"] = os.pathsep.join(
        p for p in (_SUBPROCESS_SITE, os.environ.get("PYTHONPATH")) if p
    )
os.environ["CSID_TESTS_CACHE_WRITE_IN_CHILD"] = "1"

import equinox  # noqa: E402
import jax  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

import csid_jax as cj  # noqa: E402

from . import cache_write  # noqa: E402
from .peer_process import PeerProcess  # noqa: E402

# JAX's cache writes in a forked child: a rare abort of XLA's serializer loses one cache
# entry instead of the test worker (tests/cache_write.py).
cache_write.install()

# equinox reads EQX_ON_ERROR once, when imported; the fixture below changes the value its
# error_if reads at trace time.
assert equinox._errors.EQX_ON_ERROR == os.environ["EQX_ON_ERROR"], (
    "equinox was imported before the conftest"
)

jax.config.update("jax_enable_x64", True)

# XLA's CPU runtime tuned for the many small kernels, as the sweep's workers and the
# benchmarks run it (the flags change scheduling, not the arithmetic): the paper's J runs
# 2.5 times faster and its gradient 1.6 times (162 against 398 ms, 916 against 1458 ms,
# measured here). Not pinned to a core: XLA compiles on every core it may use. The
# subprocesses that tests start inherit the flags.
cj.configure_cpu()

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


@pytest.fixture(scope="module")
def peers():
    """The module's own process for the CasADi peers' objects (tests/peer_process.py)."""
    with PeerProcess() as process:
        yield process


@pytest.fixture(autouse=True)
def _checks_raise(request):
    """For a test marked `raises_in_jit`: equinox's runtime checks raise, on programs traced
    afresh (JAX's in-memory caches are cleared before and after, so no program traced with
    the checks as NaN is reused here, nor one with raising checks later)."""
    if (
        request.node.get_closest_marker("raises_in_jit") is None
        or equinox._errors.EQX_ON_ERROR == "raise"
    ):
        yield
        return
    before = equinox._errors.EQX_ON_ERROR
    jax.clear_caches()
    equinox._errors.EQX_ON_ERROR = os.environ["EQX_ON_ERROR"] = "raise"  # and its subprocesses
    try:
        yield
    finally:
        equinox._errors.EQX_ON_ERROR = os.environ["EQX_ON_ERROR"] = before
        jax.clear_caches()
