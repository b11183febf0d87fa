"""The paper's baseline: linear constant-velocity Kalman filtering of a pose sequence.

Each coordinate follows a constant-velocity model with state ``(x, v)``,
``F = [[1, dt], [0, 1]]``, process noise ``Q = q dt I_2`` and measurement noise ``R = r``
(one sample is ``dt = 1``; this is MATLAB's ``configureKalmanFilter`` with scalar motion and
measurement noise, which the paper used). The three axes share one 2x2 covariance.

- Translation: the plain linear filter on ``t`` (length unit).
- Rotation: an error-state filter in the tangent space of the previous estimate: the state
  is the estimate ``r`` and an angular velocity ``omega`` (``quat.log`` coordinates, half-
  radians per step); prediction ``r <- r exp(omega)``, innovation ``log(r^-1 z)``, correction
  ``r <- r exp(K_0 y)``, ``omega <- omega + K_1 y``.

``rts=True`` runs the Rauch-Tung-Striebel smoother backwards over the filtered states (the
rotation residuals again taken in the tangent space of the prediction). The filter is
causal; the smoother is not. Both run with ``lax.scan`` and are differentiable in the data and
in the noise parameters.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..geometry import dualquat, quat

__all__ = ["KalmanNoise", "DEFAULT_NOISE", "kalman_smooth"]


class KalmanNoise(NamedTuple):
    """Process (``q``) and measurement (``r``) noise for rotation and translation."""

    q_rot: float | Array = 0.5
    r_rot: float | Array = 2.0
    q_trans: float | Array = 0.2
    r_trans: float | Array = 1.0


DEFAULT_NOISE = KalmanNoise()
# scan steps per loop iteration (measured on CPU: 2 is fastest, more compiles larger bodies)
UNROLL = 2


def _predict(P: Array, q: Array, dt: Array) -> tuple[Array, Array]:
    """``F = [[1, dt], [0, 1]]`` and ``F P F^T + q dt I``, written out (tiny matrix products
    are a library call each inside a scan on CPU)."""
    one, zero = jnp.ones((), P.dtype), jnp.zeros((), P.dtype)
    F = jnp.stack([jnp.stack([one, dt]), jnp.stack([zero, one])])
    p00, p01, p10, p11 = P[0, 0], P[0, 1], P[1, 0], P[1, 1]
    Pp = jnp.stack(
        [
            jnp.stack([p00 + dt * (p01 + p10) + dt * dt * p11 + q * dt, p01 + dt * p11]),
            jnp.stack([p10 + dt * p11, p11 + q * dt]),
        ]
    )
    return F, Pp


def _smoother_gain(Pf: Array, F: Array, Pp: Array) -> Array:
    """RTS gain ``G = Pf F^T Pp^-1`` of 2x2 matrices, written out."""
    f01 = F[0, 1]
    a, b, c, d = Pf[0, 0], Pf[0, 1], Pf[1, 0], Pf[1, 1]
    m00, m01, m10, m11 = a + b * f01, b, c + d * f01, d  # Pf F^T
    p00, p01, p10, p11 = Pp[0, 0], Pp[0, 1], Pp[1, 0], Pp[1, 1]
    idet = 1 / (p00 * p11 - p01 * p10)
    return jnp.stack(
        [
            jnp.stack([(m00 * p11 - m01 * p10) * idet, (m01 * p00 - m00 * p01) * idet]),
            jnp.stack([(m10 * p11 - m11 * p10) * idet, (m11 * p00 - m10 * p01) * idet]),
        ]
    )


def _gain(Pp: Array, r: Array, on: Array) -> tuple[Array, Array]:
    """The Kalman gain and the updated covariance of a measurement (``on`` 1), or none and
    the prediction's (``on`` 0: not measured)."""
    S = Pp[0, 0] + r
    K = Pp[:, 0] / S
    P = Pp - K[:, None] * Pp[0][None, :]
    return K * on, jnp.where(on > 0, P, Pp)


