"""A hub with several flexible appendages: the 3-D model's hub, orbit, reference and
feedback, with each appendage clamped at its own point and pointing its own way
(`_dynamics.py`), registered here for `csid_jax.AppendageScenario`."""

from __future__ import annotations

import numpy as np

from .._model import Model, register_model
from .._spatial._slew import spatial_slew_check
from ._appendage import Appendage
from ._closed_loop import appendage_closed_loop, appendage_initial_state, appendage_state_scales
from ._scenario import AppendageScenario
from ._trajectory import AppendageTrajectory, appendage_trajectory


def appendage_attitude_inertia(xi, scenario: AppendageScenario) -> float:
    """k^T I_A k, kg m^2 (numpy, no compile): the undeformed spacecraft's inertia about
    the hub centre A* along the slew axis k, section by section in closed form."""
    xi = np.asarray(xi, dtype=np.float64)
    inertia = np.diag(np.asarray(scenario.hub_inertias, dtype=np.float64))
    for a, areas in zip(scenario.beams, scenario.appendage_areas(xi), strict=True):
        r = np.asarray(a.mount, dtype=np.float64)
        unit = np.asarray(a.frame()[:, 0], dtype=np.float64)
        ends = float(a.beam_length) * np.arange(a.n_sections + 1) / a.n_sections
        per_length = float(a.density * a.area_ref) * areas
        s0, s1 = ends[:-1], ends[1:]
        m = per_length @ (s1 - s0)
        half = per_length @ (s1**2 - s0**2) / 2
        third = per_length @ (s1**3 - s0**3) / 3
        second = m * np.outer(r, r) + half * (np.outer(r, unit) + np.outer(unit, r))
        second = second + third * np.outer(unit, unit)
        inertia = inertia + np.trace(second) * np.eye(3) - second
    k = np.asarray(scenario.slew_unit_axis, dtype=np.float64)
    return float(k @ inertia @ k)


APPENDAGES = Model(
    name="appendages",
    closed_loop=appendage_closed_loop,
    initial_state=appendage_initial_state,
    state_scales=appendage_state_scales,
    trajectory=appendage_trajectory,
    slew_check=spatial_slew_check,
    attitude_inertia=appendage_attitude_inertia,
)
register_model(AppendageScenario, APPENDAGES)

__all__ = ["Appendage", "AppendageScenario", "AppendageTrajectory"]
