"""One flexible appendage of the hub: where it is clamped, which way it points, its beam,
its initial modal state and whether it carries a tip actuator."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

# The beam fields an appendage takes from its scenario when it leaves them out (None):
# name -> the scenario's field of the same meaning.
BEAM_FLOATS = (
    "beam_length",
    "area_ref",
    "density",
    "youngs_modulus",
    "inertia_ref",
    "bending_inertia_ratio",
)
BEAM_COUNTS = ("n_sections", "elements_per_section", "n_modes", "n_modes_out")


def _concrete(x) -> bool:
    return not isinstance(x, jax.core.Tracer)


class Appendage(eqx.Module):
    """A cantilevered beam clamped on the hub, with bending in two planes.

    **Geometry (hub axes a1, a2, a3, m):**

    - `mount` `(3,)`: the beam's root, from the hub centre A*.
    - `axis` `(3,)`: the direction of the undeformed beam (normalised here).
    - `bending` `(3,)`: the direction of its first (in-plane) bending family's deflection
      v; made normal to `axis`. The second family's w is along `axis x bending`.
      Default: `a3 x axis` (for the beam along a1, a2: the planar model's bending),
      which an axis along a3 does not define, so such an appendage must give it.

    **Beam** (None: the scenario's field of the same name, wherever it is read, so that
    changing the scenario's field changes every appendage that leaves it out):
    `beam_length` L (m),
    `area_ref` A0 (m^2), `density` (kg/m^3), `youngs_modulus` E (Pa), `inertia_ref` I0
    (m^4), `bending_inertia_ratio` (the second family's I over I0); static
    `n_sections`, `elements_per_section`, `n_modes` (first family), `n_modes_out`
    (second family).

    **Design and control:** `areas` (static): the name of the set of section areas the
    appendage takes from the design vector; appendages with one name share one set (a
    mirrored pair of wings), so they must have the same `n_sections` and `beam_length`.
    Default: the appendage's own `name`. `tip_actuator` (static): a tip force on both
    transverse axes under the tip feedback -G3 (v, w)(L) - G4 (dv, dw)/dt(L), or none.

    **Initial state:** `eta0`, `eta_rate0` `(n_modes + n_modes_out,)`: the modal
    amplitudes and rates at t = 0 (first family, then second), m kg^(1/2) (and per s);
    default zero.
    """

    name: str = eqx.field(static=True)
    mount: Float[Array, " 3"]
    axis: Float[Array, " 3"]
    bending: Float[Array, " 3"] | None = None
    areas: str | None = eqx.field(static=True, default=None)
    tip_actuator: bool = eqx.field(static=True, default=True)
    beam_length: Float[Array, ""] | None = None
    area_ref: Float[Array, ""] | None = None
    density: Float[Array, ""] | None = None
    youngs_modulus: Float[Array, ""] | None = None
    inertia_ref: Float[Array, ""] | None = None
    bending_inertia_ratio: Float[Array, ""] | None = None
    n_sections: int | None = eqx.field(static=True, default=None)
    elements_per_section: int | None = eqx.field(static=True, default=None)
    n_modes: int | None = eqx.field(static=True, default=None)
    n_modes_out: int | None = eqx.field(static=True, default=None)
    eta0: Float[Array, " modes"] | None = None
    eta_rate0: Float[Array, " modes"] | None = None

    @property
    def area_set(self) -> str:
        """The name of the design's area set this appendage takes."""
        return self.name if self.areas is None else self.areas

    @property
    def n_all_modes(self) -> int:
        """Modes of both bending families."""
        return self.n_modes + self.n_modes_out

    @property
    def n_elements(self) -> int:
        return self.n_sections * self.elements_per_section

    def frame(self) -> Float[Array, "3 3"]:
        """C `(3, 3)`: the appendage's axes (axis, bending, axis x bending) as columns, in
        hub axes (it maps the appendage's components to the hub's)."""
        a = self.axis / jnp.sqrt(self.axis @ self.axis)
        b = self.bending - (self.bending @ a) * a
        b = b / jnp.sqrt(b @ b)
        return jnp.stack([a, b, jnp.cross(a, b)], 1)

    def resolved(self, scenario) -> Appendage:
        """This appendage with every None taken from `scenario` and every value checked
        (concrete values at once, naming the appendage and the field)."""
        who = f"Appendage {self.name!r}"
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Appendage.name must be a nonempty string, got {self.name!r}.")
        values = {}
        for name in BEAM_COUNTS:
            count = getattr(self, name)
            count = getattr(scenario, name) if count is None else count
            if isinstance(count, np.integer):
                count = int(count)
            least = 1
            if not isinstance(count, int) or isinstance(count, bool) or count < least:
                raise ValueError(f"{who}: {name} must be an int >= {least}, got {count!r}.")
            values[name] = count
        dofs = 2 * values["n_sections"] * values["elements_per_section"]
        for name in ("n_modes", "n_modes_out"):
            if values[name] > dofs:
                raise ValueError(
                    f"{who}: {name} = {values[name]} exceeds the {dofs} free degrees of freedom "
                    "of its mesh."
                )
        for name in BEAM_FLOATS:
            # Left out: None, the scenario's field at every use (`filled`), so that
            # changing it (eqx.tree_at, uncertainty, jax.grad) changes this appendage too.
            value = getattr(self, name)
            values[name] = None if value is None else _checked(who, name, value, (), positive=True)
        mount = _checked(who, "mount", self.mount, (3,))
        axis = _checked(who, "axis", self.axis, (3,))
        if self.bending is None:
            if _concrete(axis):
                default = np.cross([0.0, 0.0, 1.0], np.asarray(axis))
                if not np.linalg.norm(default) > 1e-12 * np.linalg.norm(np.asarray(axis)):
                    raise ValueError(
                        f"{who}: bending must be given for an axis along a3 ({np.asarray(axis)}): "
                        "the default a3 x axis is zero."
                    )
            bending = jnp.cross(jnp.array([0.0, 0.0, 1.0]), axis)
        else:
            bending = _checked(who, "bending", self.bending, (3,))
        if all(_concrete(v) for v in (axis, bending)):
            a, b = np.asarray(axis), np.asarray(bending)
            if not np.linalg.norm(a) > 0:
                raise ValueError(f"{who}: axis must be a nonzero vector, got {a}.")
            unit = a / np.linalg.norm(a)
            normal = b - (b @ unit) * unit
            if not np.linalg.norm(normal) > 1e-9 * max(np.linalg.norm(b), 1e-300):
                raise ValueError(
                    f"{who}: bending {b} must not be parallel to axis {a} (it sets the first "
                    "bending plane)."
                )
        else:
            axis = eqx.error_if(
                axis, ~(jnp.max(jnp.abs(axis)) > 0), f"{who}: axis must be nonzero."
            )
        n = values["n_modes"] + values["n_modes_out"]
        modal = {}
        for name in ("eta0", "eta_rate0"):
            value = getattr(self, name)
            modal[name] = _checked(who, name, np.zeros(n) if value is None else value, (n,))
        return Appendage(
            name=self.name,
            mount=mount,
            axis=axis,
            bending=bending,
            areas=self.areas,
            tip_actuator=_flag(who, self.tip_actuator),
            **values,
            **modal,
        )


def filled(appendage: Appendage, scenario) -> Appendage:
    """`appendage` with each beam float it leaves out (None) taken from `scenario`'s field
    of the same name (what the dynamics, masses and inertias read)."""
    missing = [name for name in BEAM_FLOATS if getattr(appendage, name) is None]
    if not missing:
        return appendage
    return eqx.tree_at(
        lambda a: tuple(getattr(a, name) for name in missing),
        appendage,
        tuple(getattr(scenario, name) for name in missing),
        is_leaf=lambda x: x is None,
    )


def _flag(who, value) -> bool:
    if not isinstance(value, bool | np.bool_):
        raise ValueError(f"{who}: tip_actuator must be True or False, got {value!r}.")
    return bool(value)


def _checked(who, name, value, shape, positive=False):
    """`value` as a float64 array of `shape`, finite (and positive), or a ValueError
    naming the appendage and the field; traced values are checked at run time."""
    array = jnp.asarray(value, dtype=jnp.float64)
    if array.shape != shape:
        raise ValueError(f"{who}: {name} must have shape {shape}, got {array.shape}.")
    if _concrete(array):
        concrete = np.asarray(array)
        if not np.all(np.isfinite(concrete)) or (positive and not np.all(concrete > 0)):
            rule = "finite and positive" if positive else "finite"
            raise ValueError(f"{who}: {name} must be {rule}, got {concrete}.")
        return array
    bad = ~jnp.all(jnp.isfinite(array))
    if positive:
        bad = bad | ~jnp.all(array > 0)
    return eqx.error_if(array, bad, f"{who}: {name} is invalid (NaN or out of range).")


# A scenario file's [[appendage]] table: key -> kind ("vector": 3 numbers, "modes": a list
# of numbers, "float", "int", "str", "bool").
FILE_KEYS = {
    "name": "str",
    "mount": "vector",
    "axis": "vector",
    "bending": "vector",
    "areas": "str",
    "tip_actuator": "bool",
    **{name: "float" for name in BEAM_FLOATS},
    **{name: "int" for name in BEAM_COUNTS},
    "eta0": "modes",
    "eta_rate0": "modes",
}


def appendage_from_table(table, where: str) -> Appendage:
    """The [`csid_jax.Appendage`][] of one `[[appendage]]` table of a scenario file
    (`where` names it in errors): its `FILE_KEYS`, SI units. **Raises:** `ValueError`
    naming the table and the key."""
    if not isinstance(table, dict):
        raise ValueError(f"{where} must be a table ([[appendage]]), got {type(table).__name__}.")
    unknown = [k for k in table if k not in FILE_KEYS]
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; its keys are {list(FILE_KEYS)}.")
    for key in ("name", "mount", "axis"):
        if key not in table:
            raise ValueError(f"{where}: {key} is required.")
    values = {}
    for key, value in table.items():
        kind = FILE_KEYS[key]
        if kind in ("vector", "modes"):
            if not isinstance(value, list) or not all(
                isinstance(v, int | float) and not isinstance(v, bool) for v in value
            ):
                raise ValueError(f"{where}: {key} must be a list of numbers, got {value!r}.")
            if kind == "vector" and len(value) != 3:
                raise ValueError(f"{where}: {key} must have 3 numbers (hub axes), got {value!r}.")
            value = [float(v) for v in value]
        elif kind == "float":
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"{where}: {key} must be a number (SI units), got {value!r}.")
            value = float(value)
        elif kind == "int":
            if isinstance(value, bool) or not isinstance(value, int):
                raise ValueError(f"{where}: {key} must be an integer, got {value!r}.")
        elif kind == "bool" and not isinstance(value, bool):
            raise ValueError(f"{where}: {key} must be true or false, got {value!r}.")
        elif kind == "str" and not isinstance(value, str):
            raise ValueError(f"{where}: {key} must be a string, got {value!r}.")
        values[key] = value
    return Appendage(**values)


def appendage_to_table(appendage: Appendage) -> dict:
    """A resolved appendage as a scenario file's `[[appendage]]` table (plain values)."""
    table = {}
    for key, kind in FILE_KEYS.items():
        value = getattr(appendage, key)
        if value is None:
            continue
        if kind in ("vector", "modes"):
            value = [float(v) for v in np.asarray(value)]
        elif kind == "float":
            value = float(value)
        table[key] = value
    return table
