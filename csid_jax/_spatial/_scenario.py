"""The 3-D model's scenario: every planar field, plus the hub's other inertias, the
out-of-plane bending family, the initial attitude and rates, and the slew axis."""

from __future__ import annotations

import inspect

import equinox as eqx
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._scenario._scenario import _FLOATS, _STATICS, Scenario, _check_field, _is_concrete

# The 3-D model's own floats: name -> (default, rule), as Scenario's `_FLOATS`.
_SPATIAL_FLOATS: dict[str, tuple[object, str]] = {
    "hub_inertia_1": (130.0, "positive"),
    "hub_inertia_2": (130.0, "positive"),
    "bending_inertia_ratio": (1.0, "positive"),
    "roll0": (0.0, "finite"),
    "pitch0": (0.0, "finite"),
    "roll_rate0": (0.0, "finite"),
    "pitch_rate0": (0.0, "finite"),
    "slew_axis": ((0.0, 0.0, 1.0), "axis"),
    "eta0_out": (None, "modes_out"),
    "eta_rate0_out": (None, "modes_out"),
    "poisson_ratio": (0.33, "poisson"),
}
_SPATIAL_STATICS: dict[str, tuple[object, object]] = {
    "n_modes_out": (3, 1),
    "n_modes_axial": (0, 0),
    "n_modes_torsion": (0, 0),
}


