"""Small synthetic trajectories for the filter tests (float64 NumPy, via dqjax's exp only
to build inputs; the oracles never use dqjax)."""

from __future__ import annotations

import numpy as np

from dqjax import dualquat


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
