"""3-D frame (space-beam) finite element model of the appendage: axial, torsion and
two-plane bending of the cantilever, with each uncoupled family's modes solved apart."""

from __future__ import annotations

import operator

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jaxtyping import Array, Float

from ._fea import _check_areas, _element_matrices

# Node DOFs (u, v, w, theta_x, theta_y, theta_z): u along the beam axis a1, v along a2,
# w along a3; theta_z = dv/dx bends in the a1-a2 plane, theta_y = -dw/dx in the a1-a3 plane.
DOFS_PER_NODE = 6
COMPONENTS = ("u", "v", "w", "theta_x", "theta_y", "theta_z")
FAMILIES = ("axial", "torsion", "bending_y", "bending_z")
# Each family's node components; the first (u, theta_x, w, v) is made positive at the tip.
_FAMILY_COMPONENTS = {"axial": (0,), "torsion": (3,), "bending_y": (2, 4), "bending_z": (1, 5)}
_FIELDS = (
    "length",
    "mass_per_length",
    "axial_rigidity",
    "bending_rigidity_y",
    "bending_rigidity_z",
    "torsional_rigidity",
    "polar_inertia",
)


def _check_positive(name: str, value) -> Float[Array, ""]:
    """`value` as a float64 scalar, finite and positive: concrete values raise `ValueError`
    at once, traced ones (under `jit` or `grad`) at run time."""
    array = jnp.asarray(value, dtype=jnp.float64)
    if array.shape != ():
        raise ValueError(f"{name} must be a scalar, got shape {array.shape}.")
    if isinstance(array, jax.core.Tracer):
        bad = ~(jnp.isfinite(array) & (array > 0))
        return eqx.error_if(array, bad, f"{name} must be finite and positive.")
    if not (np.isfinite(float(array)) and float(array) > 0):
        raise ValueError(f"{name} must be finite and positive, got {float(array)}.")
    return array


def _check_count(name: str, value, minimum: int) -> int:
    try:
        count = operator.index(value)
    except TypeError:
        raise ValueError(f"{name} must be an int, got {value!r}.") from None
    if isinstance(value, bool) or count < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}.")
    return count


