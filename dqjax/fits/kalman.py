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

__all__ = ["KalmanNoise", "DEFAULT_NOISE", "kalman_smooth", "history", "push", "fixed_lag"]


class KalmanNoise(NamedTuple):
    """Process (``q``) and measurement (``r``) noise for rotation and translation."""

    q_rot: float | Array = 0.5
    r_rot: float | Array = 2.0
    q_trans: float | Array = 0.2
    r_trans: float | Array = 1.0


DEFAULT_NOISE = KalmanNoise()
# scan steps per loop iteration. Measured on CPU (2 cores, MH_01, float32): 1 against 2
# compiles the RTS smoother's gradient in 7.5 s instead of 18.7 s and steps it in 58 ms
# instead of 89 ms (1,500 poses); the forward filter runs as fast, the RTS pass alone 20 %
# slower (20.5 against 17.0 ms on 3,682 poses)
UNROLL = 1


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


def _start(z_r: Array, z_t: Array, noise: KalmanNoise) -> tuple:
    """The state the first measurement initialises: ``(r, omega, P_r, t, v, P_t)``."""
    dtype = z_r.dtype
    _, rr, _, rt = (jnp.asarray(x, dtype) for x in noise)
    zero3 = jnp.zeros(3, dtype)
    return (z_r, zero3, jnp.diag(jnp.stack([rr, rr])), z_t, zero3, jnp.diag(jnp.stack([rt, rt])))


def _step(noise: KalmanNoise, carry: tuple, inp: tuple) -> tuple[tuple, tuple]:
    """One step of the filter: the state ``carry`` predicted ``h`` steps ahead and updated
    by the measurement ``(z_r, z_t)`` where ``on`` is 1; returns the new state and, for the
    smoother, the state beside the prediction ``(r_p, omega_p, P_r^p, t_p, v_p, P_t^p, F)``."""
    r, om, Pr, t, vt, Pt = carry
    z_r, z_t, h, on = inp
    qr, rr, qt, rt = (jnp.asarray(x, z_t.dtype) for x in noise)
    # predict
    F, Ppr = _predict(Pr, qr, h)
    _, Ppt = _predict(Pt, qt, h)
    r_p = quat.mul(r, quat.exp(om * h))
    t_p = t + vt * h
    # update
    Kr, Pr_new = _gain(Ppr, rr, on)
    Kt, Pt_new = _gain(Ppt, rt, on)
    y_r = quat.log(quat.mul(quat.conj(r_p), z_r))
    y_t = z_t - t_p
    r_new = quat.normalize(quat.mul(r_p, quat.exp(Kr[0] * y_r)))
    new = (r_new, om + Kr[1] * y_r, Pr_new, t_p + Kt[0] * y_t, vt + Kt[1] * y_t, Pt_new)
    return new, new + (r_p, om, Ppr, t_p, vt, Ppt, F)


def _back(carry: tuple, inp: tuple) -> tuple[tuple, tuple]:
    """One step of the RTS smoother: the smoothed state ``(r, omega, t, v)`` at ``k + 1``
    and the filtered state at ``k`` beside the prediction of ``k + 1`` give the smoothed
    state at ``k`` (the rotation residuals in the tangent space of the prediction)."""
    rs, oms, ts, vts = carry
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


