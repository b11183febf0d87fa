"""Unit dual quaternions ``Q = r + eps s`` as 8-vectors ``[r | s]`` (rigid-body poses).

``r = (w, x, y, z)`` is the rotation (Hamilton unit quaternion) and ``s = 1/2 t r`` carries the
translation ``t`` (a pure quaternion, in the caller's length unit). The pose acts on points as
``p -> R p + t``. ``Q`` and ``-Q`` are the same pose.

All functions take arrays with any leading batch axes (numpy broadcasting between
arguments), preserve the floating dtype and are safe under ``jit``, ``vmap`` and ``grad``.
Functions documented for *unit* input assume both constraints ``|r| = 1`` and ``r . s = 0``
(use :func:`normalize` to project).

Tangent coordinates: :func:`log` returns the 6-vector ``(a, b)`` of the pure dual quaternion
``log Q = a + eps b`` (each a pure quaternion stored as its vector part). It is half the
se(3) exponential coordinates, rotation part first: ``a = theta/2 * axis`` (radians),
``b = rho/2`` (length unit).
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from ..checks import float_array, last_axis
from . import algebra, quat, series
from .algebra import conj_c, from_rt_c, mul_c, translation_c
from .components import Comps, stack, unstack

__all__ = [
    "identity",
    "mul",
    "conj",
    "inv",
    "normalize",
    "from_rt",
    "to_rt",
    "from_matrix",
    "to_matrix",
    "transform",
    "exp",
    "log",
    "power",
    "sclerp",
    "to_screw",
    "from_screw",
    "distance",
    "align",
    "make_continuous",
    "translation",
    "mul_c",
    "conj_c",
    "from_rt_c",
    "translation_c",
    "exp_c",
    "log_c",
]

DQ = Float[Array, "*batch 8"]
Tangent = Float[Array, "*batch 6"]
Vec3 = Float[Array, "*batch 3"]


def _dq(Q: ArrayLike, func: str, name: str = "Q") -> Array:
    return float_array(Q, 8, name, func)


def identity(shape: tuple[int, ...] = (), dtype=None) -> DQ:
    """Identity poses of batch ``shape``: ``[1, 0, 0, 0 | 0, 0, 0, 0]``."""
    dtype = dtype or jnp.result_type(float)
    return jnp.zeros((*shape, 8), dtype).at[..., 0].set(1)


def mul(P: DQ, Q: DQ) -> DQ:
    """Product ``P Q = r_P r_Q + eps (r_P s_Q + s_P r_Q)``: the pose ``P`` after ``Q``."""
    P, Q = _dq(P, "dualquat.mul", "P"), _dq(Q, "dualquat.mul")
    return stack(mul_c(unstack(P), unstack(Q)))


def conj(Q: DQ) -> DQ:
    """Conjugate of both parts, ``conj(r) + eps conj(s)``: the inverse of a unit ``Q``."""
    Q = _dq(Q, "dualquat.conj")
    return Q * jnp.array([1, -1, -1, -1, 1, -1, -1, -1], Q.dtype)


def inv(Q: DQ) -> DQ:
    """Inverse ``r^-1 - eps r^-1 s r^-1`` of any dual quaternion with ``r != 0``."""
    Q = _dq(Q, "dualquat.inv")
    ri = quat.inv(Q[..., :4])
    return jnp.concatenate([ri, -quat.mul(quat.mul(ri, Q[..., 4:]), ri)], axis=-1)


def normalize(Q: DQ) -> DQ:
    """Project any 8-vector (``r != 0``) onto the unit dual quaternions (both constraints).

    ``r <- r/|r|``, ``s <- s/|r| - (r . s) r / |r|^3``.
    """
    Q = _dq(Q, "dualquat.normalize")
    r, s = Q[..., :4], Q[..., 4:]
    n2 = jnp.sum(r * r, axis=-1, keepdims=True)
    n = jnp.sqrt(n2)
    rs = jnp.sum(r * s, axis=-1, keepdims=True)
    return jnp.concatenate([r / n, s / n - rs * r / (n2 * n)], axis=-1)


def from_rt(r: Float[Array, "*batch 4"], t: Vec3) -> DQ:
    """Pose from a unit quaternion ``r`` ``(..., 4)`` and a translation ``t`` ``(..., 3)``."""
    r = jnp.asarray(r)
    last_axis(r, 4, "r", "dualquat.from_rt")
    t = jnp.asarray(t, r.dtype)
    last_axis(t, 3, "t", "dualquat.from_rt")
    shape = jnp.broadcast_shapes(r.shape[:-1], t.shape[:-1])
    r = jnp.broadcast_to(r, (*shape, 4))
    t = jnp.broadcast_to(t, (*shape, 3))
    return stack(from_rt_c(unstack(r), unstack(t)))


def translation(Q: DQ) -> Vec3:
    """Translation ``t = 2 vec(s conj(r))`` of a unit pose, ``(..., 3)``."""
    Q = _dq(Q, "dualquat.translation")
    return stack(translation_c(unstack(Q)))


def to_rt(Q: DQ) -> tuple[Float[Array, "*batch 4"], Vec3]:
    """``(r, t)``: rotation quaternion ``(..., 4)`` and translation ``(..., 3)`` of a unit pose."""
    Q = _dq(Q, "dualquat.to_rt")
    return Q[..., :4], translation(Q)


def from_matrix(M: Float[Array, "*batch 4 4"]) -> DQ:
    """Pose from homogeneous matrices ``(..., 4, 4)`` (``[R t; 0 1]``). Robust at 180 degrees."""
    M = jnp.asarray(M)
    if M.shape[-2:] != (4, 4):
        raise ValueError(f"dualquat.from_matrix: M must have shape (..., 4, 4), got {M.shape}")
    return from_rt(quat.from_matrix(M[..., :3, :3]), M[..., :3, 3])


def to_matrix(Q: DQ) -> Float[Array, "*batch 4 4"]:
    """Homogeneous matrices ``(..., 4, 4)`` of unit poses."""
    r, t = to_rt(Q)
    R = quat.to_matrix(r)
    top = jnp.concatenate([R, t[..., :, None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0, 0, 0, 1], R.dtype), (*R.shape[:-2], 1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def transform(Q: DQ, points: Vec3) -> Vec3:
    """Apply unit poses to points ``(..., 3)``: ``R p + t``."""
    r, t = to_rt(Q)
    return quat.rotate(r, points) + t


def exp_c(xi: Comps) -> Comps:
    """:func:`exp` on components ``(a1, a2, a3, b1, b2, b3) -> 8 components``."""
    a, b = xi[:3], xi[3:]
    phi2 = a[0] * a[0] + a[1] * a[1] + a[2] * a[2]
    ab = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    sigma = series.sinc_sq(phi2)
    ga = series.gamma_sq(phi2) * ab
    real = (series.cos_sq(phi2), sigma * a[0], sigma * a[1], sigma * a[2])
    dual = (-sigma * ab,) + tuple(sigma * bi + ga * ai for ai, bi in zip(a, b, strict=True))
    return real + dual


def exp(xi: Tangent) -> DQ:
    """Exponential of the pure dual quaternion ``a + eps b``: ``(..., 6) -> (..., 8)``.

    With ``phi = |a|``, ``sigma = sin(phi)/phi``, ``gamma = (phi cos(phi) - sin(phi))/phi^3``:
    ``exp = (cos(phi), sigma a) + eps (-sigma a.b, sigma b + gamma (a.b) a)``.
    ``a`` is in radians (half the rotation vector), ``b`` in the length unit (half of rho).
    """
    xi = jnp.asarray(xi)
    last_axis(xi, 6, "xi", "dualquat.exp")
    return stack(exp_c(unstack(xi)))


def log_c(Q: Comps) -> Comps:
    """:func:`log` on 8-component tuples -> 6 components."""
    Q = quat.canonicalize_c(Q)
    y, phi, s, c, alpha, _ = quat.log_parts_c(Q[:4])
    beta = series.asin_beta(y, phi, s, c)
    v, s0, sv = Q[1:4], Q[4], Q[5:]
    bs0 = beta * s0
    a = tuple(alpha * vi for vi in v)
    b = tuple(alpha * si + bs0 * vi for si, vi in zip(sv, v, strict=True))
    return a + b


def log(Q: DQ) -> Tangent:
    """Logarithm of unit poses: ``(..., 8) -> (..., 6)``, the inverse of :func:`exp`.

    ``Q`` is first moved to the hemisphere ``w >= 0`` (so ``log(Q) == log(-Q)`` and the
    rotation part has norm at most ``pi/2``). With ``phi = atan2(|v|, w)``:
    ``a = alpha v``, ``b = alpha s_vec + beta s_0 v``, ``alpha = phi/sin(phi)``,
    ``beta = (phi cos(phi) - sin(phi))/sin(phi)^3``. Pure translations give ``(0, t/2)``.
    """
    return stack(log_c(unstack(_dq(Q, "dualquat.log"))))


def power(Q: DQ, tau: Float[ArrayLike, "*batch"]) -> DQ:
    """``Q^tau = exp(tau log Q)`` along the shortest screw (unit ``Q``)."""
    Q = _dq(Q, "dualquat.power")
    tau = jnp.asarray(tau, Q.dtype)
    return exp(tau[..., None] * log(Q))


def sclerp(Q0: DQ, Q1: DQ, tau: Float[ArrayLike, "*batch"]) -> DQ:
    """Screw-linear interpolation ``Q0 (Q0^-1 Q1)^tau`` along the shortest path (unit poses)."""
    Q0, Q1 = _dq(Q0, "dualquat.sclerp", "Q0"), _dq(Q1, "dualquat.sclerp", "Q1")
    return mul(Q0, power(mul(conj(Q0), Q1), tau))


def to_screw(
    Q: DQ,
) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"], Vec3, Vec3]:
    """Screw parameters ``(theta, d, l, m)`` of unit poses (Chasles).

    ``theta`` in ``[0, pi]`` radians is the rotation angle, ``d`` the translation along the
    axis (pitch times angle, length unit), ``l`` the unit axis direction and ``m`` its moment
    (``m = p x l`` for any point ``p`` on the axis). A pure translation has ``theta = 0``,
    ``l = t/|t|``, ``m = 0``; the identity returns ``l = (1, 0, 0)``.
    """
    xi = log(Q)
    a, b = xi[..., :3], xi[..., 3:]
    _, na, za = series.safe_norm(a)
    _, nb, zb = series.safe_norm(b)
    ex = jnp.zeros_like(a).at[..., 0].set(1)
    l_rot = a / na[..., None]
    l_tr = jnp.where(zb[..., None], ex, b / nb[..., None])
    l = jnp.where(za[..., None], l_tr, l_rot)
    theta = jnp.where(za, 0.0, 2 * na)
    d = 2 * jnp.sum(b * l, axis=-1)
    theta_safe = jnp.where(za, 1.0, theta)
    m = jnp.where(za[..., None], 0.0, (2 * b - d[..., None] * l) / theta_safe[..., None])
    return theta, d, l, m


def from_screw(
    theta: Float[ArrayLike, "*batch"],
    d: Float[ArrayLike, "*batch"],
    l: Vec3,
    m: Vec3,
) -> DQ:
    """Pose of the screw ``(theta, d, l, m)`` (see :func:`to_screw`):
    ``exp(theta/2 (l + eps m) + eps d/2 l)``."""
    l = jnp.asarray(l)
    last_axis(l, 3, "l", "dualquat.from_screw")
    m = jnp.asarray(m, l.dtype)
    theta = jnp.asarray(theta, l.dtype)[..., None]
    d = jnp.asarray(d, l.dtype)[..., None]
    return exp(jnp.concatenate(jnp.broadcast_arrays(theta * l / 2, (theta * m + d * l) / 2), -1))


def distance(Q0: DQ, Q1: DQ) -> tuple[Float[Array, "*batch"], Float[Array, "*batch"]]:
    """``(angle, dist)``: rotation angle between the poses (radians, ``[0, pi]``) and the
    Euclidean distance between their translations (length unit)."""
    Q0, Q1 = _dq(Q0, "dualquat.distance", "Q0"), _dq(Q1, "dualquat.distance", "Q1")
    return algebra.distance(*jnp.broadcast_arrays(Q0, Q1))


def align(Q: DQ, ref: DQ) -> DQ:
    """Flip each ``Q`` (the whole 8-vector) into the hemisphere of ``ref``: ``r . r_ref >= 0``."""
    Q, ref = _dq(Q, "dualquat.align"), _dq(ref, "dualquat.align", "ref")
    dot = jnp.sum(Q[..., :4] * ref[..., :4], axis=-1, keepdims=True)
    return jnp.where(dot < 0, -Q, Q)


def make_continuous(Q: DQ, axis: int = -2) -> DQ:
    """Sequential sign continuity along a trajectory axis (default: the poses axis of
    ``(..., N, 8)``): each pose is flipped so its rotation part has a non-negative dot
    product with the previous (already flipped) one. The first pose is kept."""
    Q = _dq(Q, "dualquat.make_continuous")
    ax = axis % Q.ndim
    if ax == Q.ndim - 1:
        raise ValueError("dualquat.make_continuous: axis must not be the last (8-vector) axis")
    X = jnp.moveaxis(Q, ax, -2)
    dots = jnp.sum(X[..., 1:, :4] * X[..., :-1, :4], axis=-1)
    flips = jnp.cumsum((dots < 0).astype(jnp.int32), axis=-1) % 2
    sign = jnp.concatenate([jnp.ones_like(flips[..., :1]), 1 - 2 * flips], axis=-1)
    return jnp.moveaxis(X * sign[..., None].astype(Q.dtype), -2, ax)