class FrameBeam(eqx.Module):
    """Reference section (xi = 1) of the 3-D frame beam; section i scales every property
    by its area ratio xi_i (the truss-like section: A, I_y, I_z, J and I_p all scale with A).

    - `length`: L, m. `mass_per_length`: rho A0, kg/m. `axial_rigidity`: E A0, N.
    - `bending_rigidity_y`: E I_y0, N m^2, bending in the a1-a3 plane (w, theta_y = -dw/dx).
    - `bending_rigidity_z`: E I_z0, N m^2, bending in the a1-a2 plane (v, theta_z = dv/dx).
    - `torsional_rigidity`: G J0, N m^2. `polar_inertia`: rho I_p0, kg m (rotary inertia
        per length about the beam axis).
    - `n_sections`, `elements_per_section`: the mesh (static).

    The float fields are float64 scalars, pytree leaves: `jax.grad` reaches them.
    """

    length: Float[Array, ""]
    mass_per_length: Float[Array, ""]
    axial_rigidity: Float[Array, ""]
    bending_rigidity_y: Float[Array, ""]
    bending_rigidity_z: Float[Array, ""]
    torsional_rigidity: Float[Array, ""]
    polar_inertia: Float[Array, ""]
    n_sections: int = eqx.field(static=True)
    elements_per_section: int = eqx.field(static=True)

    def __init__(
        self,
        length,
        mass_per_length,
        axial_rigidity,
        bending_rigidity_y,
        bending_rigidity_z,
        torsional_rigidity,
        polar_inertia,
        n_sections: int = 10,
        elements_per_section: int = 2,
    ):
        values = (
            length,
            mass_per_length,
            axial_rigidity,
            bending_rigidity_y,
            bending_rigidity_z,
            torsional_rigidity,
            polar_inertia,
        )  # in _FIELDS order
        for name, value in zip(_FIELDS, values, strict=True):
            setattr(self, name, _check_positive(f"FrameBeam.{name}", value))
        self.n_sections = _check_count("FrameBeam.n_sections", n_sections, 1)
        self.elements_per_section = _check_count(
            "FrameBeam.elements_per_section", elements_per_section, 1
        )

    @classmethod
    def from_material(
        cls,
        length,
        area_ref,
        density,
        youngs_modulus,
        inertia_ref,
        poisson_ratio=0.33,
        n_sections: int = 10,
        elements_per_section: int = 2,
    ) -> FrameBeam:
        """The beam of an isotropic material and a symmetric reference section.

        `length` m, `area_ref` A0 m^2, `density` rho kg/m^3, `youngs_modulus` E Pa,
        `inertia_ref` I0 m^4, `poisson_ratio` nu in (-1, 0.5]. Takes I_y0 = I_z0 = I0,
        J0 = 2 I0 and I_p0 = I_y0 + I_z0 (a round section), G = E / (2 (1 + nu)).
        """
        length, area_ref, density, youngs_modulus, inertia_ref = (
            _check_positive(f"FrameBeam.from_material {name}", value)
            for name, value in zip(
                ("length", "area_ref", "density", "youngs_modulus", "inertia_ref"),
                (length, area_ref, density, youngs_modulus, inertia_ref),
            )
        )
        nu = jnp.asarray(poisson_ratio, dtype=jnp.float64)
        if nu.shape != ():
            raise ValueError(f"poisson_ratio must be a scalar, got shape {nu.shape}.")
        if isinstance(nu, jax.core.Tracer):
            nu = eqx.error_if(nu, ~((nu > -1) & (nu <= 0.5)), "poisson_ratio must be in (-1, 0.5].")
        elif not -1.0 < float(nu) <= 0.5:
            raise ValueError(f"poisson_ratio must be in (-1, 0.5], got {float(nu)}.")
        shear_modulus = youngs_modulus / (2.0 * (1.0 + nu))
        return cls(
            length=length,
            mass_per_length=density * area_ref,
            axial_rigidity=youngs_modulus * area_ref,
            bending_rigidity_y=youngs_modulus * inertia_ref,
            bending_rigidity_z=youngs_modulus * inertia_ref,
            torsional_rigidity=shear_modulus * 2.0 * inertia_ref,
            polar_inertia=density * 2.0 * inertia_ref,
            n_sections=n_sections,
            elements_per_section=elements_per_section,
        )

    @property
    def n_elements(self) -> int:
        return self.n_sections * self.elements_per_section

    def checked(self) -> FrameBeam:
        """This beam with every float field checked (a field set by `eqx.tree_at` skips
        `__init__`): concrete bad values raise `ValueError`, traced ones at run time."""
        values = {
            name: _check_positive(f"FrameBeam.{name}", getattr(self, name)) for name in _FIELDS
        }
        return eqx.tree_at(lambda b: [getattr(b, n) for n in _FIELDS], self, list(values.values()))


def _unit_elements(h) -> Float[Array, "2 4 12 12"]:
    """Unit-property 12-DOF element matrices of each family, `(stiffness|mass, family, 12, 12)`,
    families in `FAMILIES` order; element DOFs are node a's six, then node b's."""
    bar_k = jnp.array([[1.0, -1.0], [-1.0, 1.0]]) / h
    bar_m = jnp.array([[2.0, 1.0], [1.0, 2.0]]) * (h / 6.0)
    herm_k, herm_m = _element_matrices(h)  # DOFs (w_a, w'_a, w_b, w'_b), as in _fea
    flip = np.array([1.0, -1.0, 1.0, -1.0])  # theta_y = -dw/dx flips the slope DOFs
    blocks = {
        "axial": (bar_k, bar_m),
        "torsion": (bar_k, bar_m),
        "bending_y": (herm_k * np.outer(flip, flip), herm_m * np.outer(flip, flip)),
        "bending_z": (herm_k, herm_m),
    }
    out = []
    for family in FAMILIES:  # four fixed families, unrolled at trace time
        comps = np.array(_FAMILY_COMPONENTS[family])
        local = np.concatenate([comps, DOFS_PER_NODE + comps])
        place = np.eye(2 * DOFS_PER_NODE)[:, local]  # (12, family DOFs): a constant embedding
        out.append(jnp.stack([place @ b @ place.T for b in blocks[family]]))
    return jnp.stack(out, axis=1)


