"""Small synthetic trajectories for the filter tests, built in float64 NumPy (the
closed-form exponential and product below, not dqjax's: an input costs no compilation and
does not depend on the code under test; ``test_dualquat`` checks the two agree)."""

from __future__ import annotations

import numpy as np

from dqjax.tools.io import PoseFile


def _qmul(p, q):
    """Hamilton products of quaternions ``(..., 4)``."""
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def mul(P, Q):
    """Products of dual quaternions ``(..., 8)`` (broadcast), ``[r | s]``."""
    P, Q = np.broadcast_arrays(np.asarray(P, np.float64), np.asarray(Q, np.float64))
    return np.concatenate(
        [
            _qmul(P[..., :4], Q[..., :4]),
            _qmul(P[..., :4], Q[..., 4:]) + _qmul(P[..., 4:], Q[..., :4]),
        ],
        axis=-1,
    )


def exp(xi):
    """``exp`` of the pure dual quaternions ``(0, a | 0, b)``, ``xi = [a | b]`` ``(..., 6)``:
    the quaternion exponential ``(cos |a|, sinc |a| a)`` and, as the dual part, its
    derivative at ``a`` along ``b`` (``epsilon^2 = 0``); series below ``|a| = 1e-3``."""
    xi = np.asarray(xi, np.float64)
    a, b = xi[..., :3], xi[..., 3:]
    th = np.linalg.norm(a, axis=-1, keepdims=True)
    small = th < 1e-3
    ts = np.where(small, 1.0, th)
    sinc = np.where(small, 1 - th**2 / 6 + th**4 / 120, np.sin(ts) / ts)
    c2 = np.where(small, -1 / 3 + th**2 / 30, (ts * np.cos(ts) - np.sin(ts)) / ts**3)
    ab = np.sum(a * b, axis=-1, keepdims=True)
    r = np.concatenate([np.cos(th), sinc * a], axis=-1)
    s = np.concatenate([-sinc * ab, sinc * b + c2 * ab * a], axis=-1)
    return np.concatenate([r, s], axis=-1)


def geodesic(N, step, start=None):
    """A constant-twist screw motion: ``G exp(k step)``, k = 0..N-1 (a geodesic)."""
    k = np.arange(N)[:, None]
    Q = exp(k * np.asarray(step)[None])
    if start is not None:
        Q = mul(start, Q)
    return Q


def curved(rng, N, noise=0.005, speed=0.05):
    """A smooth curved motion (rotation and translation change direction) plus tangent noise."""
    t = np.arange(N)[:, None] * speed
    xi = np.concatenate(
        [0.8 * np.sin(t), 0.5 * t, 0.3 * np.cos(2 * t), 2 * t, np.sin(t) + t, 0.2 * t**2],
        axis=1,
    )
    Q = exp(xi)
    if noise:
        Q = mul(Q, exp(noise * rng.normal(size=(N, 6))))
    return Q


def truth_and_noisy(rng, N, noise=0.01, speed=0.05):
    clean = curved(rng, N, noise=0.0, speed=speed)
    return clean, mul(clean, exp(noise * rng.normal(size=(N, 6))))


def timed_runs(rng, lengths=(40, 33), rate=20.0):
    """Estimates at ``rate`` with their own world frame (a rigid offset) and ground truths at
    three times the rate, with their own timestamps and lengths."""
    est, gt = [], []
    for k, n in enumerate(lengths):
        tg = 0.3 * k + np.arange(3 * n + 6) / (3 * rate)
        truth = curved(rng, len(tg), noise=0.0, speed=0.05 / 3)
        te = tg[3:-3:3] + rng.uniform(-5e-4, 5e-4, n)
        G = exp(np.array([0.1, 0.0, -0.2, 0.5, 0.2, 0.0]) * (k + 1))
        noisy = mul(G, mul(truth[3:-3:3], exp(0.01 * rng.normal(size=(n, 6)))))
        est.append((te, noisy))
        gt.append(PoseFile(tg, truth))
    return est, gt
