"""The tests' guard on JAX's persistent-cache write (`tests/cache_write.py`): in the test
processes and in every Python subprocess they start, a write runs in a forked child, and
a child that aborts (as XLA's serializer did twice in CI) loses one entry, not the process."""

import subprocess
import sys

import pytest
from jax._src import compilation_cache

PLANTED_ABORT = """
import os, sys
from jax._src import compilation_cache
guard = sys.modules["_csid_tests_cache_write"]
guard._write = lambda *args: os.abort()  # the serializer's crash, planted
compilation_cache.put_executable_and_time("key", "planted", None, None, 0.0)
print("survived")
"""


def _python(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )


@pytest.mark.loop
def test_a_cache_write_that_aborts_loses_one_entry_not_the_subprocess():
    assert compilation_cache.put_executable_and_time.writes_in_child  # this test process
    done = _python(PLANTED_ABORT)
    assert done.returncode == 0 and done.stdout.strip() == "survived", done.stderr
    assert "cache write of 'planted' died (signal 6); not cached" in done.stderr
