"""The algebra that the differentiable code and the NumPy evaluation share, written once
over any array library of the array API standard (JAX arrays and tracers, NumPy arrays):
the Hamilton product and conjugate on component tuples, poses from rotation and
translation, the rotation angle, the pose distance and the relative pose error.

The namespace of each call is the one of its arguments (``array_api_compat``); nothing here
imports JAX, so that ``dqjax eval`` and :mod:`dqjax.tools.metrics` run on NumPy without
starting a compiler. :mod:`~dqjax.geometry.quat` and :mod:`~dqjax.geometry.dualquat`
re-export these functions under their own names (``quat.mul_c``, ``dualquat.mul_c``, ...)
and add the input checks; use those in JAX code.

Shapes: a component tuple is a tuple of arrays of one shape (:mod:`.components`); the
array functions take ``(..., 8)`` poses with any leading batch axes.
"""

from __future__ import annotations

from typing import Any

from .components import Comps, namespace, stack, unstack

__all__ = [
    "qmul_c",
    "qconj_c",
    "mul_c",
    "conj_c",
    "from_rt_c",
    "translation_c",
    "safe_norm",
    "length",
    "rotation_angle",
    "distance",
    "relative_errors",
]


def qmul_c(p: Comps, q: Comps) -> Comps:
    """Hamilton product of quaternions on component tuples ``(w, x, y, z)``."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    )


def qconj_c(q: Comps) -> Comps:
    """Quaternion conjugate ``(w, -x, -y, -z)`` on component tuples."""
    return (q[0], -q[1], -q[2], -q[3])


def mul_c(P: Comps, Q: Comps) -> Comps:
    """Dual-quaternion product ``r_P r_Q + eps (r_P s_Q + s_P r_Q)`` on 8-component
    tuples: the pose ``P`` after ``Q``."""
    r1, s1, r2, s2 = P[:4], P[4:], Q[:4], Q[4:]
    a, b = qmul_c(r1, s2), qmul_c(s1, r2)
    return qmul_c(r1, r2) + tuple(x + y for x, y in zip(a, b, strict=True))


def conj_c(Q: Comps) -> Comps:
    """Conjugate of both parts (the inverse of a unit pose) on 8-component tuples."""
    return (Q[0], -Q[1], -Q[2], -Q[3], Q[4], -Q[5], -Q[6], -Q[7])


def from_rt_c(r: Comps, t: Comps) -> Comps:
    """A pose from 4 rotation and 3 translation components: ``[r | 1/2 t r]``."""
    zero = namespace(t[0]).zeros_like(t[0])
    s = qmul_c((zero, *t), r)
    return tuple(r) + tuple(0.5 * c for c in s)


def translation_c(Q: Comps) -> Comps:
    """The translation ``t = 2 vec(s conj(r))`` of a unit pose: 8 components -> 3."""
    _, x, y, z = qmul_c(Q[4:], qconj_c(Q[:4]))
    return (2 * x, 2 * y, 2 * z)


def safe_norm(v: Any, eps2: float | None = None) -> tuple[Any, Any, Any]:
    """Norm of the last axis with a finite gradient at zero: ``(n2, n, zero)`` where
    ``n2 = |v|^2``, ``n`` is ``|v|`` where ``n2 > eps2`` and ``1`` elsewhere (safe to
    divide by), and ``zero`` is the boolean mask ``n2 <= eps2`` (default: the dtype's
    smallest normal number)."""
    xp = namespace(v)
    n2 = xp.sum(v * v, axis=-1)
    if eps2 is None:
        eps2 = float(xp.finfo(v.dtype).smallest_normal)
    zero = n2 <= eps2
    n = xp.sqrt(xp.where(zero, xp.ones_like(n2), n2))
    return n2, n, zero


def length(v: Any) -> Any:
    """``|v|`` over the last axis, ``0`` where ``v`` is zero, with a finite gradient there."""
    _, n, zero = safe_norm(v)
    xp = namespace(n)
    return xp.where(zero, xp.zeros_like(n), n)


def rotation_angle(d: Any) -> Any:
    """The rotation angle (radians, ``[0, pi]``) of quaternions ``d`` ``(..., 4)``:
    ``2 atan2(|vec|, |w|)``, accurate at small and large angles."""
    xp = namespace(d)
    _, n, zero = safe_norm(d[..., 1:])
    return xp.where(zero, xp.zeros_like(n), 2 * xp.atan2(n, xp.abs(d[..., 0])))


def rotation_vector(d: Any) -> Any:
    """The rotation vector (axis times angle, radians, angle in ``[0, pi]``) of quaternions
    ``d`` ``(..., 4)``: twice the shortest logarithm (:func:`dqjax.quat.log` without its
    gradient series)."""
    xp = namespace(d)
    _, n, zero = safe_norm(d[..., 1:])
    sign = xp.where(d[..., 0] < 0, -xp.ones_like(n), xp.ones_like(n))
    k = xp.where(zero, 2 * xp.ones_like(n), 2 * xp.atan2(n, xp.abs(d[..., 0])) / n) * sign
    return d[..., 1:] * k[..., None]


def distance(P: Any, Q: Any) -> tuple[Any, Any]:
    """``(angle, dist)`` of poses ``(..., 8)``: the rotation angle between them (radians,
    ``[0, pi]``) and the distance between their translations (length unit)."""
    p, q = unstack(P), unstack(Q)
    ang = rotation_angle(stack(qmul_c(qconj_c(p[:4]), q[:4])))
    return ang, length(stack(translation_c(p)) - stack(translation_c(q)))


def relative_errors(est: Any, truth: Any, i: Any, j: Any) -> tuple[Any, Any]:
    """The relative pose error of each index pair ``(i_k, j_k)`` of poses ``(*b, M, 8)``:
    the rotation angle (radians) and translation distance of ``(truth_i^-1 truth_j)^-1
    (est_i^-1 est_j)``, shape ``(*b, K)``."""
    e, r = unstack(est), unstack(truth)
    take = lambda c, k: tuple(x[..., k] for x in c)
    de = mul_c(conj_c(take(e, i)), take(e, j))
    dr = mul_c(conj_c(take(r, i)), take(r, j))
    d = mul_c(conj_c(dr), de)
    return rotation_angle(stack(d[:4])), length(stack(translation_c(d)))
