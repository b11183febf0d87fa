"""Small synthetic trajectories for the filter tests (float64 NumPy, via dqjax's exp only
to build inputs; the oracles never use dqjax)."""

from __future__ import annotations

import numpy as np

from dqjax import dualquat
from dqjax.tools.io import PoseFile


def geodesic(N, step, start=None):
    """A constant-twist screw motion: ``G exp(k step)``, k = 0..N-1 (a geodesic)."""
    k = np.arange(N)[:, None]
    Q = np.asarray(dualquat.exp(k * np.asarray(step)[None]))
    if start is not None:
        Q = np.asarray(dualquat.mul(start, Q))
    return Q


def curved(rng, N, noise=0.005, speed=0.05):
    """A smooth curved motion (rotation and translation change direction) plus tangent noise."""
    t = np.arange(N)[:, None] * speed
    xi = np.concatenate(
        [0.8 * np.sin(t), 0.5 * t, 0.3 * np.cos(2 * t), 2 * t, np.sin(t) + t, 0.2 * t**2],
        axis=1,
    )
    Q = np.asarray(dualquat.exp(xi))
    if noise:
        Q = np.asarray(dualquat.mul(Q, dualquat.exp(noise * rng.normal(size=(N, 6)))))
    return Q


def truth_and_noisy(rng, N, noise=0.01, speed=0.05):
    clean = curved(rng, N, noise=0.0, speed=speed)
    return clean, np.asarray(dualquat.mul(clean, dualquat.exp(noise * rng.normal(size=(N, 6)))))


def timed_runs(rng, lengths=(40, 33), rate=20.0):
    """Estimates at ``rate`` with their own world frame (a rigid offset) and ground truths at
    three times the rate, with their own timestamps and lengths."""
    est, gt = [], []
    for k, n in enumerate(lengths):
        tg = 0.3 * k + np.arange(3 * n + 6) / (3 * rate)
        truth = curved(rng, len(tg), noise=0.0, speed=0.05 / 3)
        te = tg[3:-3:3] + rng.uniform(-5e-4, 5e-4, n)
        G = np.asarray(dualquat.exp(np.array([0.1, 0.0, -0.2, 0.5, 0.2, 0.0]) * (k + 1)))
        noisy = np.asarray(
            dualquat.mul(
                G, dualquat.mul(truth[3:-3:3], dualquat.exp(0.01 * rng.normal(size=(n, 6))))
            )
        )
        est.append((te, noisy))
        gt.append(PoseFile(tg, truth))
    return est, gt
