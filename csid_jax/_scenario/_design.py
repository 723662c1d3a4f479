"""The design vector's layout: which entries are section areas and which are gains.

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


@dataclasses.dataclass(frozen=True)
class DesignLayout:
    """The layout of a design gamma `(size,)`: `n_sections` area ratios xi_i = A_i / A0
    (root first, dimensionless), then the feedback gains in `gain_names` order.
    `area_names` (default `xi_1` .. `xi_n`) labels the areas (a spacecraft of several
    appendages names each one's).

    The optimizers work in scaled variables z = [xi, log G] (gains are positive and span
    decades); [`to_scaled`][csid_jax.DesignLayout.to_scaled] and
    [`from_scaled`][csid_jax.DesignLayout.from_scaled] convert.
    """

    n_sections: int
    gain_names: tuple[str, ...] = PLANAR_GAINS
    gain_units: tuple[str, ...] = PLANAR_GAIN_UNITS
    area_names: tuple[str, ...] | None = None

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

    @property
    def n_gains(self) -> int:
        """Number of feedback gains."""
        return len(self.gain_names)

    @property
    def size(self) -> int:
        """Length of the design vector: `n_sections + n_gains`."""
        return self.n_sections + self.n_gains

    @property
    def names(self) -> tuple[str, ...]:
        """One label per entry: the `area_names` (`xi_1` .. `xi_n`), then the gain names."""
        if self.area_names is not None:
            return tuple(self.area_names) + self.gain_names
        return tuple(f"xi_{i + 1}" for i in range(self.n_sections)) + self.gain_names

    def areas(self, gamma):
        """The area ratios xi `(n_sections,)` of `gamma` (or of z: the same entries)."""
        return gamma[..., : self.n_sections]

    def gains(self, gamma):
        """The gains `(n_gains,)` of `gamma` (of z: their logarithms)."""
        return gamma[..., self.n_sections :]

    def split(self, gamma):
        """`(areas, gains)` of `gamma`, after checking its length."""
        self.check(gamma)
        return self.areas(gamma), self.gains(gamma)

    def join(self, areas, gains):
        """The design `(size,)` of areas `(n_sections,)` and gains `(n_gains,)`; numpy in,
        numpy out, else JAX."""
        xp = jnp if isinstance(areas, jax.Array) or isinstance(gains, jax.Array) else np
        areas, gains = xp.asarray(areas, dtype=xp.float64), xp.asarray(gains, dtype=xp.float64)
        if areas.shape != (self.n_sections,) or gains.shape != (self.n_gains,):
            raise ValueError(
                f"DesignLayout.join needs areas ({self.n_sections},) and gains ({self.n_gains},), "
                f"got {areas.shape} and {gains.shape}."
            )
        return xp.concatenate([areas, gains])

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
            raise ValueError(
                f"{what} must have shape ({self.size},) = {self.n_sections} section areas + "
                f"{self.n_gains} gains, got {shape}."
            )
        if not isinstance(gamma, jax.core.Tracer) and not np.all(
            np.isfinite(np.asarray(gamma, dtype=np.float64))
        ):
            raise ValueError(f"{what} must be finite, got {np.asarray(gamma)}.")

    def to_scaled(self, gamma) -> np.ndarray:
        """gamma = [xi, G] -> z = [xi, log G], numpy float64."""
        self.check(gamma)
        gamma = np.asarray(gamma, dtype=np.float64)
        if np.any(self.gains(gamma) <= 0):
            raise ValueError("Gains must be positive to be optimised in log variables.")
        return np.concatenate([self.areas(gamma), np.log(self.gains(gamma))])

    def from_scaled(self, z):
        """z = [xi, log G] -> gamma = [xi, G]; numpy in, numpy out, JAX in, JAX out."""
        xp = jnp if isinstance(z, jax.Array) else np
        return xp.concatenate([self.areas(z), xp.exp(self.gains(z))])

    def project(self, gamma, constraint):
        """`gamma` (or z) with its areas projected onto `constraint` (a
        [`csid_jax.ConstraintSet`][]); the gains pass unchanged. JAX array out."""
        gamma = jnp.asarray(gamma)
        return jnp.concatenate([constraint.project(self.areas(gamma)), self.gains(gamma)])

    def describe(self, gamma, digits: int = 4) -> str:
        """`xi = [..], G1 = .. N m/rad, ..`: a design in one line, with units."""
        gamma = np.asarray(gamma, dtype=np.float64)
        areas = ", ".join(f"{x:.{digits}g}" for x in self.areas(gamma))
        gains = ", ".join(
            f"{n} = {g:.{digits}g} {u}"
            for n, g, u in zip(self.gain_names, self.gains(gamma), self.gain_units, strict=True)
        )
        return f"xi = [{areas}], {gains}"
