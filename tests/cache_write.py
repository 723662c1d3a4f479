"""JAX's persistent-cache write, serialized in a forked child of the test process.

Two CI runs lost a pytest-xdist worker to SIGABRT inside JAX's cache write, in XLA's
`executable.serialize()` (jax/_src/compilation_cache.py `put_executable_and_time`; once
for the appendages' J and gradient, once after the 3-D peer test), while the same files
passed every standalone run here: a rare crash of the serializer, not of csid_jax. A crash
in the forked child loses that one cache entry (the program compiles again where it is
next needed) instead of the worker and every test queued on it. The child shares the
parent's memory copy-on-write, writes the entry and leaves with `os._exit`; one that
neither finishes nor dies within `TIMEOUT_S` (a lock another thread held at the fork) is
killed. Each lost entry is said in one line on stderr.

The test processes install it in `conftest.py`; the sweeps, studies, examples and Dask
workers that tests start in subprocesses install it through
`tests/subprocess_site/sitecustomize.py`, which `conftest.py` puts on their PYTHONPATH.
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import time
import warnings

TIMEOUT_S = 60.0
_write = None  # JAX's own put_executable_and_time, once installed


def _write_in_child(cache_key, module_name, executable, backend, compile_time):
    with warnings.catch_warnings():  # JAX's at-fork warning: the child only serializes
        warnings.simplefilter("ignore", RuntimeWarning)
        pid = os.fork()
    if pid == 0:
        faulthandler.disable()  # a crash here is reported by the parent, in one line
        try:
            _write(cache_key, module_name, executable, backend, compile_time)
        except BaseException:
            os._exit(1)
        os._exit(0)
    deadline = time.monotonic() + TIMEOUT_S
    while True:
        done, status = os.waitpid(pid, os.WNOHANG)
        if done:
            break
        if time.monotonic() > deadline:
            os.kill(pid, signal.SIGKILL)
            _, status = os.waitpid(pid, 0)
            break
        time.sleep(0.005)
    if status != 0:
        how = (
            f"signal {os.WTERMSIG(status)}"
            if os.WIFSIGNALED(status)
            else f"exit {os.WEXITSTATUS(status)}"
        )
        print(
            f"tests/cache_write.py: JAX's cache write of {module_name!r} died ({how}); not cached",
            file=sys.stderr,
        )


def install(compilation_cache=None) -> None:
    """Route JAX's persistent-cache writes in this process through a forked child
    (`compilation_cache`: the module `jax._src.compilation_cache`, imported if None). A
    second install, by this module or a copy of it, changes nothing."""
    global _write
    if compilation_cache is None:
        from jax._src import compilation_cache
    if getattr(compilation_cache.put_executable_and_time, "writes_in_child", False):
        return
    _write = compilation_cache.put_executable_and_time
    compilation_cache.put_executable_and_time = _write_in_child


_write_in_child.writes_in_child = True
