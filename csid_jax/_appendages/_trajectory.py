"""A simulated manoeuvre of a hub with several appendages: `AppendageTrajectory`."""

from __future__ import annotations

import numpy as np
from jaxtyping import Array, Float

from .._solve._simulate import readable_summary
from .._spatial._trajectory import SpatialTrajectory, spatial_trajectory


class AppendageTrajectory(SpatialTrajectory):
    """A [`csid_jax.SpatialTrajectory`][] of a hub with appendages: every field as
    there, but

    - `eta`, `eta_rate` `(times, modes)`: each appendage's modes in turn;
    - `tip_deflection` `(times, appendages, 2)`: each appendage's tip (v(L), w(L)) in its
      own axes (along its bending direction, and normal to it), m;
    - `force`, `commanded_force` `(times, 2 actuated)`: each actuated appendage's tip
      force (F2, F3), N, applied and commanded.
    """

    tip_deflection: Float[Array, "times appendages 2"]
    force: Float[Array, "times forces"]
    commanded_force: Float[Array, "times forces"]

    def __repr__(self) -> str:
        return readable_summary(self, _lines)


def _lines(tr) -> list[str]:
    t = np.asarray(tr.t)
    tip = np.max(np.abs(np.asarray(tr.tip_deflection)), axis=0)  # (appendages, 2)
    error = np.degrees(np.linalg.norm(np.asarray(tr.attitude_error), axis=1))
    status = "succeeded" if bool(tr.succeeded) else "FAILED"
    tips = "; ".join(f"{i}: {v:.4g} m, {w:.4g} m" for i, (v, w) in enumerate(tip))
    return [
        f"{t.size} times, t = {t[0]:g} .. {t[-1]:g} s; solve: {int(tr.num_steps)} steps, {status}",
        f"  max |phi| = {np.max(error):.3g} deg; max |hub torque| = "
        f"{np.max(np.linalg.norm(tr.torque, axis=1)):.4g} N m",
        f"  max |tip deflection| per appendage (first, second family): {tips}",
    ]


def appendage_trajectory(field, ts, ys, sol, succeeded) -> AppendageTrajectory:
    """The [`csid_jax.AppendageTrajectory`][] of a solved closed loop."""
    return spatial_trajectory(field, ts, ys, sol, succeeded, kind=AppendageTrajectory)
