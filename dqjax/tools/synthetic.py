"""The paper's synthetic protocol (Sec. 5.1): smooth spline trajectories, noise and outliers.

Five knots with random unit axes, angles in ``[0, 2 pi]`` and translations in ``[0, 1]^3`` are
joined by cubic splines through the axes, the angles and the translations (each knot
``knot_spacing`` samples apart), sampled at every integer time. Noise: uniform in
``[-noise, noise]`` on the angle, on each axis component (then renormalised) and on each
translation component; a fraction ``outlier_rate`` of the samples gets extra uniform noise of
``outlier_noise`` on all three. docs/paper.md records what the paper leaves open (the sampling
density and how the axis noise is applied); these are the choices made here.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import numpy as np

from ..geometry import algebra
from ..geometry.components import stack, unstack

__all__ = ["Trajectory", "paper_trajectory", "paper_batch", "perturb", "axis_angle_to_dq"]


class Trajectory(NamedTuple):
    """``truth`` and ``noisy`` ``(N, 8)`` float64 poses, ``t`` ``(N,)`` seconds, and the
    boolean ``outliers`` mask ``(N,)``."""

    truth: np.ndarray
    noisy: np.ndarray
    t: np.ndarray
    outliers: np.ndarray


def axis_angle_to_dq(axis: np.ndarray, angle: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """Poses ``(N, 8)`` from axes ``(N, 3)`` (normalised here), angles ``(N,)`` and
    translations ``(N, 3)``; in JAX's default float type, as :mod:`dqjax.geometry` would
    return them (computed in NumPy: no eager program per shape)."""
    return _from_rt(_axis_angle(axis, angle), trans).astype(_default_float())


def _default_float() -> np.dtype:
    """JAX's default float type (float32, or float64 with ``jax_enable_x64``)."""
    return np.dtype(jax.dtypes.canonicalize_dtype(np.float64))


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(N, 4)`` of ``angle`` about ``axis`` (normalised here), NumPy."""
    axis = np.asarray(axis, np.float64)
    half = np.asarray(angle, np.float64)[..., None] / 2
    u = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    return np.concatenate([np.cos(half), np.sin(half) * u], axis=-1)


def _from_rt(r: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Poses ``(N, 8)`` from unit quaternions and translations (:mod:`~dqjax.geometry.algebra`
    on NumPy components)."""
    return stack(algebra.from_rt_c(unstack(np.asarray(r)), unstack(np.asarray(t, np.float64))))


def paper_trajectory(
    seed: int | np.random.Generator = 0,
    n: int = 500,
    knots: int = 5,
    noise: float = 0.02,
    outlier_rate: float = 0.05,
    outlier_noise: float = 0.2,
    rate_hz: float = 30.0,
) -> Trajectory:
    """One trajectory of the paper's synthetic protocol with ``n`` samples at ``rate_hz``."""
    rng = np.random.default_rng(seed)
    kt = np.linspace(0, n - 1, knots)
    axes = rng.normal(size=(knots, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    # keep consecutive knot axes in one hemisphere so the spline does not pass through 0
    for k in range(1, knots):
        if axes[k] @ axes[k - 1] < 0:
            axes[k] = -axes[k]
    angles = rng.uniform(0, 2 * np.pi, knots)
    trans = rng.uniform(0, 1, (knots, 3))
    s = np.arange(n, dtype=np.float64)
    from scipy.interpolate import CubicSpline  # here: `import dqjax` stays light

    ax = CubicSpline(kt, axes)(s)
    ax /= np.linalg.norm(ax, axis=1, keepdims=True)
    an = CubicSpline(kt, angles)(s)
    tr = CubicSpline(kt, trans)(s)
    truth = axis_angle_to_dq(ax, an, tr)

    def jitter(scale: float, mask: np.ndarray | None = None):
        m = np.ones(n, bool) if mask is None else mask
        da = rng.uniform(-scale, scale, n) * m
        dx = rng.uniform(-scale, scale, (n, 3)) * m[:, None]
        dt = rng.uniform(-scale, scale, (n, 3)) * m[:, None]
        return da, dx, dt

    da, dx, dt = jitter(noise)
    outliers = rng.uniform(size=n) < outlier_rate
    oa, ox, ot = jitter(outlier_noise, outliers)
    noisy = axis_angle_to_dq(ax + dx + ox, an + da + oa, tr + dt + ot)
    flip = np.sum(noisy[..., :4] * truth[..., :4], axis=-1, keepdims=True) < 0
    noisy = np.where(flip, -noisy, noisy)  # dualquat.align, in NumPy
    return Trajectory(truth, noisy, s / rate_hz, outliers)


def paper_batch(seeds, **kw) -> Trajectory:
    """Several trajectories stacked on a leading axis: fields ``(B, N, ...)``."""
    trajs = [paper_trajectory(s, **kw) for s in seeds]
    return Trajectory(*(np.stack(f) for f in zip(*trajs, strict=True)))


def perturb(
    Q: np.ndarray,
    t: np.ndarray | None = None,
    factor: float = 3.0,
    outlier_rate: float = 0.05,
    outlier_factor: float = 10.0,
    seed: int | np.random.Generator = 0,
) -> Trajectory:
    """The paper's noise model on a given trajectory ``Q`` ``(N, 8)`` (a real ground truth,
    say): each pose is turned about a random axis by an angle uniform in ``[-a, a]`` and moved
    by a vector uniform in ``[-d, d]^3``, where ``a`` and ``d`` are ``factor`` times the median
    rotation and translation step of ``Q`` (so the noise means the same at any rate or unit);
    a fraction ``outlier_rate`` gets ``outlier_factor`` times both amplitudes. ``t`` (seconds;
    default: sample indices) is passed through. Returns a :class:`Trajectory` (float64)."""
    Q = np.asarray(Q, np.float64)
    if Q.ndim != 2 or Q.shape[-1] != 8 or len(Q) < 2:
        raise ValueError(f"synthetic.perturb: Q must be (N >= 2, 8), got {Q.shape}")
    rng = np.random.default_rng(seed)
    n = len(Q)
    ang_step, dist_step = algebra.distance(Q[1:], Q[:-1])
    rot_amp, trans_amp = factor * np.median(ang_step), factor * np.median(dist_step)
    outliers = rng.uniform(size=n) < outlier_rate
    amp = np.where(outliers, outlier_factor, 1.0)
    ax = rng.normal(size=(n, 3))
    ang = rng.uniform(-rot_amp, rot_amp, n) * amp
    dt = rng.uniform(-trans_amp, trans_amp, (n, 3)) * amp[:, None]
    c = unstack(Q)
    r2 = stack(algebra.qmul_c(c[:4], unstack(_axis_angle(ax, ang))))
    noisy = _from_rt(r2, stack(algebra.translation_c(c)) + dt).astype(_default_float())
    times = np.arange(n, dtype=np.float64) if t is None else np.asarray(t, np.float64)
    return Trajectory(Q, noisy, times, outliers)
