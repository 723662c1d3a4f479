import jax
import pytest

import csid_jax as cj

jax.config.update("jax_enable_x64", True)


@pytest.fixture(scope="session")
def nominal():
    return cj.Scenario()


@pytest.fixture(scope="session")
def short():
    """A 40 s horizon (covers both torque switches at t_m = 30 s) with tight tolerances."""
    return cj.Scenario(t_final=40.0, slew_time=30.0, rtol=1e-10, atol=1e-10)