def _filter_one(
    Q: Float[Array, "N 8"],
    noise: KalmanNoise,
    dt: Float[Array, " N"],
    rts: bool,
    seen: Float[Array, " N"],
) -> Float[Array, "N 8"]:
    """One sequence; ``seen`` ``(N,)`` 1 where a pose is measured, 0 past a padded
    trajectory's end (predicted only: the smoother then corrects nothing through it)."""
    dtype = Q.dtype
    r_meas, t_meas = dualquat.to_rt(Q)
    qr, rr, qt, rt = (jnp.asarray(x, dtype) for x in noise)
    P0r = jnp.diag(jnp.stack([rr, rr]))
    P0t = jnp.diag(jnp.stack([rt, rt]))
    zero3 = jnp.zeros(3, dtype)
    init = (r_meas[0], zero3, P0r, t_meas[0], zero3, P0t)

    def step(carry, inp):
        r, om, Pr, t, vt, Pt = carry
        z_r, z_t, h, on = inp
        # predict
        F, Ppr = _predict(Pr, qr, h)
        _, Ppt = _predict(Pt, qt, h)
        r_p = quat.mul(r, quat.exp(om * h))
        om_p = om
        t_p = t + vt * h
        vt_p = vt
        # update
        Kr, Pr_new = _gain(Ppr, rr, on)
        Kt, Pt_new = _gain(Ppt, rt, on)
        y_r = quat.log(quat.mul(quat.conj(r_p), z_r))
        y_t = z_t - t_p
        r_new = quat.normalize(quat.mul(r_p, quat.exp(Kr[0] * y_r)))
        om_new = om_p + Kr[1] * y_r
        t_new = t_p + Kt[0] * y_t
        vt_new = vt_p + Kt[1] * y_t
        out = (r_new, om_new, Pr_new, t_new, vt_new, Pt_new, r_p, om_p, Ppr, t_p, vt_p, Ppt, F)
        return (r_new, om_new, Pr_new, t_new, vt_new, Pt_new), out

    # the first measurement initialises the state; filter the rest
    _, hist = jax.lax.scan(step, init, (r_meas[1:], t_meas[1:], dt[1:], seen[1:]), unroll=UNROLL)
    rf = jnp.concatenate([r_meas[:1], hist[0]])
    omf = jnp.concatenate([zero3[None], hist[1]])
    Prf = jnp.concatenate([P0r[None], hist[2]])
    tf = jnp.concatenate([t_meas[:1], hist[3]])
    vtf = jnp.concatenate([zero3[None], hist[4]])
    Ptf = jnp.concatenate([P0t[None], hist[5]])
    if not rts:
        return dualquat.from_rt(rf, tf)

    r_p, om_p, Ppr, t_p, vt_p, Ppt, F = hist[6:]

    def back(carry, inp):
        rs, oms, ts, vts = carry  # smoothed state at k+1
        r_f, om_f, P_fr, t_f, vt_f, P_ft, rp1, omp1, Pp1r, tp1, vtp1, Pp1t, F1 = inp
        Gr = _smoother_gain(P_fr, F1, Pp1r)
        Gt = _smoother_gain(P_ft, F1, Pp1t)
        d_r = quat.log(quat.mul(quat.conj(rp1), rs))
        d_om = oms - omp1
        corr_r = Gr[0, 0] * d_r + Gr[0, 1] * d_om
        r_s = quat.normalize(quat.mul(r_f, quat.exp(corr_r)))
        om_s = om_f + Gr[1, 0] * d_r + Gr[1, 1] * d_om
        d_t, d_v = ts - tp1, vts - vtp1
        t_s = t_f + Gt[0, 0] * d_t + Gt[0, 1] * d_v
        vt_s = vt_f + Gt[1, 0] * d_t + Gt[1, 1] * d_v
        return (r_s, om_s, t_s, vt_s), (r_s, t_s)

    last = (rf[-1], omf[-1], tf[-1], vtf[-1])
    xs = (
        rf[:-1],
        omf[:-1],
        Prf[:-1],
        tf[:-1],
        vtf[:-1],
        Ptf[:-1],
        r_p,
        om_p,
        Ppr,
        t_p,
        vt_p,
        Ppt,
        F,
    )
    _, (rs, ts) = jax.lax.scan(back, last, xs, reverse=True, unroll=UNROLL)
    rs = jnp.concatenate([rs, rf[-1:]])
    ts = jnp.concatenate([ts, tf[-1:]])
    return dualquat.from_rt(rs, ts)


def kalman_smooth(
    Q: Float[Array, "*batch N 8"],
    noise: KalmanNoise = DEFAULT_NOISE,
    *,
    dt: Float[Array, "*batch N"] | None = None,
    rts: bool = False,
    lengths: Any = None,
) -> Float[Array, "*batch N 8"]:
    """Constant-velocity Kalman filter (``rts=True``: RTS smoother) of unit poses.

    ``dt`` are the steps between samples (``dt[..., 0]`` is ignored); default 1 per sample.
    Returns poses on the input's hemisphere (sign-aligned with the input). ``lengths``
    ``batch``: the valid length of each trajectory of a padded batch (its padding filled,
    :mod:`dqjax.engine.ragged`); the poses past it are predicted, not measured.
    """
    if dt is None:
        dt = jnp.ones(Q.shape[:-1], Q.dtype)
    dt = jnp.broadcast_to(jnp.asarray(dt, Q.dtype), Q.shape[:-1])
    lead = Q.shape[:-2]
    flatQ = Q.reshape(-1, *Q.shape[-2:])
    flatdt = dt.reshape(-1, Q.shape[-2])
    n = Q.shape[-2]
    if lengths is None:
        seen = jnp.ones(flatdt.shape, Q.dtype)
    else:
        seen = (jnp.arange(n) < jnp.reshape(jnp.asarray(lengths), (-1, 1))).astype(Q.dtype)
    out = jax.vmap(lambda q, h, s: _filter_one(q, noise, h, rts, s))(flatQ, flatdt, seen)
    return dualquat.align(out.reshape(*lead, *Q.shape[-2:]), Q)