def _family_properties(beam: FrameBeam) -> Float[Array, "2 4"]:
    """Reference (stiffness, mass) property of each family: the factors of `_unit_elements`."""
    stiff = [
        beam.axial_rigidity,
        beam.torsional_rigidity,
        beam.bending_rigidity_y,
        beam.bending_rigidity_z,
    ]
    inertia = [beam.mass_per_length, beam.polar_inertia, beam.mass_per_length, beam.mass_per_length]
    return jnp.stack([jnp.stack(stiff), jnp.stack(inertia)])


@eqx.filter_jit  # one compilation per mesh: eager calls would dispatch op by op
def _assemble(xi, beam: FrameBeam, clamped: bool):
    """`frame_matrices` of checked inputs."""
    n_el = beam.n_elements
    h = beam.length / n_el
    section = np.arange(n_el) // beam.elements_per_section
    unit = _unit_elements(h)
    props = _family_properties(beam)
    # (stiffness|mass, element, 12, 12): each family's property times the element's xi.
    element = jnp.einsum("sf,e,sfij->seij", props, xi[section], unit)
    dofs = DOFS_PER_NODE * np.arange(n_el)[:, None] + np.arange(12)[None, :]
    size = DOFS_PER_NODE * (n_el + 1)
    rows, cols = dofs[:, :, None], dofs[:, None, :]
    stiffness = jnp.zeros((size, size)).at[rows, cols].add(element[0])
    mass = jnp.zeros((size, size)).at[rows, cols].add(element[1])
    if not clamped:
        return stiffness, mass
    root = DOFS_PER_NODE
    return stiffness[root:, root:], mass[root:, root:]


def frame_matrices(xi: Float[Array, " sections"], beam: FrameBeam, clamped: bool = True):
    """Stiffness and consistent mass matrices of the 3-D frame beam, SI units.

    Axial (u) and torsion (theta_x) use linear elements, bending the cubic Hermite element
    of `csid_jax.assemble` in each plane: (v, theta_z) of the a1-a2 plane are its
    (w, dw/dx), (w, theta_y) of the a1-a3 plane its (w, -dw/dx). Consistent mass; no
    rotary inertia in bending (Euler-Bernoulli), rho I_p in torsion. Section i's
    properties are the reference ones times xi_i.

    **Returns:** `(stiffness, mass)`, each `(6 n_elements, 6 n_elements)` with `clamped`
    (node 0's six DOFs removed), else `(6 n_elements + 6, ...)`; DOF `6 n + c` is
    component c of node n, components (u, v, w, theta_x, theta_y, theta_z).
    """
    beam = beam.checked()
    return _assemble(_check_areas(xi, beam), beam, clamped)


class FrameModes(eqx.Module):
    """Cantilever modes of the frame beam, one set per uncoupled family.

    For each family f in `FAMILIES` (`axial`, `torsion`, `bending_y`, `bending_z`):

    - `omega_f`: natural frequencies, rad/s, `(n_f,)`, ascending.
    - `shapes_f`: mass-normalised mode shapes (phi^T M phi = I with `frame_matrices`'
        unclamped mass), `(n_elements + 1, 6, n_f)`: node, component
        (u, v, w, theta_x, theta_y, theta_z), mode; the root node is zero, and so is every
        component outside the family. The family's tip component (u, theta_x, w, v) is
        positive.

    `family(name)` gives `(omega, shapes)` of one family by name.
    """

    omega_axial: Float[Array, " n_axial"]
    shapes_axial: Float[Array, "nodes 6 n_axial"]
    omega_torsion: Float[Array, " n_torsion"]
    shapes_torsion: Float[Array, "nodes 6 n_torsion"]
    omega_bending_y: Float[Array, " n_bending_y"]
    shapes_bending_y: Float[Array, "nodes 6 n_bending_y"]
    omega_bending_z: Float[Array, " n_bending_z"]
    shapes_bending_z: Float[Array, "nodes 6 n_bending_z"]

    def family(self, name: str) -> tuple[Float[Array, " n"], Float[Array, "nodes 6 n"]]:
        if name not in FAMILIES:
            raise ValueError(f"family must be one of {FAMILIES}, got {name!r}.")
        return getattr(self, f"omega_{name}"), getattr(self, f"shapes_{name}")


