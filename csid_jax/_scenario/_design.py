"""The design vector's layout: which entries are section areas, gains and positions.

Every part of csid_jax that splits, joins, scales, projects or names a design goes
through a [`DesignLayout`][csid_jax.DesignLayout], so no code slices gamma by a literal
length; a model with another number of sections or gains brings its own layout.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

# The planar model's gains and their units: attitude G1, G2 on the hub, tip G3, G4.
PLANAR_GAINS = ("G1", "G2", "G3", "G4")
PLANAR_GAIN_UNITS = ("N m/rad", "N m s/rad", "N/m", "N s/m")


# The names of the placement variables a planar scenario may design (`design_positions`).
POSITION_NAMES = {
    "none": (),
    "actuator": ("s_actuator",),
    "sensor": ("s_sensor",),
    "both": ("s_actuator", "s_sensor"),
}


@dataclasses.dataclass(frozen=True)
class DesignLayout:
    """The layout of a design gamma `(size,)`: `n_sections` area ratios xi_i = A_i / A0
    (root first, dimensionless), then the feedback gains in `gain_names` order, then the
    `position_names` (none by default): positions along the beam as fractions s = x / L
    of its length, each bounded to [`position_lower`, 1] (1: the tip). `area_names`
    (default `xi_1` .. `xi_n`) labels the areas (a spacecraft of several appendages names
    each one's).

    The optimizers work in scaled variables z = [xi, log G, s] (gains are positive and
    span decades); [`to_scaled`][csid_jax.DesignLayout.to_scaled] and
    [`from_scaled`][csid_jax.DesignLayout.from_scaled] convert.
    """

    n_sections: int
    gain_names: tuple[str, ...] = PLANAR_GAINS
    gain_units: tuple[str, ...] = PLANAR_GAIN_UNITS
    area_names: tuple[str, ...] | None = None
    position_names: tuple[str, ...] = ()
    position_lower: float = 0.0

    def __post_init__(self):
        if isinstance(self.n_sections, bool) or not isinstance(self.n_sections, int | np.integer):
            raise TypeError(f"DesignLayout.n_sections must be an int, got {self.n_sections!r}.")
        if self.n_sections < 1:
            raise ValueError(f"DesignLayout.n_sections must be >= 1, got {self.n_sections}.")
        if len(self.gain_units) != len(self.gain_names):
            raise ValueError(
                f"DesignLayout: {len(self.gain_names)} gain names but {len(self.gain_units)} units."
            )
        object.__setattr__(self, "n_sections", int(self.n_sections))
        if self.area_names is not None and len(self.area_names) != self.n_sections:
            raise ValueError(
                f"DesignLayout: {len(self.area_names)} area names for {self.n_sections} sections."
            )
        if not 0.0 <= self.position_lower < 1.0:
            raise ValueError(
                f"DesignLayout.position_lower must be in [0, 1), got {self.position_lower!r}."
            )
        object.__setattr__(self, "position_names", tuple(self.position_names))

    @property
    def n_gains(self) -> int:
        """Number of feedback gains."""
        return len(self.gain_names)

    @property
    def n_positions(self) -> int:
        """Number of position variables."""
        return len(self.position_names)

    @property
    def size(self) -> int:
        """Length of the design vector: `n_sections + n_gains + n_positions`."""
        return self.n_sections + self.n_gains + self.n_positions

    @property
    def names(self) -> tuple[str, ...]:
        """One label per entry: the `area_names` (`xi_1` .. `xi_n`), the gain names, then
        the position names."""
        if self.area_names is not None:
            areas = tuple(self.area_names)
        else:
            areas = tuple(f"xi_{i + 1}" for i in range(self.n_sections))
        return areas + self.gain_names + self.position_names

    def areas(self, gamma):
        """The area ratios xi `(n_sections,)` of `gamma` (or of z: the same entries)."""
        return gamma[..., : self.n_sections]

    def gains(self, gamma):
        """The gains `(n_gains,)` of `gamma` (of z: their logarithms)."""
        return gamma[..., self.n_sections : self.n_sections + self.n_gains]

    def positions(self, gamma):
        """The positions s = x / L `(n_positions,)` of `gamma` (or of z: the same entries)."""
        return gamma[..., self.n_sections + self.n_gains :]

    def with_areas(self, gamma, areas):
        """`gamma` (or z) with its areas replaced by `areas` `(n_sections,)`; numpy in,
        numpy out, else JAX."""
        xp = jnp if isinstance(gamma, jax.Array) or isinstance(areas, jax.Array) else np
        return xp.concatenate([xp.asarray(areas), xp.asarray(gamma)[..., self.n_sections :]])

    def scale_jacobian(self, gamma):
        """d gamma / d z `(size,)`, the diagonal of the map z -> gamma at `gamma`: 1 for
        the areas and positions, G for each gain."""
        xp = jnp if isinstance(gamma, jax.Array) else np
        ones = xp.ones(self.n_sections)
        return xp.concatenate([ones, self.gains(gamma), xp.ones(self.n_positions)])

    def split(self, gamma):
        """`(areas, gains)` of `gamma`, after checking its length."""
        self.check(gamma)
        return self.areas(gamma), self.gains(gamma)

    def join(self, areas, gains, positions=()):
        """The design `(size,)` of areas `(n_sections,)`, gains `(n_gains,)` and positions
        `(n_positions,)` (none by default); numpy in, numpy out, else JAX."""
        arrays = (areas, gains, positions)
        xp = jnp if any(isinstance(a, jax.Array) for a in arrays) else np
        areas, gains, positions = (xp.asarray(a, dtype=xp.float64) for a in arrays)
        if (
            areas.shape != (self.n_sections,)
            or gains.shape != (self.n_gains,)
            or positions.shape != (self.n_positions,)
        ):
            raise ValueError(
                f"DesignLayout.join needs areas ({self.n_sections},), gains ({self.n_gains},) and "
                f"positions ({self.n_positions},), got {areas.shape}, {gains.shape} and "
                f"{positions.shape}."
            )
        return xp.concatenate([areas, gains, positions])

    def check(self, gamma, what: str = "gamma") -> None:
        """Raise `TypeError` unless `gamma` holds real numbers (float or int; not bool,
        complex or strings) and `ValueError` unless it has shape `(size,)` and, where it
        is concrete (not traced), is finite."""
        dtype = gamma.dtype if hasattr(gamma, "dtype") else np.asarray(gamma).dtype
        if dtype == np.bool_ or not (
            np.issubdtype(dtype, np.floating) or np.issubdtype(dtype, np.integer)
        ):
            raise TypeError(
                f"{what} must hold real numbers (float64), got an array of dtype {dtype}."
            )
        shape = np.shape(gamma)
        if shape != (self.size,):
            placed = f" + {self.n_positions} positions" if self.n_positions else ""
            raise ValueError(
                f"{what} must have shape ({self.size},) = {self.n_sections} section areas + "
                f"{self.n_gains} gains{placed}, got {shape}."
            )
        if not isinstance(gamma, jax.core.Tracer) and not np.all(
            np.isfinite(np.asarray(gamma, dtype=np.float64))
        ):
            raise ValueError(f"{what} must be finite, got {np.asarray(gamma)}.")

    def to_scaled(self, gamma) -> np.ndarray:
        """gamma = [xi, G, s] -> z = [xi, log G, s], numpy float64."""
        self.check(gamma)
        gamma = np.asarray(gamma, dtype=np.float64)
        if np.any(self.gains(gamma) <= 0):
            raise ValueError("Gains must be positive to be optimised in log variables.")
        return np.concatenate([self.areas(gamma), np.log(self.gains(gamma)), self.positions(gamma)])

    def from_scaled(self, z):
        """z = [xi, log G, s] -> gamma = [xi, G, s]; numpy in, numpy out, JAX in, JAX out."""
        xp = jnp if isinstance(z, jax.Array) else np
        return xp.concatenate([self.areas(z), xp.exp(self.gains(z)), self.positions(z)])

    def clip_positions(self, gamma):
        """`gamma` (or z) with its positions clipped to [`position_lower`, 1]: their box."""
        if not self.n_positions:
            return gamma
        xp = jnp if isinstance(gamma, jax.Array) else np
        head = gamma[..., : self.n_sections + self.n_gains]
        placed = xp.clip(self.positions(gamma), self.position_lower, 1.0)
        return xp.concatenate([head, placed], axis=-1)

    def project(self, gamma, constraint):
        """`gamma` (or z) with its areas projected onto `constraint` (a
        [`csid_jax.ConstraintSet`][]) and its positions onto their box; the gains pass
        unchanged. JAX array out."""
        gamma = jnp.asarray(gamma)
        return self.clip_positions(self.with_areas(gamma, constraint.project(self.areas(gamma))))

    def describe(self, gamma, digits: int = 4) -> str:
        """`xi = [..], G1 = .. N m/rad, ..`: a design in one line, with units (positions
        as s = x / L)."""
        gamma = np.asarray(gamma, dtype=np.float64)
        areas = ", ".join(f"{x:.{digits}g}" for x in self.areas(gamma))
        gains = ", ".join(
            f"{n} = {g:.{digits}g} {u}"
            for n, g, u in zip(self.gain_names, self.gains(gamma), self.gain_units, strict=True)
        )
        placed = "".join(
            f", {n} = {p:.{digits}g}"
            for n, p in zip(self.position_names, self.positions(gamma), strict=True)
        )
        return f"xi = [{areas}], {gains}{placed}"
