"""Does the design's rigid reference perform the commanded slew? [`csid_jax.SlewCheck`][],
what every model's check returns (`csid_jax.slew_check` dispatches to the model's)."""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float

SLEW_MISS_TOLERANCE = 0.02
"""The miss, as a fraction of the commanded slew, above which [`csid_jax.SlewCheck`][]
warns: J tracks each design's own rigid reference, so a design whose reference misses
the commanded attitude is not a solution of the manoeuvre, whatever its J."""


class SlewCheck(eqx.Module):
    """Where the design's rigid reference ends against the commanded attitude.

    All angles in rad, at t = `slew_time` (the end of the bang-bang torque):

    - `commanded`: `theta0 + slew_angle`.
    - `reference_end`: Theta of the rigid reference.
    - `slew_angle`: the commanded change of Theta.
    - `miss`: `reference_end - commanded`.

    In the 3-D model ([`csid_jax.SpatialScenario`][]) the angles are turns from the
    initial attitude relative to the orbital frame: `commanded` is `slew_angle`,
    `reference_end` the reference's turn about the slew axis, and `off_axis` the size of
    its turn about the axes normal to it (0 in the planar model).

    With a `Scenario.torque_limit`: `torque_peak`, the reference torque's largest
    magnitude over the slew (N m, per hub axis in the 3-D models), `torque_limit` and
    `slew_time` (s). `within_limits` is whether the reference torque stays within the
    limit, and `shortest_slew_time` is the shortest t_m at which it would: the reference
    torque scales as 1 / t_m^2, so t_m sqrt(max(torque_peak / torque_limit)). For the
    planar bang-bang slew that is the rest-to-rest minimum time 2 sqrt(|slew_angle| I* /
    torque_limit) of a rigid body of inertia I*.

    `fraction` is |(miss, off_axis)| / |slew_angle| (NaN without a slew); `ok` is
    `fraction <= SLEW_MISS_TOLERANCE` (True without a slew) and `within_limits`.
    `str(check)` is one line, with a warning when not `ok`.
    """

    commanded: Float[Array, ""]
    reference_end: Float[Array, ""]
    slew_angle: Float[Array, ""]
    off_axis: Float[Array, ""] = 0.0
    torque_peak: Float[Array, "*axes"] | None = None
    torque_limit: Float[Array, "*axes"] | None = None
    slew_time: Float[Array, ""] | None = None

    @property
    def torque_ratio(self) -> Float[Array, ""] | None:
        """max(torque_peak / torque_limit) (None without a limit)."""
        if self.torque_limit is None:
            return None
        return jnp.max(self.torque_peak / self.torque_limit)

    @property
    def within_limits(self) -> Bool[Array, ""]:
        """Whether the reference torque stays within `torque_limit` (True without one)."""
        ratio = self.torque_ratio
        return jnp.asarray(True) if ratio is None else ratio <= 1

    @property
    def shortest_slew_time(self) -> Float[Array, ""] | None:
        """The shortest t_m (s) whose reference torque stays within the limit (None
        without a limit)."""
        ratio = self.torque_ratio
        return None if ratio is None else self.slew_time * jnp.sqrt(ratio)

    @property
    def miss(self) -> Float[Array, ""]:
        return self.reference_end - self.commanded

    @property
    def fraction(self) -> Float[Array, ""]:
        slew = jnp.abs(self.slew_angle)
        total = jnp.sqrt(self.miss**2 + jnp.square(self.off_axis))
        return jnp.where(slew > 0, total / jnp.where(slew > 0, slew, 1.0), jnp.nan)

    @property
    def ok(self) -> Bool[Array, ""]:
        return (
            (self.slew_angle == 0) | (self.fraction <= SLEW_MISS_TOLERANCE)
        ) & self.within_limits

    def to_dict(self) -> dict:
        """Plain floats for JSON: `commanded`, `reference_end`, `slew_angle`, `miss` (rad),
        `fraction`, `ok`."""
        fraction = float(self.fraction)
        out = {
            "commanded": float(self.commanded),
            "reference_end": float(self.reference_end),
            "slew_angle": float(self.slew_angle),
            "miss": float(self.miss),
            "off_axis": float(self.off_axis),
            "fraction": None if math.isnan(fraction) else fraction,
            "ok": bool(self.ok),
        }
        if self.torque_limit is not None:
            out |= {
                "torque_peak": np.asarray(self.torque_peak).tolist(),
                "torque_limit": np.asarray(self.torque_limit).tolist(),
                "slew_time": float(self.slew_time),
                "within_limits": bool(self.within_limits),
                "shortest_slew_time": float(self.shortest_slew_time),
            }
        return out

    @classmethod
    def from_dict(cls, values: dict) -> SlewCheck:
        """The check saved by `to_dict` (derived keys are recomputed)."""
        angles = (
            jnp.asarray(float(values[k])) for k in ("commanded", "reference_end", "slew_angle")
        )
        limits = {}
        if values.get("torque_limit") is not None:
            limits = {
                k: jnp.asarray(values[k], dtype=jnp.float64)
                for k in ("torque_peak", "torque_limit", "slew_time")
            }
        return cls(*angles, off_axis=jnp.asarray(float(values.get("off_axis", 0.0))), **limits)

    def __str__(self) -> str:
        if isinstance(self.commanded, jnp.ndarray) and self.commanded.ndim != 0:
            return eqx.tree_pformat(self)
        end, commanded = np.degrees(float(self.reference_end)), np.degrees(float(self.commanded))
        slew = np.degrees(float(self.slew_angle))
        if slew == 0:
            return f"no slew commanded; the rigid reference ends at {end:.2f} deg (commanded {commanded:.2f} deg)"
        line = (
            f"rigid reference ends at {end:.2f} deg at t_m, commanded {commanded:.2f} deg: "
            f"miss {end - commanded:+.2f} deg = {100 * float(self.fraction):.1f} % of the {slew:.4g} deg slew"
        )
        if float(self.off_axis) != 0:
            line += f", {np.degrees(float(self.off_axis)):.2f} deg off the slew axis"
        if not bool(self.within_limits):
            line += (
                f"  WARNING: the reference torque peaks at {float(jnp.max(self.torque_peak)):.4g} N m, "
                f"above Scenario.torque_limit (max(peak / limit) = {float(self.torque_ratio):.3g}): the "
                f"commanded slew is infeasible in t_m = {float(self.slew_time):g} s; its torque fits the "
                f"limit from t_m = {float(self.shortest_slew_time):.4g} s"
            )
        elif not bool(self.ok):
            line += (
                f"  WARNING: more than {100 * SLEW_MISS_TOLERANCE:.0f} %: this design does not perform the "
                'commanded slew (J does not charge it; Scenario(reference="design") does)'
            )
        return line

    __repr__ = __str__


def torque_limit_check(field, scenario) -> dict:
    """`SlewCheck`'s torque fields of a closed loop `field` (with `limits` and
    `reference_torque_peak()`) in `scenario`: none without a torque limit."""
    limit = getattr(getattr(field, "limits", None), "torque", None)
    if limit is None:
        return {}
    return dict(
        torque_peak=field.reference_torque_peak(),
        torque_limit=limit,
        slew_time=jnp.asarray(scenario.slew_time),
    )