def _generalized_modes(stiffness, mass, n_modes: int):
    """Lowest `n_modes` of K phi = lambda M phi by Cholesky reduction on K (see
    `csid_jax.beam_modes`): `eigh` of the flexibility C^-1 M C^-T keeps the low modes
    accurate relative to themselves. Returns `(omega, shapes)`, shapes mass-normalised."""
    chol = jnp.linalg.cholesky(stiffness)
    half = jsl.solve_triangular(chol, mass, lower=True)
    flexibility = jsl.solve_triangular(chol, half.T, lower=True)
    flexibility = 0.5 * (flexibility + flexibility.T)
    compliance, vectors = jnp.linalg.eigh(flexibility)
    compliance, vectors = compliance[::-1][:n_modes], vectors[:, ::-1][:, :n_modes]
    shapes = jsl.solve_triangular(chol.T, vectors, lower=False) / jnp.sqrt(compliance)
    return 1.0 / jnp.sqrt(compliance), shapes


def frame_modes(
    xi: Float[Array, " sections"],
    beam: FrameBeam,
    n_axial: int = 1,
    n_torsion: int = 1,
    n_bending_y: int = 3,
    n_bending_z: int = 3,
) -> FrameModes:
    """Natural frequencies and mass-normalised mode shapes of the clamped frame beam.

    The straight beam's four families (axial, torsion, bending in a1-a3, bending in a1-a2)
    are exactly uncoupled, so each family's DOFs are extracted from `frame_matrices` and
    its eigenproblem solved alone: the two bending planes of a symmetric section share
    their frequencies, and `eigh`'s derivative is undefined at a repeated eigenvalue.
    Differentiable (`grad`, `jacfwd`) in `xi` and the fields of `beam`; the counts are
    static under `jit`.

    **Arguments:**

    - `xi`: section area ratios A_i / A0, shape `(n_sections,)`, root first.
    - `beam`: a `FrameBeam`.
    - `n_axial`, `n_torsion`: modes of each, at most `n_elements`; `n_bending_y`,
        `n_bending_z`: at most `2 n_elements`. Zero gives empty arrays.

    **Returns:** a `FrameModes`.
    """
    beam = beam.checked()
    xi = _check_areas(xi, beam)
    n_el = beam.n_elements
    counts = dict(zip(FAMILIES, (n_axial, n_torsion, n_bending_y, n_bending_z)))
    for family, count in counts.items():
        free = n_el * len(_FAMILY_COMPONENTS[family])
        count = _check_count(f"n_{family}", count, 0)
        if count > free:
            raise ValueError(
                f"n_{family} = {count} exceeds the {free} free DOFs of the {family} family "
                f"({beam.n_elements} elements)."
            )
        counts[family] = count
    return _solve(xi, beam, tuple(counts[f] for f in FAMILIES))


@eqx.filter_jit
def _solve(xi, beam: FrameBeam, counts: tuple[int, ...]) -> FrameModes:
    """`frame_modes` of checked inputs; `counts` per family in `FAMILIES` order (static)."""
    n_el = beam.n_elements
    stiffness, mass = _assemble(xi, beam, clamped=True)
    fields = {}
    for family, count in zip(FAMILIES, counts):  # four fixed families, unrolled at trace time
        comps = np.array(_FAMILY_COMPONENTS[family])
        if count == 0:
            omega, full = jnp.zeros((0,)), jnp.zeros((n_el + 1, DOFS_PER_NODE, 0))
        else:
            # The family's free DOFs, node-major: component c of node n is clamped row 6 (n-1) + c.
            index = (DOFS_PER_NODE * np.arange(n_el)[:, None] + comps[None, :]).reshape(-1)
            rows, cols = index[:, None], index[None, :]
            omega, shapes = _generalized_modes(stiffness[rows, cols], mass[rows, cols], count)
            shapes = shapes.reshape(n_el, len(comps), count)
            tip = shapes[-1, 0]
            shapes = shapes * jnp.where(tip < 0, -1.0, 1.0)
            full = jnp.zeros((n_el + 1, DOFS_PER_NODE, count)).at[1:, comps, :].set(shapes)
        fields[f"omega_{family}"], fields[f"shapes_{family}"] = omega, full
    return FrameModes(**fields)
