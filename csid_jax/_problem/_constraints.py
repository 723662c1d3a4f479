"""The paper's four constraint sets on the areas (Table 1) as exact Euclidean projections."""

from __future__ import annotations

from typing import Literal, Protocol, runtime_checkable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

_LABELS = ("CU", "UC", "CC", "UU")


@runtime_checkable
class Constraint(Protocol):
    """What [`csid_jax.Problem`][] reads of a feasible set of the areas: a
    [`csid_jax.ConstraintSet`][], or a user's own (docs' "Extending")."""

    mass_fixed: bool

    def project(self, xi): ...

    def bounds(self): ...


class ConstraintSet(eqx.Module):
    """Feasible set of the area ratios xi; the gains are unconstrained.

    - `label`: `"CU"` box xi_min <= xi <= xi_max, mass free; `"UC"` mass M_B = M_B0,
        xi free; `"CC"` both; `"UU"` neither ([the model][model-constraint-sets]).
    - `xi_min`, `xi_max`: the box (paper: 0.5, 1.5).
    - `xi_floor`: lower bound for "free" areas, since a beam cannot have zero area.
    - `area_sum`: sum(xi) fixed by the mass equality (M_B is proportional to sum(xi)
        for equal-length sections); ignored by CU and UU.
    - `weights` `(n,)` (default None: all 1): the equality is then sum(weights xi) =
        `area_sum`; with each area's mass per unit xi (kg) it is a mass target in kg
        (`ConstraintSet.mass_target`, for areas of unequal mass: several appendages).
    """

    label: Literal["CU", "UC", "CC", "UU"] = eqx.field(static=True)
    xi_min: Float[Array, ""]
    xi_max: Float[Array, ""]
    xi_floor: Float[Array, ""]
    area_sum: Float[Array, ""]
    weights: Float[Array, " n"] | None = None

    def __init__(self, label, area_sum=10.0, xi_min=0.5, xi_max=1.5, xi_floor=0.05, weights=None):
        if label not in _LABELS:
            raise ValueError(f"ConstraintSet label must be one of {_LABELS}, got {label!r}.")
        values = {"area_sum": area_sum, "xi_min": xi_min, "xi_max": xi_max, "xi_floor": xi_floor}
        concrete = {}
        for name, value in values.items():
            if isinstance(value, jax.core.Tracer):
                continue
            if isinstance(value, bool | str) or np.ndim(value) != 0 or not np.isreal(value):
                raise TypeError(
                    f"ConstraintSet.{name} must be a number, got {type(value).__name__} {value!r}."
                )
            concrete[name] = float(value)
        if len(concrete) == len(values):
            if not 0 < concrete["xi_floor"] <= concrete["xi_min"] < concrete["xi_max"]:
                raise ValueError(
                    f"ConstraintSet needs 0 < xi_floor <= xi_min < xi_max, got xi_floor = {xi_floor!r}, "
                    f"xi_min = {xi_min!r}, xi_max = {xi_max!r}."
                )
            if not (np.isfinite(concrete["area_sum"]) and concrete["area_sum"] > 0):
                raise ValueError(
                    f"ConstraintSet.area_sum must be a finite sum(xi) > 0, got {area_sum!r}."
                )
        self.label = label
        self.xi_min = jnp.asarray(xi_min, dtype=jnp.float64)
        self.xi_max = jnp.asarray(xi_max, dtype=jnp.float64)
        self.xi_floor = jnp.asarray(xi_floor, dtype=jnp.float64)
        self.area_sum = jnp.asarray(area_sum, dtype=jnp.float64)
        if weights is not None:
            weights = jnp.asarray(weights, dtype=jnp.float64)
            if weights.ndim != 1 or weights.shape[0] < 1:
                raise ValueError(
                    f"ConstraintSet.weights must be a vector, got shape {weights.shape}."
                )
            if not isinstance(weights, jax.core.Tracer) and not np.all(
                np.isfinite(np.asarray(weights)) & (np.asarray(weights) > 0)
            ):
                raise ValueError(
                    f"ConstraintSet.weights must be finite and positive, got {np.asarray(weights)}."
                )
        self.weights = weights

    @classmethod
    def mass_target(
        cls, scenario, mass, label="CC", xi_min=0.5, xi_max=1.5, xi_floor=0.05
    ) -> ConstraintSet:
        """The mass equality M = `mass` (kg) on `scenario`'s areas, whatever mass each
        carries (`scenario.section_masses()`, kg per unit xi; rho A0 L / n for a one-beam
        scenario), with the box of `label` ("CC" or "UC")."""
        if label not in ("CC", "UC"):
            raise ValueError(
                f"ConstraintSet.mass_target: label must be 'CC' or 'UC', got {label!r}."
            )
        masses = getattr(scenario, "section_masses", None)
        if masses is None:
            n = scenario.design.n_sections
            weights = np.full(n, float(scenario.mass_per_length_ref * scenario.beam_length) / n)
        else:
            weights = np.asarray(masses(), dtype=np.float64)
        return cls(
            label, area_sum=mass, xi_min=xi_min, xi_max=xi_max, xi_floor=xi_floor, weights=weights
        )

    @property
    def boxed(self) -> bool:
        """Whether xi_min <= xi <= xi_max holds (CU, CC); otherwise only xi >= xi_floor."""
        return self.label[0] == "C"

    @property
    def mass_fixed(self) -> bool:
        """Whether the mass equality sum(xi) = area_sum holds (UC, CC)."""
        return self.label[1] == "C"

    def bounds(self):
        """`(lower, upper)` on each xi (upper may be +inf)."""
        if self.boxed:
            return self.xi_min, self.xi_max
        return self.xi_floor, jnp.asarray(jnp.inf)

    def project(self, xi: Float[Array, " n"]) -> Float[Array, " n"]:
        """The nearest feasible xi (Euclidean norm).

        With the mass equality the solution is clip(xi - lam, lower, upper), the sum of
        which falls monotonically in the one multiplier lam, found by bisection to
        machine precision (a fixed 200 halvings, so it traces once and is jit/vmap-safe).
        """
        lower, upper = self.bounds()
        if not self.mass_fixed:
            return jnp.clip(xi, lower, upper)
        if self.weights is not None:
            return self._project_weighted(xi, lower, upper)
        n = xi.shape[0]
        target = self.area_sum
        if not any(isinstance(v, jax.core.Tracer) for v in (lower, upper, target)):
            low, up, tot = (float(v) for v in (lower, upper, target))
            if not low * n <= tot <= up * n:
                raise ValueError(
                    f"Mass equality sum(xi) = {tot:g} is infeasible with bounds "
                    f"[{low:g}, {up:g}] on {n} sections."
                )
        else:  # traced (inside jit): the same check, at run time
            infeasible = (target < lower * n) | (target > upper * n)
            xi = eqx.error_if(
                xi,
                infeasible,
                "ConstraintSet: the mass equality sum(xi) = area_sum is infeasible with the bounds.",
            )
        # Bracket: at lam_lo every xi is at its upper bound (or the sum exceeds target),
        # at lam_hi every xi is at its lower bound.
        span = jnp.abs(target) + jnp.sum(jnp.abs(xi)) + 1.0
        lam_lo = jnp.min(xi) - span
        lam_hi = jnp.max(xi) - lower

        def halve(_, bracket):
            lo, hi = bracket
            mid = 0.5 * (lo + hi)
            too_big = jnp.sum(jnp.clip(xi - mid, lower, upper)) > target
            return jnp.where(too_big, mid, lo), jnp.where(too_big, hi, mid)

        lo, hi = jax.lax.fori_loop(0, 200, halve, (lam_lo, lam_hi))
        lam = 0.5 * (lo + hi)
        projected = jnp.clip(xi - lam, lower, upper)
        # Remove the last rounding of the sum on the free components.
        free = (projected > lower) & (projected < upper)
        n_free = jnp.maximum(jnp.sum(free), 1)
        return projected + free * (target - jnp.sum(projected)) / n_free

    def _project_weighted(self, xi, lower, upper):
        """The projection onto l <= xi <= u, w . xi = area_sum: clip(xi - lam w, l, u),
        whose w-weighted sum falls monotonically in lam, found by bisection (200 halvings)."""
        w, target = self.weights, self.area_sum
        if w.shape != xi.shape:
            raise ValueError(f"ConstraintSet.weights has shape {w.shape}, the areas {xi.shape}.")
        if not any(isinstance(v, jax.core.Tracer) for v in (lower, upper, target, w)):
            low, up, tot = (float(v) for v in (lower, upper, target))
            least, most = low * float(jnp.sum(w)), up * float(jnp.sum(w))
            if not least <= tot <= most:
                raise ValueError(
                    f"Mass equality sum(w xi) = {tot:g} is infeasible with bounds [{low:g}, {up:g}]: "
                    f"the boxes allow {least:g} to {most:g}."
                )
        else:
            infeasible = (target < lower * jnp.sum(w)) | (target > upper * jnp.sum(w))
            xi = eqx.error_if(
                xi,
                infeasible,
                "ConstraintSet: the mass equality sum(w xi) = area_sum is infeasible with the bounds.",
            )
        ratio = xi / w
        span = jnp.abs(target) / jnp.min(w) + jnp.sum(jnp.abs(ratio)) + 1.0
        lam_lo = jnp.min(ratio) - span
        lam_hi = jnp.max(ratio) - lower / jnp.max(w)

        def halve(_, bracket):
            lo, hi = bracket
            mid = 0.5 * (lo + hi)
            too_big = w @ jnp.clip(xi - mid * w, lower, upper) > target
            return jnp.where(too_big, mid, lo), jnp.where(too_big, hi, mid)

        lo, hi = jax.lax.fori_loop(0, 200, halve, (lam_lo, lam_hi))
        projected = jnp.clip(xi - 0.5 * (lo + hi) * w, lower, upper)
        # Remove the last rounding of the sum along w on the free components.
        free = (projected > lower) & (projected < upper)
        share = jnp.where(free, w, 0.0)
        return projected + share * (target - w @ projected) / jnp.maximum(share @ share, 1e-300)


