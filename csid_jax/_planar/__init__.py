"""The planar model (the paper's Sec. III-V): hub attitude, beam bending in the orbit plane
and the orbit (`_dynamics.py`, `_integrals.py`), its closed loop, trajectory and slew
check, registered here for `csid_jax.Scenario`."""

from __future__ import annotations

from .._model import Model, register_model
from .._scenario._scenario import Scenario
from .._shared import hub_inertia_about_centre
from ._closed_loop import planar_closed_loop, planar_initial_state, planar_state_scales
from ._slew import planar_slew_check
from ._trajectory import planar_trajectory

PLANAR = Model(
    name="planar",
    closed_loop=planar_closed_loop,
    initial_state=planar_initial_state,
    state_scales=planar_state_scales,
    trajectory=planar_trajectory,
    slew_check=planar_slew_check,
    attitude_inertia=hub_inertia_about_centre,
)
register_model(Scenario, PLANAR)
