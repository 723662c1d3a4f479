"""Finite element model of the appendage: Hermite beam elements, modes, and quadrature data."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import jax.scipy.linalg as jsl
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .._scenario._scenario import Scenario

# Gauss-Legendre rule with 3 points on [0, 1]: exact for the quartic (dw/dx)^2 on one element.
_SUB_NODES, _SUB_WEIGHTS = np.polynomial.legendre.leggauss(3)
_SUB_NODES = 0.5 * (_SUB_NODES + 1.0)
_SUB_WEIGHTS = 0.5 * _SUB_WEIGHTS


def _hermite(s: np.ndarray, h: float | Array):
    """Cubic Hermite shape functions and their x-derivatives at local coordinates s in [0, 1].

    Returns `(N, dN)`, each shape `s.shape + (4,)`, for element DOFs (w_a, w'_a, w_b, w'_b).
    """
    s = np.asarray(s, dtype=np.float64)
    n = np.stack(
        [1 - 3 * s**2 + 2 * s**3, s - 2 * s**2 + s**3, 3 * s**2 - 2 * s**3, -(s**2) + s**3], -1
    )
    dn = np.stack(
        [-6 * s + 6 * s**2, 1 - 4 * s + 3 * s**2, 6 * s - 6 * s**2, -2 * s + 3 * s**2], -1
    )
    scale_n = jnp.stack([1.0, h, 1.0, h])  # slope DOFs carry a length
    scale_dn = jnp.stack([1.0 / h, 1.0, 1.0 / h, 1.0])
    return n * jnp.broadcast_to(scale_n, n.shape), dn * jnp.broadcast_to(scale_dn, dn.shape)


def _element_matrices(h):
    """Unit-property element stiffness (times EI) and consistent mass (times rho A), (4, 4)."""
    k = (
        jnp.array(
            [
                [12.0, 6 * h, -12.0, 6 * h],
                [6 * h, 4 * h**2, -6 * h, 2 * h**2],
                [-12.0, -6 * h, 12.0, -6 * h],
                [6 * h, 2 * h**2, -6 * h, 4 * h**2],
            ]
        )
        / h**3
    )
    m = jnp.array(
        [
            [156.0, 22 * h, 54.0, -13 * h],
            [22 * h, 4 * h**2, 13 * h, -3 * h**2],
            [54.0, 13 * h, 156.0, -22 * h],
            [-13 * h, -3 * h**2, -22 * h, 4 * h**2],
        ]
    ) * (h / 420.0)
    return k, m


def _element_dofs(n_elements: int) -> np.ndarray:
    return 2 * np.arange(n_elements)[:, None] + np.arange(4)[None, :]


def assemble(
    xi: Float[Array, " sections"], scenario: Scenario, clamped: bool = True, flexural_rigidity=None
):
    """Stiffness and consistent mass matrices of the beam, N/m and kg.

    DOFs are (w, dw/dx) at each node; with `clamped` (default) the root node's two DOFs
    are removed, giving `(2 n_elements, 2 n_elements)`, else `(2 n_elements + 2, ...)`.
    Section i has rho A = rho A0 xi_i and EI = E I0 xi_i (`flexural_rigidity`, N m^2,
    replaces E I0: the 3-D model's other bending plane).
    """
    rigidity = scenario.flexural_rigidity_ref if flexural_rigidity is None else flexural_rigidity
    n_el = scenario.n_elements
    h = scenario.beam_length / n_el
    section = np.arange(n_el) // scenario.elements_per_section
    ke, me = _element_matrices(h)
    xi_el = xi[section]
    k_all = (rigidity * xi_el)[:, None, None] * ke[None]
    m_all = (scenario.mass_per_length_ref * xi_el)[:, None, None] * me[None]
    dofs = _element_dofs(n_el)
    size = 2 * (n_el + 1)
    rows, cols = dofs[:, :, None], dofs[:, None, :]
    stiffness = jnp.zeros((size, size)).at[rows, cols].add(k_all)
    mass = jnp.zeros((size, size)).at[rows, cols].add(m_all)
    if not clamped:
        return stiffness, mass
    return stiffness[2:, 2:], mass[2:, 2:]


def _check_areas(xi, beam) -> Float[Array, " sections"]:
    """`xi` as float64 of shape `(beam.n_sections,)` (`beam`: a Scenario or a FrameBeam),
    every ratio finite and positive: concrete values raise `ValueError` at once, traced ones
    (under `jit`) at run time."""
    xi = jnp.asarray(xi, dtype=jnp.float64)
    if xi.shape != (beam.n_sections,):
        raise ValueError(f"xi must have shape ({beam.n_sections},), got {xi.shape}.")
    if isinstance(xi, jax.core.Tracer):
        bad = ~jnp.all(jnp.isfinite(xi) & (xi > 0))
        return eqx.error_if(xi, bad, "xi: every area ratio must be finite and positive.")
    concrete = np.asarray(xi)
    if not np.all(np.isfinite(concrete) & (concrete > 0)):
        raise ValueError(
            f"xi: every area ratio A_i / A0 must be finite and positive, got {concrete}."
        )
    return xi


def beam_modes(xi: Float[Array, " sections"], scenario: Scenario):
    """Natural frequencies and mass-normalised mode shapes of the clamped beam.

    Solves K phi = lambda M phi by Cholesky reduction on the stiffness, K = C C^T:
    the flexibility eigenproblem (C^-1 M C^-T) v = (1 / lambda) v is solved by `eigh`,
    whose lowest modes are then its *largest* eigenvalues. `eigh` is accurate relative
    to the largest eigenvalue, so this keeps the fundamental frequency to ~1e-15
    relative, where reducing on M would lose ~7 digits to the mesh's highest mode.
    Differentiable in `xi` and in the material fields of `scenario`.

    **Arguments:**

    - `xi`: section area ratios A_i / A0, shape `(n_sections,)`, root first.
    - `scenario`: a [`csid_jax.Scenario`][].

    **Returns:** `(omega, shapes)`: `omega` in rad/s, shape `(n_modes,)`, ascending;
    `shapes`, shape `(2 n_elements, n_modes)`, nodal (w, dw/dx) of nodes 1..n_elements,
    with phi^T M phi = I and positive tip deflection.
    """
    scenario = scenario.checked()  # a field set by eqx.tree_at is checked here
    return _modes(_check_areas(xi, scenario), scenario)


def _modes(xi, scenario: Scenario, n_modes=None, flexural_rigidity=None):
    """`beam_modes` of areas and a scenario already checked (`n_modes` and
    `flexural_rigidity` override the scenario's, as in `beam_model`)."""
    stiffness, mass = assemble(xi, scenario, flexural_rigidity=flexural_rigidity)
    chol = jnp.linalg.cholesky(stiffness)
    half = jsl.solve_triangular(chol, mass, lower=True)
    flexibility = jsl.solve_triangular(chol, half.T, lower=True)
    flexibility = 0.5 * (flexibility + flexibility.T)
    compliance, vectors = jnp.linalg.eigh(flexibility)
    nu = scenario.n_modes if n_modes is None else n_modes
    compliance, vectors = compliance[::-1][:nu], vectors[:, ::-1][:, :nu]
    shapes = jsl.solve_triangular(chol.T, vectors, lower=False) / jnp.sqrt(compliance)[None]
    shapes = shapes * jnp.sign(shapes[-2])[None]  # tip deflection of each mode positive
    return 1.0 / jnp.sqrt(compliance), shapes


class BeamModel(eqx.Module):
    """The modal beam as the dynamics sees it: mass points with mode shapes along the beam.

    The beam's mass is lumped at `n_points = n_elements * quadrature_points` Gauss points,
    which integrates the consistent mass exactly, so the modes stay mass-orthonormal.

    - `omega`: natural frequencies, rad/s, `(modes,)`.
    - `point_mass`: kg, `(points,)`. `point_x`: undeformed distance from the root, m.
    - `point_shape`: Psi_j(x_k), kg^(-1/2) (mass-normalised), `(points, modes)`.
    - `point_stiffening`: G(x_k) = int_0^x_k Psi'^T Psi' dx, 1/(m kg), `(points, modes, modes)`,
        so that the foreshortening is s(x_k) = 1/2 eta^T G(x_k) eta.
    - `tip_shape`, `tip_slope`: Psi(L), Psi'(L), `(modes,)`. `tip_stiffening`: G(L).
    - `mass`: beam mass M_B, kg.
    - `nodal_shapes`: the modes' nodal (w, w') `(2 (elements + 1), modes)`, root first
      (the clamped root's zeros included); `element_stiffening`: G over each whole
      element `(elements, modes, modes)` (None without geometric stiffening). They give
      any point of the beam ([`csid_jax.beam_point`][]).
    """

    omega: Float[Array, " modes"]
    point_mass: Float[Array, " points"]
    point_x: Float[Array, " points"]
    point_shape: Float[Array, "points modes"]
    point_stiffening: Float[Array, "points modes modes"]
    tip_shape: Float[Array, " modes"]
    tip_slope: Float[Array, " modes"]
    tip_stiffening: Float[Array, "modes modes"]
    mass: Float[Array, ""]
    nodal_shapes: Float[Array, "dofs modes"] | None = None
    element_stiffening: Float[Array, "elements modes modes"] | None = None


def beam_model(
    xi: Float[Array, " sections"],
    scenario: Scenario,
    *,
    n_modes: int | None = None,
    flexural_rigidity=None,
) -> BeamModel:
    """Build the [`csid_jax.BeamModel`][] of design `xi` (FEA, then quadrature data).

    `n_modes` (default `scenario.n_modes`) and `flexural_rigidity` (N m^2, default
    `scenario.flexural_rigidity_ref`) select another bending family of the same beam:
    the 3-D model's bending out of the orbit plane."""
    scenario = scenario.checked()
    xi = _check_areas(xi, scenario)
    nu = scenario.n_modes if n_modes is None else n_modes
    omega, shapes = _modes(xi, scenario, nu, flexural_rigidity)
    n_el = scenario.n_elements
    h = scenario.beam_length / n_el
    full = jnp.concatenate([jnp.zeros((2, nu)), shapes])  # clamped root DOFs
    phi_el = full[_element_dofs(n_el)]  # (elements, 4, modes)

    gauss, weights = np.polynomial.legendre.leggauss(scenario.quadrature_points)
    gauss, weights = 0.5 * (gauss + 1.0), 0.5 * weights
    n_gauss, _ = _hermite(gauss, h)
    point_shape = jnp.einsum("gd,edm->egm", n_gauss, phi_el).reshape(-1, nu)
    section = np.arange(n_el) // scenario.elements_per_section
    rho_a = scenario.mass_per_length_ref * xi[section]
    point_mass = (rho_a[:, None] * h * weights[None, :]).reshape(-1)
    x_start = h * jnp.arange(n_el, dtype=jnp.result_type(h))
    point_x = (x_start[:, None] + h * gauss[None, :]).reshape(-1)

    if scenario.geometric_stiffening:
        # int_0^{s h} Psi'Psi'^T dx on each element for s = gauss points and s = 1.
        ends = np.concatenate([gauss, [1.0]])
        sub = ends[:, None] * _SUB_NODES[None, :]  # (ends, 3)
        _, dn_sub = _hermite(sub, h)
        slope = jnp.einsum("asd,edm->easm", dn_sub, phi_el)  # (elements, ends, 3, modes)
        w_sub = h * ends[:, None] * _SUB_WEIGHTS[None, :]
        partial = jnp.einsum("as,easm,easn->eamn", w_sub, slope, slope)
        whole = partial[:, -1]
        start = jnp.cumsum(whole, axis=0) - whole  # G at each element's root end
        point_stiffening = (start[:, None] + partial[:, :-1]).reshape(-1, nu, nu)
        tip_stiffening = jnp.sum(whole, axis=0)
    else:
        point_stiffening = jnp.zeros((n_el * scenario.quadrature_points, nu, nu))
        tip_stiffening = jnp.zeros((nu, nu))
        whole = None

    return BeamModel(
        omega=omega,
        point_mass=point_mass,
        point_x=point_x,
        point_shape=point_shape,
        point_stiffening=point_stiffening,
        tip_shape=full[-2],
        tip_slope=full[-1],
        tip_stiffening=tip_stiffening,
        mass=jnp.sum(point_mass),
        nodal_shapes=full,
        element_stiffening=whole,
    )


class BeamPoint(eqx.Module):
    """One point of the modal beam, `x` m from the root: `shape` Psi(x) and `slope`
    Psi'(x) `(modes,)`, `stiffening` G(x) = int_0^x Psi'^T Psi' dx `(modes, modes)` (the
    foreshortening s(x) = 1/2 eta^T G(x) eta)."""

    x: Float[Array, ""]
    shape: Float[Array, " modes"]
    slope: Float[Array, " modes"]
    stiffening: Float[Array, "modes modes"]


def beam_point(beam: BeamModel, x: Float[ArrayLike, ""], beam_length) -> BeamPoint:
    """The [`csid_jax.BeamPoint`][] of `beam` at `x` in [0, `beam_length`] m: the cubic
    Hermite interpolation of its nodal mode shapes, as the finite elements define them,
    so Psi, Psi' and G are continuous in x across element boundaries and differentiable
    in x (and in the design). At `x = beam_length` it is the tip's Psi(L), Psi'(L) and
    G(L) exactly."""
    n_el = (beam.nodal_shapes.shape[0] - 2) // 2
    h = beam_length / n_el
    x = jnp.asarray(x, dtype=jnp.float64)
    element = jnp.clip(jnp.floor(x / h), 0, n_el - 1)
    s = x / h - element  # in [0, 1] on the element, 1 at the tip
    phi = jax.lax.dynamic_slice_in_dim(beam.nodal_shapes, 2 * element.astype(int), 4)
    n, dn = _hermite_traced(s, h)
    if beam.element_stiffening is None:
        stiffening = jnp.zeros(2 * phi.shape[-1:])
    else:
        before = jnp.arange(n_el) < element
        start = jnp.sum(jnp.where(before[:, None, None], beam.element_stiffening, 0.0), axis=0)
        _, dn_sub = _hermite_traced(s * _SUB_NODES, h)
        slopes = dn_sub @ phi  # (3, modes)
        stiffening = start + s * h * jnp.einsum("k,km,kn->mn", _SUB_WEIGHTS, slopes, slopes)
        # At the tip, the value of G(L) itself (summed in the other order it differs by
        # rounding) with this point's derivatives, in x and in the design: g -
        # stop_gradient(g) is exactly 0 and carries g's derivative.
        drift = stiffening - jax.lax.stop_gradient(stiffening)
        tip = jax.lax.stop_gradient(beam.tip_stiffening) + drift
        stiffening = jnp.where(x >= beam_length, tip, stiffening)
    return BeamPoint(x=x, shape=n @ phi, slope=dn @ phi, stiffening=stiffening)


def _hermite_traced(s, h):
    """`_hermite` of traced local coordinates s (any shape)."""
    n = jnp.stack(
        [
            1 - 3 * s**2 + 2 * s**3,
            (s - 2 * s**2 + s**3) * h,
            3 * s**2 - 2 * s**3,
            (-(s**2) + s**3) * h,
        ],
        -1,
    )
    dn = jnp.stack(
        [(-6 * s + 6 * s**2) / h, 1 - 4 * s + 3 * s**2, (6 * s - 6 * s**2) / h, -2 * s + 3 * s**2],
        -1,
    )
    return n, dn


def beam_mass(xi: Float[ArrayLike, " sections"], scenario: Scenario) -> Float[Array, ""]:
    """M_B = rho A0 L sum(xi) / n_sections, kg (a scenario with `section_masses`, such as
    several appendages', sums its own per-area masses). The areas must be finite and
    positive and the scenario's fields valid (checked here, as in every helper)."""
    scenario = scenario.checked()
    xi = _check_areas(xi, scenario.design)
    if hasattr(scenario, "section_masses"):
        return scenario.section_masses() @ xi
    return scenario.mass_per_length_ref * scenario.beam_length * jnp.sum(xi) / scenario.n_sections
