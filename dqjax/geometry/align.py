"""Matching an estimate to its ground truth and aligning it: the one home of both, below the
evaluation (:mod:`dqjax.tools.metrics`) and the learning (:mod:`dqjax.tune`), so that the two
cannot drift apart (they once had an alignment each).

- :func:`match`: each estimate sample paired with the *nearest* ground-truth sample within a
  tolerance, :data:`MATCH_TOL` (evo's default association; no interpolation: the ground
  truth is the denser stream, and no pose is made up). NumPy.
- :func:`pairs`: the index pairs of relative-error deltas, in frames or in seconds. NumPy.
- :func:`umeyama`: the least-squares rigid motion (or similarity) between two point sets
  (Umeyama 1991), over any array library (NumPy, or JAX and its tracers: the losses hold it
  fixed under differentiation).

Nothing here imports JAX: ``dqjax eval`` runs on NumPy alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .components import namespace

__all__ = ["MATCH_TOL", "match", "pairs", "umeyama"]

MATCH_TOL = 0.01
"""Seconds: an estimate sample matches the nearest ground-truth sample this close (evo's
default association, so that the figures agree with evo's)."""


def match(
    t_est: np.ndarray, t_truth: np.ndarray, tol: float = MATCH_TOL
) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(i_est, i_truth)`` pairing each estimate time (seconds, ``(N,)``) with the
    nearest ground-truth time (``(M,)``) within ``tol`` seconds; estimate samples without
    one are left out. Both time arrays must be non-decreasing."""
    t_est = np.asarray(t_est, np.float64)
    t_truth = np.asarray(t_truth, np.float64)
    if t_truth.ndim != 1 or t_est.ndim != 1 or len(t_truth) == 0:
        raise ValueError("match: need 1-D timestamps of the estimate and the ground truth")
    j = np.clip(np.searchsorted(t_truth, t_est), 1, max(len(t_truth) - 1, 1))
    j0 = np.maximum(j - 1, 0)
    j = np.where(np.abs(t_truth[j0] - t_est) <= np.abs(t_truth[j] - t_est), j0, j)
    ok = np.abs(t_truth[j] - t_est) <= tol
    return np.flatnonzero(ok), j[ok]


def pairs(
    t: np.ndarray | None, m: int, frames: Sequence[int] = (1,), seconds: Sequence[float] = ()
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The index pairs ``(i, j)`` of each relative-error delta over ``m`` matched samples
    with times ``t`` ``(m,)`` (seconds): ``frames`` (``j = i + d``) and ``seconds`` (``j``
    the sample nearest to ``t_i + d``; pairs more than a tenth of ``d`` off are left out).
    Keys: ``"1 frames"``, ``"1.0 s"``, ..."""
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for d in frames:
        d = int(d)
        if d < 1:
            raise ValueError(f"an RPE delta in frames must be >= 1, got {d}")
        if m > d:
            out[f"{d} frames"] = (np.arange(m - d), np.arange(d, m))
    for d in seconds:
        if t is None:
            raise ValueError("RPE deltas in seconds need timestamps")
        if not d > 0:
            raise ValueError(f"an RPE delta in seconds must be positive, got {d}")
        i = np.arange(m)
        j = np.clip(np.searchsorted(t, t + d), 0, m - 1)
        ok = (np.abs(t[j] - t - d) <= 0.1 * d) & (j > i)
        if ok.any():
            out[f"{d} s"] = (i[ok], j[ok])
    if not out:
        raise ValueError(f"no RPE pairs: {m} matched samples are too few for the deltas")
    return out


def umeyama(src: Any, dst: Any, scale: bool = False) -> tuple[Any, Any, Any]:
    """The scale ``s``, rotation ``R`` ``(3, 3)`` and translation ``c`` ``(3,)`` minimising
    ``sum_k |s R src_k + c - dst_k|^2`` over points ``(N, 3)`` (length units): rigid
    (``s = 1``), or a similarity with ``scale=True``. The reflection the SVD may give is
    turned into the nearest rotation. In the namespace of the arguments (NumPy or JAX)."""
    xp = namespace(src, dst)
    ms, md = xp.mean(src, axis=0), xp.mean(dst, axis=0)
    H = (dst - md).T @ (src - ms) / src.shape[0]
    U, D, Vt = xp.linalg.svd(H)
    flip = xp.where(xp.linalg.det(U) * xp.linalg.det(Vt) < 0, -1.0, 1.0)
    S = xp.stack([xp.ones_like(flip), xp.ones_like(flip), flip])
    R = (U * S) @ Vt
    if scale:
        var = xp.mean(xp.sum((src - ms) ** 2, axis=1))
        s = xp.where(var > 0, xp.sum(D * S) / xp.where(var > 0, var, 1.0), 1.0)
    else:
        s = xp.ones_like(flip)
    return s, R, md - s * (R @ ms)
