"""The scenario of a hub carrying several flexible appendages: every 3-D field, plus the
appendages, each an [`csid_jax.Appendage`][]."""

from __future__ import annotations

import inspect

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._scenario._design import DesignLayout
from .._spatial._scenario import SpatialScenario
from .._structure._fea import beam_model
from ._appendage import Appendage, appendage_from_table, appendage_to_table, filled
from ._beams import nominal_inertia, one_beam_scenario


def default_appendages(scenario) -> tuple[Appendage, ...]:
    """The one-beam spacecraft's beam as an appendage: clamped at `hub_radius` on a1,
    pointing along a1, its first bending family along a2, with the scenario's initial
    modal state."""
    return (
        Appendage(
            name="beam",
            mount=jnp.stack(
                [scenario.hub_radius, 0.0 * scenario.hub_radius, 0.0 * scenario.hub_radius]
            ),
            axis=np.array([1.0, 0.0, 0.0]),
            bending=np.array([0.0, 1.0, 0.0]),
            eta0=jnp.concatenate([scenario.eta0, scenario.eta0_out]),
            eta_rate0=jnp.concatenate([scenario.eta_rate0, scenario.eta_rate0_out]),
        ),
    )


class AppendageScenario(SpatialScenario):
    """A [`csid_jax.SpatialScenario`][] whose hub carries `appendages`, a tuple of
    [`csid_jax.Appendage`][]s, each clamped at its own point, pointing its own way, with
    its own beam and modes; the hub couples them.

    The other fields keep their 3-D meaning. The beam fields (`beam_length`, `area_ref`,
    `density`, `youngs_modulus`, `inertia_ref`, `bending_inertia_ratio`, `n_sections`,
    `elements_per_section`, `n_modes`, `n_modes_out`) are the defaults of an appendage
    that leaves its own out: the counts are resolved when the scenario is built, the
    floats read wherever they are used (`beams`). Without
    `appendages` the spacecraft is the one-beam 3-D model's, its beam on a1 at
    `hub_radius` with `eta0`, `eta0_out` (and rates) as its initial modal state.

    **The design** `gamma`: the areas of each area set (`Appendage.areas`) in the order
    the appendages first name them, root first, then the gains G1..G4 shared by every
    loop (the hub's attitude loop, and each tip actuator's loop on its own tip).

    Axial and torsion modes are not offered with appendages (`n_modes_axial` and
    `n_modes_torsion` must be 0); give each appendage's initial modal state on the
    appendage, not in `eta0`.

    **Refused before any solve**, naming the appendage and the field: no appendage; two
    with one name; a root inside the hub's radius (|mount| < `hub_radius`); two at one
    point pointing one way; a zero axis, or a bending direction along the axis; an
    appendage with no sections; appendages that share areas with another number of
    sections or another length.
    """

    appendages: tuple[Appendage, ...]

    def __init__(self, appendages=None, **values):
        super().__init__(**values)
        for name in ("n_modes_axial", "n_modes_torsion"):
            if getattr(self, name) != 0:
                raise ValueError(
                    f"AppendageScenario.{name} must be 0: axial and torsion modes are not offered "
                    "with appendages."
                )
        if appendages is None:
            appendages = default_appendages(self)
        else:
            for name in ("eta0", "eta_rate0", "eta0_out", "eta_rate0_out"):
                value = getattr(self, name)
                if not isinstance(value, jax.core.Tracer) and np.any(np.asarray(value) != 0):
                    raise ValueError(
                        f"AppendageScenario.{name} is nonzero: with appendages, give each one's "
                        "initial modal state as Appendage.eta0 and Appendage.eta_rate0."
                    )
        if isinstance(appendages, Appendage) or not isinstance(appendages, tuple | list):
            raise TypeError(
                "AppendageScenario.appendages must be a tuple of csid_jax.Appendage, got "
                f"{type(appendages).__name__}."
            )
        if not appendages:
            raise ValueError("AppendageScenario.appendages is empty: the hub needs an appendage.")
        for a in appendages:
            if not isinstance(a, Appendage):
                raise TypeError(
                    f"AppendageScenario.appendages holds a {type(a).__name__}, not a csid_jax.Appendage."
                )
        self.appendages = tuple(a.resolved(self) for a in appendages)
        _check_together(self.beams, self.hub_radius)

    __init__.__signature__ = inspect.Signature(
        [
            inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD),
            inspect.Parameter("appendages", inspect.Parameter.POSITIONAL_OR_KEYWORD, default=None),
        ]
        + [
            p
            for p in inspect.signature(SpatialScenario.__init__).parameters.values()
            if p.name != "self"
        ]
    )

    @classmethod
    def appendages_from_tables(cls, tables, source: str) -> tuple[Appendage, ...]:
        """The appendages of a scenario file's `[[appendage]]` tables (`source` names the
        file in errors)."""
        if not isinstance(tables, list):
            raise ValueError(f"{source}: appendage must be [[appendage]] tables, got {tables!r}.")
        return tuple(
            appendage_from_table(t, f"{source}: [[appendage]] {i + 1}")
            for i, t in enumerate(tables)
        )

    def appendage_tables(self) -> list[dict]:
        """The appendages as a scenario file's `[[appendage]]` tables."""
        return [appendage_to_table(a) for a in self.appendages]

    @property
    def beams(self) -> tuple[Appendage, ...]:
        """The appendages with every beam float they leave out taken from this scenario
        (what the model reads)."""
        return tuple(filled(a, self) for a in self.appendages)

    @property
    def area_sets(self) -> tuple[tuple[str, int], ...]:
        """`((name, n_sections), ...)`: the design's area sets in their order."""
        sets: dict[str, int] = {}
        for a in self.appendages:
            sets.setdefault(a.area_set, a.n_sections)
        return tuple(sets.items())

    @property
    def design(self) -> DesignLayout:
        """Every area set's areas (named `<set>.xi_<i>`), then G1..G4."""
        names = tuple(f"{name}.xi_{i + 1}" for name, n in self.area_sets for i in range(n))
        return DesignLayout(len(names), area_names=names)

    def appendage_areas(self, xi: Float[Array, " sections"]) -> tuple[Float[Array, " n"], ...]:
        """Each appendage's areas `(its n_sections,)` of the design's areas `xi`."""
        start, offsets = 0, {}
        for name, n in self.area_sets:
            offsets[name] = (start, n)
            start += n
        return tuple(
            xi[offsets[a.area_set][0] : offsets[a.area_set][0] + offsets[a.area_set][1]]
            for a in self.appendages
        )

    def section_masses(self) -> Float[Array, " sections"]:
        """d M / d xi of each design area, kg: rho A0 L / n of its appendage, summed over
        the appendages that share it."""
        masses = {name: 0.0 for name, _ in self.area_sets}
        for a in self.beams:
            masses[a.area_set] = masses[a.area_set] + a.density * a.area_ref * a.beam_length / (
                a.n_sections
            )
        return jnp.concatenate([jnp.full(n, 1.0) * masses[name] for name, n in self.area_sets])

    def beam_mass(self, xi) -> Float[Array, ""]:
        """The appendages' mass for areas `xi` `(n_sections,)`, kg."""
        return self.section_masses() @ jnp.asarray(xi, dtype=jnp.float64)

    def gain_scales(self) -> Float[Array, " 4"]:
        """What `csid_jax.starting_gains` measures each gain against on this spacecraft:
        I* / t_m^2 and I* / t_m, I* = k^T I* k the nominal rigid inertia about the slew
        axis k; omega_1^2 / Psi_1(L)^2 and omega_1 / Psi_1(L)^2 of the first actuated
        appendage's uniform beam (the first appendage's if none is actuated)."""
        k = self.slew_unit_axis
        inertia = k @ nominal_inertia(self) @ k
        actuated = [a for a in self.beams if a.tip_actuator] or list(self.beams)
        first = actuated[0]
        beam = beam_model(jnp.ones(first.n_sections), one_beam_scenario(first, self))
        omega, tip = beam.omega[0], beam.tip_shape[0]
        t_m = self.slew_time
        return jnp.stack([inertia / t_m**2, inertia / t_m, omega**2 / tip**2, omega / tip**2])

    @property
    def lever_arm(self) -> Float[Array, " forces"]:
        """l = |mount| + L of each actuated appendage, repeated for its two force axes, m:
        weights the tip forces in the control-energy term (the one-beam model's r_h + L)."""
        arms = [jnp.sqrt(a.mount @ a.mount) + a.beam_length for a in self.beams if a.tip_actuator]
        return jnp.repeat(jnp.stack(arms), 2) if arms else jnp.zeros(0)


