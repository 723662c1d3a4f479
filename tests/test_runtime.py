"""configure_cpu: the XLA flags it sets, the ones it leaves, and when it cannot act."""

import os
import subprocess
import sys

import pytest

import csid_jax as cj


def test_flags_are_added_before_jax_starts_and_user_flags_win():
    code = (
        "import os, csid_jax as cj\n"
        "print(cj.configure_cpu(core=0))\n"
        "print(os.environ['XLA_FLAGS'])\n"
        "print(sorted(os.sched_getaffinity(0)))\n"
        "import jax.numpy as jnp; print(float(jnp.ones(3).sum()))\n"
    )
    env = {**os.environ, "XLA_FLAGS": "--xla_cpu_multi_thread_eigen=true"}
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    took, flags, cores, total = out.stdout.split("\n")[:4]
    assert took == "True" and total == "3.0"
    assert (
        "--xla_cpu_multi_thread_eigen=true" in flags
        and "--xla_cpu_multi_thread_eigen=false" not in flags
    )
    assert "--xla_cpu_enable_concurrency_optimized_scheduler=false" in flags
    assert len(eval(cores)) == 1


def test_after_jax_has_started_it_warns_and_changes_nothing():
    import jax.numpy as jnp

    float(jnp.ones(2).sum())  # JAX has started in this process
    before = os.environ.get("XLA_FLAGS")
    with pytest.warns(UserWarning, match="already started"):
        assert cj.configure_cpu() is False
    assert os.environ.get("XLA_FLAGS") == before