class SpatialScenario(Scenario):
    """A [`csid_jax.Scenario`][] of the paper's general 3-D system (its Sec. II): the hub
    turns and translates in 3-D, its attitude a unit quaternion, and the beam bends in
    and out of the orbit plane. Every planar field keeps its meaning; the planar model is
    the motion with roll = pitch = 0, no out-of-plane modes excited and a slew about a3.

    **The 3-D fields (SI units, rad):**

    - `hub_inertia_1`, `hub_inertia_2`: the hub's principal inertias about a1 (along the
        beam) and a2, kg m^2 (`hub_inertia` is J3 about a3). The paper gives J3 only;
        the default J1 = J2 = J3 = 130 (a hub of equal principal inertias, a3 still a
        major axis). J1 = J2 is what the planar model assumes (it has no gravity-gradient
        torque on the hub), and J2 = J3 keeps the paper's gains stable out of the plane:
        with J2 = 65 the tip-force loop diverges (docs/model.md).
    - `bending_inertia_ratio`: I_y0 / I0, the section's second moment for bending out of
        the orbit plane over the in-plane one (1: the symmetric truss-like section).
    - `n_modes_out` (static): out-of-plane bending modes kept (`n_modes` are in-plane).
    - `roll0`, `pitch0`: initial roll and pitch relative to the orbital frame, 3-2-1
        with yaw = `theta0`. `roll_rate0`, `pitch_rate0`: initial body rates about a1,
        a2 relative to the orbital frame, rad/s (`theta_rate0` about a3).
    - `slew_axis` `(3,)`: the body-fixed axis of the reference slew (normalised here);
        `slew_angle` about it, rad.
    - `eta0_out`, `eta_rate0_out` `(n_modes_out,)`: initial out-of-plane modal state.
    - `n_modes_axial`, `n_modes_torsion` (static, default 0): axial (stretching) and
        torsion modes kept, from the frame elements (`csid_jax.frame_modes`): axial
        stiffness E A0 xi, torsion constant 2 I0 xi with G = E / (2 (1 + nu)), polar
        inertia rho 2 I0 xi. With 0 (the default) the model is the bending-only one, bit
        for bit. Their modes lie far above the bending band and stiffen the solve (docs/
        model.md gives their frequencies, their effect on J and the step counts they cost).
        Their initial modal state is zero; eta holds them after the bending modes, axial
        first.
    - `poisson_ratio`: nu in (-1, 0.5], the shear modulus of the torsion modes (0.33).
    """

    hub_inertia_1: Float[Array, ""]
    hub_inertia_2: Float[Array, ""]
    bending_inertia_ratio: Float[Array, ""]
    roll0: Float[Array, ""]
    pitch0: Float[Array, ""]
    roll_rate0: Float[Array, ""]
    pitch_rate0: Float[Array, ""]
    slew_axis: Float[Array, " 3"]
    eta0_out: Float[Array, " modes_out"]
    eta_rate0_out: Float[Array, " modes_out"]
    poisson_ratio: Float[Array, ""]
    n_modes_out: int = eqx.field(static=True)
    n_modes_axial: int = eqx.field(static=True)
    n_modes_torsion: int = eqx.field(static=True)

    def __init__(self, **values):
        spatial = {
            k: values.pop(k) for k in list(values) if k in _SPATIAL_FLOATS or k in _SPATIAL_STATICS
        }
        for name, (default, minimum) in _SPATIAL_STATICS.items():
            count = spatial.get(name, default)
            if isinstance(count, np.integer):
                count = int(count)
            if not isinstance(count, int) or isinstance(count, bool) or count < minimum:
                raise ValueError(
                    f"SpatialScenario.{name} must be an int >= {minimum}, got {count!r}."
                )
            setattr(self, name, count)
        n_out = self.n_modes_out
        for name, (default, _) in _SPATIAL_FLOATS.items():
            value = spatial.get(name, default)
            setattr(self, name, np.zeros(n_out) if value is None else value)
        super().__init__(**values)  # checks every field, these included (`_checked_values`)
        for name in ("actuator_position", "sensor_position"):
            if getattr(self, name) is not None:
                raise ValueError(
                    f"{type(self).__name__}.{name}: the 3-D models keep the tip actuator and sensor; "
                    "placement along the beam is the planar model's (Scenario)."
                )
        if self.design_positions != "none":
            raise ValueError(
                f"{type(self).__name__}.design_positions = {self.design_positions!r}: the 3-D models keep "
                "the tip actuator and sensor; placement along the beam is the planar model's (Scenario)."
            )
        dofs = 2 * self.n_elements
        if self.n_modes_out > dofs:
            raise ValueError(
                f"SpatialScenario.n_modes_out={n_out} exceeds the {dofs} free degrees of freedom."
            )
        for name in ("n_modes_axial", "n_modes_torsion"):  # linear elements: one DOF per node
            if getattr(self, name) > self.n_elements:
                raise ValueError(
                    f"SpatialScenario.{name}={getattr(self, name)} exceeds the {self.n_elements} free degrees of "
                    "freedom of its family."
                )

    __init__.__signature__ = inspect.Signature(
        [inspect.Parameter("self", inspect.Parameter.POSITIONAL_OR_KEYWORD)]
        + [
            inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default)
            for name, (default, _) in {
                **_FLOATS,
                **_STATICS,
                **_SPATIAL_FLOATS,
                **_SPATIAL_STATICS,
            }.items()
        ]
    )

    def limit_shape(self, name: str) -> tuple[int, ...]:
        """`(3,)` for `torque_limit` (one per hub axis a1, a2, a3), `()` for `force_limit`
        (each tip-force component)."""
        return (3,) if name == "torque_limit" else ()

    def _checked_values(self) -> dict:
        values = super()._checked_values()
        for name, (_, rule) in _SPATIAL_FLOATS.items():
            if rule == "axis":
                axis = _check_field(name, getattr(self, name), (3,), "finite")
                # Only a zero vector has no direction: a tiny one (1e-300) is normalised
                # safely by `slew_unit_axis`, which divides by the largest component first.
                # XLA on a CPU flushes subnormal floats (below 2.2e-308) to zero, though.
                if _is_concrete(axis):
                    largest = float(np.max(np.abs(np.asarray(axis))))
                    if not largest > 0:
                        raise ValueError(
                            f"SpatialScenario.slew_axis must be a nonzero vector, got {axis}."
                        )
                    if largest < np.finfo(np.float64).tiny:
                        raise ValueError(
                            f"SpatialScenario.slew_axis = {axis} is too small to normalise: its largest component is "
                            "below the smallest normal float64 (2.2e-308), which XLA flushes to zero."
                        )
                else:
                    axis = eqx.error_if(
                        axis,
                        ~(jnp.max(jnp.abs(axis)) > 0),
                        "SpatialScenario.slew_axis must be nonzero.",
                    )
                values[name] = axis
            elif rule == "poisson":
                nu = _check_field(name, getattr(self, name), (), "finite")
                if _is_concrete(nu):
                    if not -1.0 < float(nu) <= 0.5:
                        raise ValueError(
                            f"SpatialScenario.poisson_ratio must be in (-1, 0.5], got {float(nu)}."
                        )
                else:
                    nu = eqx.error_if(
                        nu,
                        ~((nu > -1) & (nu <= 0.5)),
                        "SpatialScenario.poisson_ratio must be in (-1, 0.5].",
                    )
                values[name] = nu
            else:
                shape = (self.n_modes_out,) if rule == "modes_out" else ()
                values[name] = _check_field(
                    name, getattr(self, name), shape, "finite" if rule == "modes_out" else rule
                )
        values["hub_inertia_1"] = _check_triangle(
            values["hub_inertia_1"], values["hub_inertia_2"], values["hub_inertia"]
        )
        return values

    @classmethod
    def field_rules(cls) -> tuple[dict, dict]:
        """`(floats, statics)`: the planar fields' and the 3-D model's own."""
        return {**_FLOATS, **_SPATIAL_FLOATS}, {**_STATICS, **_SPATIAL_STATICS}

    @property
    def hub_inertias(self) -> Float[Array, " 3"]:
        """The hub's principal inertias (J1, J2, J3) about a1, a2, a3 through A*, kg m^2."""
        return jnp.stack([self.hub_inertia_1, self.hub_inertia_2, self.hub_inertia])

    @property
    def slew_unit_axis(self) -> Float[Array, " 3"]:
        """`slew_axis` normalised (scaled by its largest component first, so that a tiny
        axis such as (0, 0, 1e-300) does not underflow to zero)."""
        axis = self.slew_axis / jnp.max(jnp.abs(self.slew_axis))
        return axis / jnp.sqrt(axis @ axis)