class BlockConstraint(eqx.Module):
    """Constraint sets on consecutive blocks of the areas, each projected on its own: a
    mass target per appendage ([`csid_jax.mass_targets`][]). Every block has the same
    box (`bounds`); `mass_fixed` if any block fixes its mass.

    - `blocks`: one [`csid_jax.ConstraintSet`][] per block; `sizes` (static): each
      block's number of areas, in the design's order.
    """

    blocks: tuple[ConstraintSet, ...]
    sizes: tuple[int, ...] = eqx.field(static=True)

    def __init__(self, blocks, sizes):
        blocks, sizes = tuple(blocks), tuple(int(n) for n in sizes)
        if not blocks or len(blocks) != len(sizes) or min(sizes) < 1:
            raise ValueError(
                f"BlockConstraint needs one ConstraintSet per block of >= 1 areas, got "
                f"{len(blocks)} sets and sizes {sizes}."
            )
        first = blocks[0]
        for block in blocks:
            if not isinstance(block, ConstraintSet):
                raise TypeError(
                    f"BlockConstraint: a block is a {type(block).__name__}, not a ConstraintSet."
                )
            same = block.label[0] == first.label[0] and all(
                float(getattr(block, k)) == float(getattr(first, k))
                for k in ("xi_min", "xi_max", "xi_floor")
            )
            if not same:
                raise ValueError(
                    "BlockConstraint: every block must have the same box (label, xi_min, xi_max, xi_floor)."
                )
            if block.weights is not None and block.weights.shape[0] != sizes[blocks.index(block)]:
                raise ValueError("BlockConstraint: a block's weights do not match its size.")
        self.blocks, self.sizes = blocks, sizes

    @property
    def mass_fixed(self) -> bool:
        return any(block.mass_fixed for block in self.blocks)

    def bounds(self):
        """`(lower, upper)` on each xi, every block's."""
        return self.blocks[0].bounds()

    def project(self, xi: Float[Array, " n"]) -> Float[Array, " n"]:
        """Each block's nearest feasible areas (the blocks' sets are independent, so this
        is the Euclidean projection onto their product)."""
        if xi.shape[0] != sum(self.sizes):
            raise ValueError(f"BlockConstraint: {xi.shape[0]} areas for blocks of {self.sizes}.")
        parts = jnp.split(xi, np.cumsum(self.sizes)[:-1])
        return jnp.concatenate([b.project(p) for b, p in zip(self.blocks, parts, strict=True)])

    def normals(self) -> np.ndarray:
        """`(equalities, n)`: each mass-fixed block's equality normal (its weights, or
        ones) on its own areas."""
        rows, start = [], 0
        for block, n in zip(self.blocks, self.sizes, strict=True):
            if block.mass_fixed:
                row = np.zeros(sum(self.sizes))
                row[start : start + n] = 1.0 if block.weights is None else np.asarray(block.weights)
                rows.append(row)
            start += n
        return np.asarray(rows).reshape(len(rows), sum(self.sizes))


