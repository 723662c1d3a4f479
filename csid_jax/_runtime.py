"""XLA CPU runtime settings for small-state ODE solves: `configure_cpu`.

A J evaluation is thousands of vector-field calls, each a few dozen tiny kernels on a
state of 2 (3 + n_modes) + 9 numbers. On the CPU their cost is dispatch, not arithmetic,
and XLA's defaults are tuned for big kernels: its concurrency-optimised scheduler hands
independent kernels to other threads, and its YNNPACK dot fusions and multi-threaded
Eigen dots wake other cores. Each such hand-off costs more than the kernel (`python -m
benchmarks.simulation --xla-defaults` measures the difference; docs/ gives the figures).
The settings change scheduling only, never a result.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

XLA_CPU_FLAGS = (
    "--xla_cpu_enable_concurrency_optimized_scheduler=false",
    "--xla_cpu_experimental_ynn_fusion_type=",
    "--xla_cpu_multi_thread_eigen=false",
)
"""The XLA flags [`csid_jax.configure_cpu`][] adds: no concurrency-optimised scheduler, no
YNNPACK dot fusions, single-threaded Eigen dots. Each is an XLA DebugOptions field, read
when JAX creates its CPU client; they change scheduling only, never a result."""


def _backend_started() -> bool:
    from jax._src import xla_bridge

    return xla_bridge.backends_are_initialized()


def configure_cpu(core: int | None = None) -> bool:
    """Make XLA's CPU runtime fast for csid_jax's many small kernels.

    Adds [`csid_jax.XLA_CPU_FLAGS`][] to the `XLA_FLAGS` environment variable (flags
    already set there win), and with `core` pins this process to that CPU core (index into the
    cores this process may use, taken modulo their number), so XLA's worker threads
    never hand work across cores. Pin when one process runs per core, as the sweep's
    workers do; leave `core=None` for an interactive session that wants every core.

    Call it before the first JAX computation: XLA reads its flags once, when JAX starts
    its CPU client. **Returns:** True if the flags took effect, False (with a warning)
    if JAX had already started.

    **Raises:** `TypeError` if `core` is not an int (or None), `ValueError` if it is not in
    0 .. os.cpu_count() - 1.
    """
    if core is not None:
        if isinstance(core, np.integer):
            core = int(core)
        if not isinstance(core, int) or isinstance(core, bool):
            raise TypeError(
                f"configure_cpu: core must be an int (a CPU core index) or None, got {type(core).__name__} {core!r}."
            )
        count = os.cpu_count() or 1
        if not 0 <= core < count:
            raise ValueError(
                f"configure_cpu: core must be in 0 .. {count - 1} (this machine has {count} cores), got {core}."
            )
    if core is not None and hasattr(os, "sched_setaffinity"):
        cores = sorted(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cores[core % len(cores)]})
    if _backend_started():
        warnings.warn(
            "csid_jax.configure_cpu: JAX's CPU client has already started, so the XLA flags "
            "take no effect in this process; call configure_cpu() before any JAX computation.",
            stacklevel=2,
        )
        return False
    current = os.environ.get("XLA_FLAGS", "")
    present = {flag.split("=", 1)[0] for flag in current.split()}
    extra = [flag for flag in XLA_CPU_FLAGS if flag.split("=", 1)[0] not in present]
    os.environ["XLA_FLAGS"] = " ".join([current, *extra]).strip()
    return True
