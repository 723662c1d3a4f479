"""Unit quaternions (Euler parameters) and rotation matrices for the 3-D model.

A quaternion is `(4,)`, scalar first: q = (cos(a/2), sin(a/2) k) rotates by the angle a
about the unit axis k. `q_AB` maps B-components to A-components: v_A = C(q_AB) v_B, and
q_AC = q_AB * q_BC.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float


def quat_multiply(p: Float[Array, " 4"], q: Float[Array, " 4"]) -> Float[Array, " 4"]:
    """The Hamilton product p * q."""
    p0, pv = p[0], p[1:]
    q0, qv = q[0], q[1:]
    return jnp.concatenate([(p0 * q0 - pv @ qv)[None], p0 * qv + q0 * pv + jnp.cross(pv, qv)])


def quat_conjugate(q: Float[Array, " 4"]) -> Float[Array, " 4"]:
    """q^-1 of a unit quaternion."""
    return q * jnp.array([1.0, -1.0, -1.0, -1.0])


def rotation_matrix(q: Float[Array, " 4"]) -> Float[Array, "3 3"]:
    """C(q) `(3, 3)` of the *normalised* q, so a drifting norm never scales a vector."""
    q = q / jnp.sqrt(q @ q)
    w, x, y, z = q
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)]),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)]),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]),
        ]
    )


def quat_from_axis_angle(axis: Float[Array, " 3"], angle: Float[Array, ""]) -> Float[Array, " 4"]:
    """The rotation by `angle` (rad) about the unit `axis`."""
    return jnp.concatenate([jnp.cos(0.5 * angle)[None], jnp.sin(0.5 * angle) * axis])


def quat_from_euler321(roll, pitch, yaw) -> Float[Array, " 4"]:
    """q_EB of the 3-2-1 sequence: yaw about a3, then pitch about the new a2, then roll
    about the new a1 (rad). Planar attitude Theta is yaw with roll = pitch = 0."""
    e3, e2, e1 = jnp.eye(3)[2], jnp.eye(3)[1], jnp.eye(3)[0]
    return quat_multiply(
        quat_multiply(quat_from_axis_angle(e3, yaw), quat_from_axis_angle(e2, pitch)),
        quat_from_axis_angle(e1, roll),
    )


def euler321(q: Float[Array, " 4"]) -> Float[Array, " 3"]:
    """(roll, pitch, yaw), rad, of q_EB: the inverse of `quat_from_euler321` (pitch in
    [-pi/2, pi/2])."""
    c = rotation_matrix(q)
    yaw = jnp.arctan2(c[1, 0], c[0, 0])
    pitch = -jnp.arcsin(jnp.clip(c[2, 0], -1.0, 1.0))
    roll = jnp.arctan2(c[2, 1], c[2, 2])
    return jnp.stack([roll, pitch, yaw])


def rotation_vector(q: Float[Array, " 4"]) -> Float[Array, " 3"]:
    """phi = a k `(3,)`, rad, with |a| <= pi: the rotation of q as angle times axis
    (the logarithm map). Exact for any angle, so a rotation about one axis by a gives
    exactly a there; differentiable at the identity (phi ~ 2 q_v there)."""
    q = q / jnp.sqrt(q @ q)
    q = q * jnp.where(q[0] < 0, -1.0, 1.0)  # q and -q are one rotation; take |a| <= pi
    s2 = q[1:] @ q[1:]
    small = s2 < 1e-16
    s = jnp.sqrt(jnp.where(small, 1.0, s2))
    # 2 atan2(s, w) / s, its series 2/w (1 - s^2 / (3 w^2)) near the identity.
    factor = jnp.where(small, 2.0 / q[0] * (1 - s2 / (3 * q[0] ** 2)), 2 * jnp.arctan2(s, q[0]) / s)
    return factor * q[1:]


def skew(v: Float[Array, "... 3"]) -> Float[Array, "... 3 3"]:
    """[v x], the matrix with [v x] w = v x w."""
    zero = jnp.zeros_like(v[..., 0])
    return jnp.stack(
        [
            jnp.stack([zero, -v[..., 2], v[..., 1]], -1),
            jnp.stack([v[..., 2], zero, -v[..., 0]], -1),
            jnp.stack([-v[..., 1], v[..., 0], zero], -1),
        ],
        -2,
    )


def quat_from_matrix(c: Float[Array, "3 3"]) -> Float[Array, " 4"]:
    """The unit quaternion of a rotation matrix, any angle (Shepperd's method: of the four
    formulas the one with the largest pivot, so none divides by a small number)."""
    trace = jnp.trace(c)
    diag = jnp.diagonal(c)
    best = jnp.argmax(jnp.stack([trace, diag[0], diag[1], diag[2]]))
    w = 0.5 * jnp.sqrt(jnp.maximum(1.0 + trace, 1e-30))
    candidates = [
        jnp.stack(
            [
                w,
                (c[2, 1] - c[1, 2]) / (4 * w),
                (c[0, 2] - c[2, 0]) / (4 * w),
                (c[1, 0] - c[0, 1]) / (4 * w),
            ]
        )
    ]
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        v = 0.5 * jnp.sqrt(jnp.maximum(1.0 + 2 * c[i, i] - trace, 1e-30))
        q = jnp.zeros(4).at[1 + i].set(v)
        q = q.at[0].set((c[k, j] - c[j, k]) / (4 * v))
        q = q.at[1 + j].set((c[j, i] + c[i, j]) / (4 * v))
        q = q.at[1 + k].set((c[k, i] + c[i, k]) / (4 * v))
        candidates.append(q)
    q = jnp.stack(candidates)[best]
    return q * jnp.where(q[0] < 0, -1.0, 1.0)
