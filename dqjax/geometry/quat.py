"""Unit quaternions ``q = (w, x, y, z)`` (Hamilton convention, ``i j = k``).

All functions take arrays with any leading batch axes (numpy broadcasting between
arguments), preserve the floating dtype and are safe under ``jit``, ``vmap`` and ``grad``.
Rotations act on points as ``p -> q p conj(q)``; angles are in radians.

``exp`` and ``log`` are the maps between pure quaternions ``[0, v]`` (stored as the 3-vector
``v``) and unit quaternions: ``exp(v) = (cos|v|, sin|v| v/|v|)``. A rotation by ``theta``
about the unit axis ``u`` is ``exp(theta/2 u)``.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..checks import float_array, last_axis
from . import algebra, series
from .algebra import qconj_c as conj_c
from .algebra import qmul_c as mul_c
from .components import Comps, stack, unstack

__all__ = [
    "mul",
    "conj",
    "inv",
    "normalize",
    "exp",
    "log",
    "from_axis_angle",
    "to_axis_angle",
    "from_matrix",
    "to_matrix",
    "rotate",
    "slerp",
    "angle",
    "from_xyzw",
    "to_xyzw",
    "identity",
    "canonicalize",
    "mul_c",
    "conj_c",
    "exp_c",
    "log_c",
    "log_parts_c",
    "canonicalize_c",
]

Quat = Float[Array, "*batch 4"]
Vec3 = Float[Array, "*batch 3"]


def _q(q: ArrayLike, func: str, name: str = "q") -> Array:
    return float_array(q, 4, name, func)


def identity(shape: tuple[int, ...] = (), dtype=None) -> Quat:
    """Identity quaternions of batch ``shape``: ``(1, 0, 0, 0)``."""
    dtype = dtype or jnp.result_type(float)
    return jnp.zeros((*shape, 4), dtype).at[..., 0].set(1)


def mul(p: Quat, q: Quat) -> Quat:
    """Hamilton product ``p q``. Shapes ``(..., 4)`` broadcast together."""
    p, q = _q(p, "quat.mul", "p"), _q(q, "quat.mul")
    return stack(mul_c(unstack(p), unstack(q)))


def conj(q: Quat) -> Quat:
    """Conjugate ``(w, -x, -y, -z)``; the inverse of a unit quaternion."""
    q = _q(q, "quat.conj")
    return q * jnp.array([1, -1, -1, -1], q.dtype)


def inv(q: Quat) -> Quat:
    """Inverse ``conj(q) / |q|^2`` (any non-zero quaternion)."""
    q = _q(q, "quat.inv")
    return conj(q) / jnp.sum(q * q, axis=-1, keepdims=True)


def normalize(q: Quat) -> Quat:
    """Project onto the unit sphere: ``q / |q|``."""
    q = _q(q, "quat.normalize")
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


def canonicalize(q: Quat) -> Quat:
    """Representative with ``w >= 0`` of the pair ``{q, -q}``."""
    q = _q(q, "quat.canonicalize")
    return jnp.where(q[..., :1] < 0, -q, q)


def exp_c(v: Comps) -> Comps:
    """:func:`exp` on components ``(x, y, z) -> (w, x, y, z)``."""
    vx, vy, vz = v
    phi2 = vx * vx + vy * vy + vz * vz
    sig = series.sinc_sq(phi2)
    return (series.cos_sq(phi2), sig * vx, sig * vy, sig * vz)


def exp(v: Vec3) -> Quat:
    """``exp([0, v]) = (cos|v|, sin|v|/|v| v)``: ``(..., 3) -> (..., 4)``.

    ``v`` is half the rotation vector (radians): ``exp(theta/2 u)`` rotates by ``theta``.
    """
    v = jnp.asarray(v)
    last_axis(v, 3, "v", "quat.exp")
    return stack(exp_c(unstack(v)))


def log_parts_c(q: Comps) -> tuple[Array, Array, Array, Array, Array, Array]:
    """Shared pieces of the (dual) quaternion log for a canonical (``w >= 0``) ``q``.

    Returns ``(y, phi, s, c, alpha, rn)``: ``y = sin(phi)^2``, ``phi = atan2(|v|, w)``,
    ``s = sin(phi)``, ``c = cos(phi)``, ``alpha = phi / sin(phi)`` and ``rn = |q|``, all
    computed from the normalised quaternion and smooth at ``v = 0``.
    """
    w, x, y_, z = q
    n2 = x * x + y_ * y_ + z * z
    zero = n2 <= jnp.finfo(n2.dtype).tiny
    n = jnp.sqrt(jnp.where(zero, jnp.ones_like(n2), n2))
    r2 = w * w + n2
    y = n2 / r2
    rn = jnp.sqrt(r2)
    phi = jnp.arctan2(n, w)
    s = n / rn
    c = w / rn
    alpha = series.asin_ratio(y, phi, s)
    return y, phi, s, c, alpha, rn


def canonicalize_c(q: Comps) -> Comps:
    """Flip component tuples (any length; the first is ``w``) to ``w >= 0``."""
    sign = jnp.where(q[0] < 0, -1, 1).astype(q[0].dtype)
    return tuple(c * sign for c in q)


def log_c(q: Comps) -> Comps:
    """:func:`log` on components ``(w, x, y, z) -> (x, y, z)``."""
    q = canonicalize_c(q)
    *_, alpha, rn = log_parts_c(q)
    k = alpha / rn
    return (k * q[1], k * q[2], k * q[3])


def log(q: Quat) -> Vec3:
    """Inverse of :func:`exp` on unit quaternions: ``(..., 4) -> (..., 3)``.

    Returns the shortest logarithm (``|log q| <= pi/2``), so ``log(q) == log(-q)``. A
    non-unit input is treated as its normalisation.
    """
    return stack(log_c(unstack(_q(q, "quat.log"))))


def from_axis_angle(axis: Vec3, angle: Float[ArrayLike, "*batch"]) -> Quat:
    """Rotation by ``angle`` (radians) about ``axis`` (``(..., 3)``, normalised here)."""
    axis = jnp.asarray(axis)
    last_axis(axis, 3, "axis", "quat.from_axis_angle")
    angle = jnp.asarray(angle, axis.dtype)
    u = axis / jnp.linalg.norm(axis, axis=-1, keepdims=True)
    half = angle[..., None] / 2
    return jnp.concatenate([jnp.cos(half), jnp.sin(half) * u], axis=-1)


def to_axis_angle(q: Quat) -> tuple[Vec3, Float[Array, "*batch"]]:
    """``(axis, angle)`` with ``angle`` in ``[0, pi]`` radians and a unit ``axis``.

    At the identity the axis is undefined; ``(1, 0, 0)`` is returned there.
    """
    v = log(q)
    _, n, zero = series.safe_norm(v)
    ex = jnp.zeros_like(v).at[..., 0].set(1)
    axis = jnp.where(zero[..., None], ex, v / n[..., None])
    return axis, jnp.where(zero, 0.0, 2 * n)


def from_matrix(m: Float[Array, "*batch 3 3"]) -> Quat:
    """Rotation matrix ``(..., 3, 3)`` to a unit quaternion with ``w >= 0``.

    Shepperd's method: of the four algebraically equivalent formulas, each element uses the
    one with the largest square root, so the result is accurate for every rotation,
    180 degrees included. Gradients are finite everywhere.
    """
    m = jnp.asarray(m)
    if m.shape[-2:] != (3, 3):
        raise ValueError(f"quat.from_matrix: m must have shape (..., 3, 3), got {m.shape}")
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    # Each candidate is 4 c (w, x, y, z) for one choice of the pivot component c; the one
    # with the largest pivot (the largest 4 c^2 on its own axis) is well conditioned.
    cands = jnp.stack(
        [
            jnp.stack([1 + m00 + m11 + m22, m21 - m12, m02 - m20, m10 - m01], -1),
            jnp.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
            jnp.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
            jnp.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
        ],
        axis=-2,
    )  # (..., 4 candidates, 4)
    pivots = jnp.diagonal(cands, axis1=-2, axis2=-1)
    k = jnp.argmax(pivots, axis=-1)
    q = jnp.take_along_axis(cands, k[..., None, None], axis=-2)[..., 0, :]
    return canonicalize(normalize(q))


def to_matrix(q: Quat) -> Float[Array, "*batch 3 3"]:
    """Rotation matrix ``(..., 3, 3)`` of a unit quaternion."""
    q = _q(q, "quat.to_matrix")
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def rotate(q: Quat, p: Vec3) -> Vec3:
    """Rotate points ``p`` (``(..., 3)``) by unit quaternions ``q``: ``q p conj(q)``."""
    q = _q(q, "quat.rotate")
    p = jnp.asarray(p, q.dtype)
    last_axis(p, 3, "p", "quat.rotate")
    w, u = q[..., :1], q[..., 1:]
    t = 2 * jnp.cross(u, p)
    return p + w * t + jnp.cross(u, t)


def slerp(q0: Quat, q1: Quat, tau: Float[ArrayLike, "*batch"]) -> Quat:
    """Shortest-path spherical interpolation ``q0 exp(tau log(q0^-1 q1))``; ``tau`` in [0, 1]."""
    q0, q1 = _q(q0, "quat.slerp", "q0"), _q(q1, "quat.slerp", "q1")
    tau = jnp.asarray(tau, q0.dtype)
    return mul(q0, exp(tau[..., None] * log(mul(conj(q0), q1))))


def angle(q0: Quat, q1: Quat) -> Float[Array, "*batch"]:
    """Geodesic angle (radians, in ``[0, pi]``) of the rotation between ``q0`` and ``q1``.

    Uses ``2 atan2(|vec|, |w|)`` of ``q0^-1 q1``, accurate at small and large angles.
    """
    d = mul(conj(_q(q0, "quat.angle", "q0")), _q(q1, "quat.angle", "q1"))
    return algebra.rotation_angle(d)


def from_xyzw(q: Float[Array, "*batch 4"]) -> Quat:
    """Reorder scalar-last ``(x, y, z, w)`` (scipy, ROS, TUM files) to ``(w, x, y, z)``."""
    q = _q(q, "quat.from_xyzw")
    return jnp.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def to_xyzw(q: Quat) -> Float[Array, "*batch 4"]:
    """Reorder ``(w, x, y, z)`` to scalar-last ``(x, y, z, w)``."""
    q = _q(q, "quat.to_xyzw")
    return jnp.concatenate([q[..., 1:], q[..., :1]], axis=-1)