def _check_triangle(j1, j2, j3):
    """`j1` checked against the triangle inequality of principal inertias: each of J1, J2,
    J3 (kg m^2) is at most the sum of the other two (J1 = int(y^2 + z^2) dm <= J2 + J3 =
    int(x^2 + y^2 + x^2 + z^2) dm, and cyclically), equality being a flat body. A hub
    that breaks it cannot exist (a typo such as 1300 for 130, say)."""
    if all(_is_concrete(j) for j in (j1, j2, j3)):
        # In numpy: the values are known even where a jit closes over the scenario, whose
        # jnp operations would give tracers.
        inertias = np.array([float(j) for j in (j1, j2, j3)])
        # Relative slack of a few ulps, so that a flat body's J1 = J2 + J3 given in decimals passes.
        if np.any(inertias - (np.sum(inertias) - inertias) * (1 + 1e-12) > 0):
            values = ", ".join(f"{n} = {float(j):g}" for n, j in zip(("J1", "J2", "J3"), inertias))
            raise ValueError(
                f"SpatialScenario: the hub's principal inertias {values} kg m^2 (hub_inertia_1, hub_inertia_2, "
                "hub_inertia) break the triangle inequality (each at most the sum of the other two): no body has "
                "them. Check for a typo."
            )
        return j1
    inertias = jnp.stack([j1, j2, j3])
    excess = inertias - (jnp.sum(inertias) - inertias) * (1 + 1e-12)
    message = (
        "SpatialScenario: hub_inertia_1, hub_inertia_2, hub_inertia break the triangle inequality."
    )
    return eqx.error_if(j1, jnp.any(excess > 0), message)
