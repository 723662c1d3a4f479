"""The 3-D model (the paper's Sec. II): quaternion attitude, bending in and out of the
orbit plane, Kane's equations over the beam's mass points (`_dynamics.py`), its closed
loop, trajectory and slew check, registered here for `csid_jax.SpatialScenario`."""

from __future__ import annotations

from .._model import Model, register_model
from .._shared import hub_inertia_about_centre
from ._closed_loop import spatial_closed_loop, spatial_initial_state, spatial_state_scales
from ._scenario import SpatialScenario
from ._slew import spatial_slew_check
from ._trajectory import spatial_trajectory

SPATIAL = Model(
    name="spatial",
    closed_loop=spatial_closed_loop,
    initial_state=spatial_initial_state,
    state_scales=spatial_state_scales,
    trajectory=spatial_trajectory,
    slew_check=spatial_slew_check,
    attitude_inertia=hub_inertia_about_centre,  # about a3, the planar slew's axis
)
register_model(SpatialScenario, SPATIAL)