def mass_targets(scenario, masses: dict, label="CC", xi_min=0.5, xi_max=1.5, xi_floor=0.05):
    """A mass target per area set of a several-appendage scenario
    ([`csid_jax.AppendageScenario`][]): `masses` = {set name: kg} (a set left out keeps its
    mass free within the box), each projected on its own. **Returns:** a
    [`csid_jax.BlockConstraint`][]."""
    sets = dict(getattr(scenario, "area_sets", ()))
    if not sets:
        raise TypeError(
            "mass_targets: the scenario has no area sets (a csid_jax.AppendageScenario has)."
        )
    unknown = sorted(set(masses) - set(sets))
    if unknown:
        raise ValueError(f"mass_targets: unknown area set(s) {unknown}; the sets are {list(sets)}.")
    per_area = np.asarray(scenario.section_masses(), dtype=np.float64)
    blocks, start = [], 0
    box = dict(xi_min=xi_min, xi_max=xi_max, xi_floor=xi_floor)
    for name, n in sets.items():
        weights = per_area[start : start + n]
        if name in masses:
            blocks.append(ConstraintSet(label, area_sum=masses[name], weights=weights, **box))
        else:
            blocks.append(ConstraintSet(label[0] + "U", **box))
        start += n
    return BlockConstraint(blocks, tuple(sets.values()))
