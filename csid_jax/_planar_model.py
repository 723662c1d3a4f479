"""The planar model (the paper's Sec. III-V) registered for [`csid_jax.Scenario`][]."""

from __future__ import annotations

from ._closed_loop import planar_closed_loop, planar_initial_state, planar_state_scales
from ._model import Model, register_model
from ._planar_slew import planar_slew_check
from ._planar_trajectory import planar_trajectory
from ._scenario import Scenario
from ._shared import hub_inertia_about_centre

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
