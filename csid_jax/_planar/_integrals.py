"""Modal integrals: the beam's mass-weighted moments, computed once per design.

Kane's mass matrix, the velocity-dependent forces and the tidal forces of the beam are
sums over its mass points p of polynomials in the modal coordinates eta (geometric
stiffening makes them quartic). With a_p = r_h + x_p the point's undeformed distance from
the hub centre, psi_p = Psi(x_p) its mode shapes and G_p = G(x_p) its stiffening matrix,
every such sum is a contraction of eta with one of the moments below, so the vector field
never loops over points.
"""

from __future__ import annotations

import equinox as eqx
import jax.numpy as jnp
from jaxtyping import Array, Float

from .._structure._fea import BeamModel


class IntegralLayout(eqx.Module):
    """Which moment each row of [`ModalIntegrals`][csid_jax.ModalIntegrals]' stacked
    matrices holds, for `n_modes` modes nu; written once, for the matrices' builder
    (`modal_integrals`) and their reader (`FlexibleSpacecraft.mass_matrix_and_forces`).

    - `linear` `(2 + 3 nu, nu)`, contracted with a vector of the modes: `psi`, `a_psi`
        (one row each), `g`, `a_g`, `psi_psi` (nu rows each).
    - `quadratic` `(3 + 2 nu + 2 nu^2, nu^2)`, contracted with vec(a b^T): `g`, `a_g`,
        `psi_psi` (one row each, the matrix flattened), `psi_g` (psi_g[j, (k, l)]) and
        `psi_g_kjl` (psi_g[k, (j, l)]) (nu rows each), `g_g` (g_g[(i, j), (k, l)]) and
        `g_g_ikjl` (g_g[(i, k), (j, l)]) (nu^2 rows each).
    """

    n_modes: int = eqx.field(static=True)

    @property
    def linear_blocks(self) -> tuple[tuple[str, int | None], ...]:
        """`(name, rows)` of `linear` in order; rows None: one row, indexed by an int."""
        nu = self.n_modes
        return (("psi", None), ("a_psi", None), ("g", nu), ("a_g", nu), ("psi_psi", nu))

    @property
    def quadratic_blocks(self) -> tuple[tuple[str, int | None], ...]:
        """`(name, rows)` of `quadratic` in order; rows None: one row, indexed by an int."""
        nu = self.n_modes
        return (
            ("g", None),
            ("a_g", None),
            ("psi_psi", None),
            ("psi_g", nu),
            ("psi_g_kjl", nu),
            ("g_g", nu * nu),
            ("g_g_ikjl", nu * nu),
        )

    @property
    def linear_rows(self) -> dict[str, int | slice]:
        """Name -> its row of `linear` (an int) or rows (a slice)."""
        return _rows(self.linear_blocks)

    @property
    def quadratic_rows(self) -> dict[str, int | slice]:
        """Name -> its row of `quadratic` (an int) or rows (a slice)."""
        return _rows(self.quadratic_blocks)

    def stack_linear(self, parts: dict) -> Float[Array, "rows modes"]:
        """`linear` from `parts`, name -> its moment (each flattened to its rows)."""
        return _stack(self.linear_blocks, parts, self.n_modes)

    def stack_quadratic(self, parts: dict) -> Float[Array, "rows modes2"]:
        """`quadratic` from `parts`, name -> its moment (each flattened to its rows)."""
        return _stack(self.quadratic_blocks, parts, self.n_modes**2)


def _rows(blocks) -> dict[str, int | slice]:
    rows, start = {}, 0
    for name, count in blocks:
        rows[name] = start if count is None else slice(start, start + count)
        start += 1 if count is None else count
    return rows


def _stack(blocks, parts: dict, width: int):
    names = [name for name, _ in blocks]
    if sorted(parts) != sorted(names):
        raise ValueError(f"IntegralLayout: the moments are {names}, got {sorted(parts)}.")
    return jnp.concatenate([parts[name].reshape(count or 1, width) for name, count in blocks])


class ModalIntegrals(eqx.Module):
    """Moments sum_p m_p (...) of the beam's mass points (m_p in kg, a_p in m, psi_p in
    kg^(-1/2), G_p in 1/(m kg)).

    - `mass` = sum m; `first`, `second`, `third` = sum m a^k, k = 1, 2, 3.
    - `psi`, `a_psi`, `a2_psi` = sum m a^k psi, `(modes,)`.
    - `psi_psi` = sum m psi psi^T (the identity for mass-normalised modes), `(modes, modes)`.
    - `g`, `a_g` = sum m G, sum m a G, `(modes, modes)`.
    - `psi_g[j, k, l]` = sum m psi_j G_kl, `(modes, modes, modes)`.
    - `g_g[i, j, k, l]` = sum m G_ij G_kl, `(modes,) * 4`.

    The vector field contracts them in two matrix products, `linear` with vectors of the
    modes and `quadratic` with vec(a b^T); `layout` (an [`IntegralLayout`][csid_jax.IntegralLayout])
    says which moment each of their rows holds.
    """

    mass: Float[Array, ""]
    first: Float[Array, ""]
    second: Float[Array, ""]
    third: Float[Array, ""]
    psi: Float[Array, " modes"]
    a_psi: Float[Array, " modes"]
    a2_psi: Float[Array, " modes"]
    psi_psi: Float[Array, "modes modes"]
    g: Float[Array, "modes modes"]
    a_g: Float[Array, "modes modes"]
    psi_g: Float[Array, "modes modes modes"]
    g_g: Float[Array, "modes modes modes modes"]
    linear: Float[Array, "linear_rows modes"]
    quadratic: Float[Array, "quadratic_rows modes2"]
    layout: IntegralLayout


def modal_integrals(beam: BeamModel, hub_radius: Float[Array, ""]) -> ModalIntegrals:
    """The [`csid_jax.ModalIntegrals`][] of `beam` with its root `hub_radius` (m) from A*."""
    m, psi, g = beam.point_mass, beam.point_shape, beam.point_stiffening
    a = hub_radius + beam.point_x
    psi_m = (m @ psi)[None]
    a_psi = ((m * a) @ psi)[None]
    g_sum = jnp.einsum("p,pij->ij", m, g)
    a_g = jnp.einsum("p,pij->ij", m * a, g)
    psi_psi = jnp.einsum("p,pi,pj->ij", m, psi, psi)
    psi_g = jnp.einsum("p,pj,pkl->jkl", m, psi, g)
    g_g = jnp.einsum("p,pij,pkl->ijkl", m, g, g)
    layout = IntegralLayout(psi.shape[1])
    linear = layout.stack_linear(
        {"psi": psi_m, "a_psi": a_psi, "g": g_sum, "a_g": a_g, "psi_psi": psi_psi}
    )
    quadratic = layout.stack_quadratic(
        {
            "g": g_sum,
            "a_g": a_g,
            "psi_psi": psi_psi,
            "psi_g": psi_g,
            "psi_g_kjl": psi_g.transpose(1, 0, 2),
            "g_g": g_g,
            "g_g_ikjl": g_g.transpose(0, 2, 1, 3),
        }
    )
    return ModalIntegrals(
        mass=jnp.sum(m),
        first=m @ a,
        second=m @ a**2,
        third=m @ a**3,
        psi=psi_m[0],
        a_psi=a_psi[0],
        a2_psi=(m * a**2) @ psi,
        psi_psi=psi_psi,
        g=g_sum,
        a_g=a_g,
        psi_g=psi_g,
        g_g=g_g,
        linear=linear,
        quadratic=quadratic,
        layout=layout,
    )
