"""Trajectory errors: per-pose rotation/translation errors, RMSE, rigid alignment, ATE/RPE.

Conventions follow the trajectory-evaluation tools people use: the absolute trajectory error
(ATE) compares positions after a rigid (Umeyama/Horn) alignment of the estimate to the
reference; the relative pose error (RPE) compares the motion over ``delta`` samples.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..geometry import dualquat, quat

__all__ = ["Errors", "pose_errors", "rmse", "umeyama", "ate", "rpe"]


class Errors(NamedTuple):
    """Root-mean-square rotation error (radians) and translation error (length unit)."""

    rotation: Array
    translation: Array


def pose_errors(
    est: Float[Array, "*b N 8"], ref: Float[Array, "*b N 8"]
) -> tuple[Float[Array, "*b N"], Float[Array, "*b N"]]:
    """Per-pose geodesic rotation angle (radians) and translation distance."""
    return dualquat.distance(est, ref)


def rmse(est: Float[Array, "*b N 8"], ref: Float[Array, "*b N 8"]) -> Errors:
    """RMSE of the rotation angle and of the translation error over all poses."""
    ang, dist = pose_errors(est, ref)
    return Errors(jnp.sqrt(jnp.mean(ang**2)), jnp.sqrt(jnp.mean(dist**2)))


def umeyama(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Rigid ``(4, 4)`` transform ``T`` minimising ``sum |T src_k - dst_k|^2`` (no scale)."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    ms, md = src.mean(0), dst.mean(0)
    H = (dst - md).T @ (src - ms) / len(src)
    U, _, Vt = np.linalg.svd(H)
    S = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[2, 2] = -1
    R = U @ S @ Vt
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = md - R @ ms
    return T


def ate(est: np.ndarray, ref: np.ndarray, align: bool = True) -> float:
    """Absolute trajectory error: RMSE of positions after rigid alignment of ``est``."""
    pe = np.asarray(dualquat.translation(jnp.asarray(est)))
    pr = np.asarray(dualquat.translation(jnp.asarray(ref)))
    if align:
        T = umeyama(pe, pr)
        pe = pe @ T[:3, :3].T + T[:3, 3]
    return float(np.sqrt(np.mean(np.sum((pe - pr) ** 2, axis=1))))


def rpe(est: np.ndarray, ref: np.ndarray, delta: int = 1) -> Errors:
    """Relative pose error over ``delta`` samples: RMSE of the rotation angle and translation
    of ``(ref_k^-1 ref_{k+d})^-1 (est_k^-1 est_{k+d})``."""
    est, ref = jnp.asarray(est), jnp.asarray(ref)
    de = dualquat.mul(dualquat.conj(est[:-delta]), est[delta:])
    dr = dualquat.mul(dualquat.conj(ref[:-delta]), ref[delta:])
    err = dualquat.mul(dualquat.conj(dr), de)
    ang = quat.angle(err[..., :4], dualquat.identity(dtype=err.dtype)[..., :4])
    tr = jnp.linalg.norm(dualquat.translation(err), axis=-1)
    return Errors(jnp.sqrt(jnp.mean(ang**2)), jnp.sqrt(jnp.mean(tr**2)))