def _filter_one(
    Q: Float[Array, "N 8"],
    noise: KalmanNoise,
    dt: Float[Array, " N"],
    rts: bool,
    seen: Float[Array, " N"],
) -> Float[Array, "N 8"]:
    """One sequence; ``seen`` ``(N,)`` 1 where a pose is measured, 0 past a padded
    trajectory's end (predicted only: the smoother then corrects nothing through it)."""
    r_meas, t_meas = dualquat.to_rt(Q)
    init = _start(r_meas[0], t_meas[0], noise)
    step = lambda carry, inp: _step(noise, carry, inp)
    # the first measurement initialises the state; filter the rest
    _, hist = jax.lax.scan(step, init, (r_meas[1:], t_meas[1:], dt[1:], seen[1:]), unroll=UNROLL)
    filtered = tuple(jnp.concatenate([a[None], b]) for a, b in zip(init, hist[:6], strict=True))
    rf, omf, _, tf, vtf, _ = filtered
    if not rts:
        return dualquat.from_rt(rf, tf)
    last = (rf[-1], omf[-1], tf[-1], vtf[-1])
    xs = tuple(a[:-1] for a in filtered) + hist[6:]
    _, (rs, ts) = jax.lax.scan(_back, last, xs, reverse=True, unroll=UNROLL)
    rs = jnp.concatenate([rs, rf[-1:]])
    ts = jnp.concatenate([ts, tf[-1:]])
    return dualquat.from_rt(rs, ts)


def history(M: int, dtype: Any) -> tuple:
    """The per-slot record of a fixed-lag stream (:mod:`dqjax.online`), ``M`` slots: each
    slot's filtered state and the prediction that led to it (13 arrays, leading axis ``M``)."""
    I2 = jnp.broadcast_to(jnp.eye(2, dtype=dtype), (M, 2, 2))
    r = jnp.zeros((M, 4), dtype).at[:, 0].set(1)
    z3 = jnp.zeros((M, 3), dtype)
    state = (r, z3, I2, z3, z3, I2)
    return state + state + (I2,)


def push(hist: tuple, full: Array, k: Array, z: Array, h: Array, first: Array,
         noise: KalmanNoise) -> tuple:  # fmt: skip
    """The record ``hist`` after the measurement ``z`` ``(8,)``, ``h`` steps after the one
    before: shifted by a slot where ``full``, the new state written at slot ``k`` from the
    state at ``k - 1`` (``first``: the stream's first pose initialises it)."""
    hist = tuple(jnp.where(full, jnp.roll(a, -1, axis=0), a) for a in hist)
    z_r, z_t = dualquat.to_rt(z)
    prev = tuple(a[jnp.maximum(k - 1, 0)] for a in hist[:6])
    new, rec = _step(noise, prev, (z_r, z_t, h, jnp.ones((), z.dtype)))
    init = _start(z_r, z_t, noise)
    rec = tuple(jnp.where(first, a, b) for a, b in zip(init + rec[6:], rec, strict=True))
    return tuple(
        jax.lax.dynamic_update_index_in_dim(a, v, k, 0) for a, v in zip(hist, rec, strict=True)
    )


def fixed_lag(hist: tuple, cnt: Array, noise: KalmanNoise, rts: bool) -> Float[Array, "M 8"]:
    """The poses of a stream's record ``hist`` of ``cnt`` valid slots: filtered, or
    (``rts``) smoothed on every slot up to the newest, as the RTS smoother of the whole
    sequence so far would give them."""
    rf, omf, _, tf, vtf, _ = hist[:6]
    if not rts:
        return dualquat.from_rt(rf, tf)
    M = rf.shape[0]
    newest = jnp.maximum(cnt - 1, 0)
    pick = lambda a: a[newest]
    last = (pick(rf), pick(omf), pick(tf), pick(vtf))

    def back(carry: tuple, inp: tuple) -> tuple[tuple, tuple]:
        s, x = inp[0], inp[1:]
        nxt, out = _back(carry, x)
        keep = s < newest  # slots from the newest on keep their filtered state
        carry = tuple(
            jnp.where(keep, a, b) for a, b in zip(nxt, (x[0], x[1], x[3], x[4]), strict=True)
        )
        return carry, (jnp.where(keep, out[0], x[0]), jnp.where(keep, out[1], x[3]))

    xs = (jnp.arange(M - 1),) + tuple(a[:-1] for a in hist[:6]) + tuple(a[1:] for a in hist[6:])
    _, (rs, ts) = jax.lax.scan(back, last, xs, reverse=True)
    return dualquat.from_rt(jnp.concatenate([rs, rf[-1:]]), jnp.concatenate([ts, tf[-1:]]))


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
