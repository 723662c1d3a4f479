"""The 3-D model (the paper's Sec. II) registered for [`csid_jax.SpatialScenario`][]."""

from __future__ import annotations

from ._model import Model, register_model
from ._shared import hub_inertia_about_centre
from ._spatial_loop import spatial_closed_loop, spatial_initial_state, spatial_state_scales
from ._spatial_scenario import SpatialScenario
from ._spatial_slew import spatial_slew_check
from ._spatial_trajectory import spatial_trajectory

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