def _check_together(appendages, hub_radius) -> None:
    """The refusals that concern several appendages, or the hub, on concrete values."""
    names = [a.name for a in appendages]
    for name in names:
        if names.count(name) > 1:
            raise ValueError(f"AppendageScenario: two appendages are named {name!r}.")
    if not isinstance(hub_radius, jax.core.Tracer):
        for a in appendages:
            if isinstance(a.mount, jax.core.Tracer):
                continue
            mount = np.asarray(a.mount)
            if mount @ np.asarray(a.axis) < 0:
                raise ValueError(
                    f"Appendage {a.name!r}: axis {np.asarray(a.axis)} points into the hub from its "
                    f"mount {mount} (mount . axis < 0)."
                )
            distance = float(np.linalg.norm(mount))
            if distance < float(hub_radius) * (1 - 1e-12):
                raise ValueError(
                    f"Appendage {a.name!r}: mount {np.asarray(a.mount)} is {distance:g} m from the hub "
                    f"centre, inside the hub's radius {float(hub_radius):g} m."
                )
    concrete = [
        a for a in appendages if not any(isinstance(v, jax.core.Tracer) for v in (a.mount, a.axis))
    ]
    for i, a in enumerate(concrete):
        for b in concrete[i + 1 :]:
            ua = np.asarray(a.axis) / np.linalg.norm(np.asarray(a.axis))
            ub = np.asarray(b.axis) / np.linalg.norm(np.asarray(b.axis))
            if np.allclose(
                np.asarray(a.mount), np.asarray(b.mount), rtol=0, atol=1e-9
            ) and np.allclose(ua, ub, rtol=0, atol=1e-9):
                raise ValueError(
                    f"Appendages {a.name!r} and {b.name!r} are clamped at one point "
                    f"{np.asarray(a.mount)} pointing one way {ua}."
                )
    first: dict[str, Appendage] = {}
    for a in appendages:
        other = first.setdefault(a.area_set, a)
        if other is a:
            continue
        if a.n_sections != other.n_sections:
            raise ValueError(
                f"Appendage {a.name!r}: it shares the areas {a.area_set!r} with {other.name!r}, "
                f"but has n_sections = {a.n_sections} against {other.n_sections}."
            )
        lengths = (a.beam_length, other.beam_length)
        if not any(isinstance(v, jax.core.Tracer) for v in lengths):
            if not np.isclose(float(lengths[0]), float(lengths[1]), rtol=1e-12, atol=0):
                raise ValueError(
                    f"Appendage {a.name!r}: it shares the areas {a.area_set!r} with {other.name!r}, "
                    f"but its beam_length {float(lengths[0]):g} m differs from {float(lengths[1]):g} m."
                )
