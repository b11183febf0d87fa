"""Matching an estimate to its ground truth and aligning it: the one home of both, below the
evaluation (:mod:`dqjax.tools.metrics`) and the learning (:mod:`dqjax.tune`), so that the two
cannot drift apart (they once had an alignment each).

- :func:`match`: each estimate sample paired with the *nearest* ground-truth sample within a
  tolerance, :data:`MATCH_TOL` (no interpolation: no pose is made up). The learning's
  association (:mod:`dqjax.tune`): every estimate sample that has a truth sample counts.
- :func:`associate`: evo's association (``evo.core.sync.associate_trajectories``): the
  samples of the trajectory with *fewer* samples, each paired with the nearest sample of the
  other within the tolerance, so that a dense estimate against a sparse reference does not
  count one reference sample many times. The evaluation's (:mod:`dqjax.tools.metrics`).
- :func:`pairs`: the index pairs of relative-error deltas, in frames or in seconds, every
  pair or evo's consecutive pairs; :func:`distance_pairs` the same for a travelled
  distance. NumPy.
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

__all__ = ["MATCH_TOL", "match", "associate", "pairs", "distance_pairs", "umeyama"]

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
    # side="right": among repeated truth times the last one, as evo's search takes
    j = np.clip(np.searchsorted(t_truth, t_est, side="right"), 1, max(len(t_truth) - 1, 1))
    j0 = np.maximum(j - 1, 0)
    j = np.where(np.abs(t_truth[j0] - t_est) <= np.abs(t_truth[j] - t_est), j0, j)
    ok = np.abs(t_truth[j] - t_est) <= tol
    return np.flatnonzero(ok), j[ok]


def associate(
    t_est: np.ndarray, t_ref: np.ndarray, tol: float = MATCH_TOL
) -> tuple[np.ndarray, np.ndarray]:
    """evo's association: indices ``(i_est, i_ref)`` of the samples of whichever of the two
    has fewer (the estimate where both have as many), each paired with the nearest sample
    of the other within ``tol`` seconds, in the order of the sparser one. Each sample of the
    sparser side is used at most once, so a 100 Hz estimate against a 30 Hz reference gives
    about as many pairs as the reference has samples (:func:`match` would give one per
    estimate sample, each reference sample counted several times). Both time arrays must be
    non-decreasing."""
    if len(np.asarray(t_est)) > len(np.asarray(t_ref)):
        i_ref, i_est = match(t_ref, t_est, tol)
        return i_est, i_ref
    return match(t_est, t_ref, tol)


def _chain(partner: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Consecutive pairs: from sample 0, each pair starts where the last one ended;
    ``partner[i]`` is the partner of ``i`` (``-1``: none there, the chain moves on by one)."""
    i, out, m = 0, [], len(partner)
    while i < m - 1:
        j = int(partner[i])
        if j > i:
            out.append((i, j))
            i = j
        else:
            i += 1
    a = np.asarray(out, np.int64).reshape(-1, 2)
    return a[:, 0], a[:, 1]


def pairs(
    t: np.ndarray | None,
    m: int,
    frames: Sequence[int] = (1,),
    seconds: Sequence[float] = (),
    consecutive: bool = False,
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The index pairs ``(i, j)`` of each relative-error delta over ``m`` matched samples
    with times ``t`` ``(m,)`` (seconds): ``frames`` (``j = i + d``) and ``seconds`` (``j``
    the first sample at or after ``t_i + d``; pairs more than a tenth of ``d`` off are left
    out).
    Every ``i`` (``consecutive=False``: the learning's losses, evo's ``--all_pairs``), or
    evo's consecutive pairs (``consecutive=True``: each pair starts where the last one ended,
    ``i = 0, d, 2d, ...`` in frames; evo's default). Keys: ``"1 frames"``, ``"1.0 s"``, ..."""
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for d in frames:
        d = int(d)
        if d < 1:
            raise ValueError(f"an RPE delta in frames must be >= 1, got {d}")
        if m > d:
            i = np.arange(0, m - d, d if consecutive else 1)
            out[f"{d} frames"] = (i, i + d)
    for d in seconds:
        if t is None:
            raise ValueError("RPE deltas in seconds need timestamps")
        if not d > 0:
            raise ValueError(f"an RPE delta in seconds must be positive, got {d}")
        t = np.asarray(t, np.float64)
        i = np.arange(m)
        j = np.clip(np.searchsorted(t, t + d), 0, m - 1)
        ok = (np.abs(t[j] - t - d) <= 0.1 * d) & (j > i)
        if consecutive:
            i, j = _chain(np.where(ok, j, -1))
            ok = np.ones(len(i), bool)
        if ok.any():
            out[f"{d} s"] = (i[ok], j[ok])
    if not out:
        raise ValueError(f"no RPE pairs: {m} matched samples are too few for the deltas")
    return out


def distance_pairs(
    p: np.ndarray, delta: float, consecutive: bool = True, tol: float = 0.1
) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs ``(i, j)`` of positions ``p`` ``(N, 3)`` a travelled distance ``delta``
    (length units) apart along ``p``'s path, as evo's ``--delta_unit m``: consecutive
    (default: from the first pose, the next pair starts where the path since the last one
    first reaches ``delta``), or every ``i`` with the ``j`` whose path from ``i`` is nearest
    to ``delta``, kept where it is within ``tol * delta`` (evo's ``--all_pairs``, its
    default relative tolerance 0.1)."""
    steps = np.linalg.norm(np.diff(np.asarray(p, np.float64), axis=0), axis=1)
    if consecutive:
        ids, path = [0], 0.0
        for k, s in enumerate(steps, start=1):
            path += float(s)
            if path >= delta:
                ids.append(k)
                path = 0.0
        return np.asarray(ids[:-1], np.int64), np.asarray(ids[1:], np.int64)
    D = np.concatenate([[0.0], np.cumsum(steps)])
    n = len(D)
    i = np.arange(n - 1)
    hi = np.clip(np.searchsorted(D, D[i] + delta), i + 1, n - 1)  # first D >= target
    lo = np.maximum(hi - 1, i + 1)
    lo = np.maximum(np.searchsorted(D, D[lo]), i + 1)  # the first of equal path lengths
    off_lo, off_hi = np.abs(D[lo] - D[i] - delta), np.abs(D[hi] - D[i] - delta)
    j = np.where(off_lo <= off_hi, lo, hi)  # the nearer; ties to the earlier, as argmin
    ok = np.minimum(off_lo, off_hi) <= tol * delta
    return i[ok], j[ok]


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
