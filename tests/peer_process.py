"""The CasADi peers' objects, each test module's in a Python process of its own.

CasADi's SWIG callbacks (the peers' eigensolves) and JAX's XLA runtime then never hold
objects in one process. A crash on the peer's side fails the tests that use that process,
with its exit code, instead of taking down the pytest-xdist worker and the tests queued on
it: CI once lost a worker after a 3-D peer test's call had passed, and a standalone run of
the same file passed three times out of three.

    with PeerProcess() as peers:
        peer = peers.build(CasadiSpatialPeer, numbers)
        j, g = peer.value_and_grad(gamma)  # NumPy arrays, computed in the peer's process

An attribute of the remote peer is fetched by value (CasADi matrices as NumPy arrays); a
callable one is called there. `peer.apply(function, *args)` runs a module-level
`function(peer, *args)` there, for what is not plain data (the peer's beam objects).
"""

from __future__ import annotations

import itertools
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

import numpy as np

_PEERS: dict[int, object] = {}  # in the peer's process: handle -> peer


def _plain(value):
    """CasADi matrices as NumPy arrays (a 1 x 1 one as a float, as `float(DM)` reads it),
    through dicts, lists and tuples."""
    if type(value).__module__.startswith("casadi"):
        array = np.array(value)
        return float(array[0, 0]) if array.shape == (1, 1) else array
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    return value


def _numpy(value):
    """JAX arrays as NumPy arrays (a pickled JAX array would import JAX in the peer's
    process), through lists and tuples."""
    if type(value).__module__.startswith(("jax", "jaxlib")):
        return np.asarray(value)
    if isinstance(value, (list, tuple)):
        return type(value)(_numpy(v) for v in value)
    return value


def _build(handle, cls, args, kwargs):
    _PEERS[handle] = cls(*args, **kwargs)


def _is_callable(handle, name):
    return callable(getattr(_PEERS[handle], name))


def _get(handle, name, args, kwargs):
    attribute = getattr(_PEERS[handle], name)
    return _plain(attribute(*args, **kwargs) if callable(attribute) else attribute)


def _apply(handle, function, args):
    return _plain(function(_PEERS[handle], *args))


def _drop(handle):
    del _PEERS[handle]


class PeerProcess:
    """One spawned Python process that holds peers (a context manager)."""

    def __init__(self):
        self._pool = ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"))
        self._handles = itertools.count()

    def run(self, function, *args):
        try:
            return self._pool.submit(function, *_numpy(args)).result()
        except BrokenProcessPool as error:
            raise RuntimeError(
                "The CasADi peer's process died (see its output above for the signal)."
            ) from error

    def build(self, cls, *args, **kwargs) -> RemotePeer:
        """`cls(*args, **kwargs)` built in the peer's process."""
        handle = next(self._handles)
        self.run(_build, handle, cls, args, kwargs)
        return RemotePeer(self, handle)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._pool.shutdown(wait=True)


class RemotePeer:
    """A peer in a `PeerProcess`; `del` frees it there."""

    def __init__(self, process: PeerProcess, handle: int):
        self._process, self._handle = process, handle

    def __getattr__(self, name):
        if name.startswith("__"):
            raise AttributeError(name)
        run, handle = self._process.run, self._handle
        if run(_is_callable, handle, name):
            return lambda *args, **kwargs: run(
                _get, handle, name, args, {k: _numpy(v) for k, v in kwargs.items()}
            )
        return run(_get, handle, name, (), {})

    def apply(self, function, *args):
        """`function(peer, *args)` in the peer's process (`function` module-level)."""
        return self._process.run(_apply, self._handle, function, args)

    def __del__(self):
        try:
            self._process.run(_drop, self._handle)
        except Exception:  # the process already shut down or died
            pass
