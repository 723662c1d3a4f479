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

    `fraction` is |(miss, off_axis)| / |slew_angle| (NaN without a slew); `ok` is
    `fraction <= SLEW_MISS_TOLERANCE` (True without a slew). `str(check)` is one line,
    with a warning when not `ok`.
    """

    commanded: Float[Array, ""]
    reference_end: Float[Array, ""]
    slew_angle: Float[Array, ""]
    off_axis: Float[Array, ""] = 0.0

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
        return (self.slew_angle == 0) | (self.fraction <= SLEW_MISS_TOLERANCE)

    def to_dict(self) -> dict:
        """Plain floats for JSON: `commanded`, `reference_end`, `slew_angle`, `miss` (rad),
        `fraction`, `ok`."""
        fraction = float(self.fraction)
        return {
            "commanded": float(self.commanded),
            "reference_end": float(self.reference_end),
            "slew_angle": float(self.slew_angle),
            "miss": float(self.miss),
            "off_axis": float(self.off_axis),
            "fraction": None if math.isnan(fraction) else fraction,
            "ok": bool(self.ok),
        }

    @classmethod
    def from_dict(cls, values: dict) -> SlewCheck:
        """The check saved by `to_dict` (derived keys are recomputed)."""
        angles = (
            jnp.asarray(float(values[k])) for k in ("commanded", "reference_end", "slew_angle")
        )
        return cls(*angles, off_axis=jnp.asarray(float(values.get("off_axis", 0.0))))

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
        if not bool(self.ok):
            line += (
                f"  WARNING: more than {100 * SLEW_MISS_TOLERANCE:.0f} %: this design does not perform the "
                'commanded slew (J does not charge it; Scenario(reference="design") does)'
            )
        return line

    __repr__ = __str__
