"""Run in every Python subprocess of the tests (`conftest.py` puts this folder on their
PYTHONPATH): once `jax._src.compilation_cache` is imported, its cache writes go through a
forked child (`tests/cache_write.py`), as in the test processes themselves. Nothing is
imported here until the process imports JAX."""

import importlib.abc
import importlib.util
import os
import sys
from pathlib import Path

_TARGET = "jax._src.compilation_cache"


def _cache_write():
    path = Path(__file__).resolve().parents[1] / "cache_write.py"
    spec = importlib.util.spec_from_file_location("_csid_tests_cache_write", path)
    module = sys.modules[spec.name] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


class _AfterImport(importlib.abc.MetaPathFinder):
    """Finds nothing itself; wraps the real loader of `_TARGET` to install the hook."""

    def find_spec(self, name, path, target=None):
        if name != _TARGET:
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            _cache_write().install(module)

        spec.loader.exec_module = exec_module
        return spec


if os.environ.get("CSID_TESTS_CACHE_WRITE_IN_CHILD") == "1":
    sys.meta_path.insert(0, _AfterImport())
