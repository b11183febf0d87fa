"""Training data for :func:`dqjax.tune.fit`: estimates and ground truths matched by time.

A real estimate and its ground truth have their own timestamps, rates and lengths (EuRoC:
20 Hz estimates, 200 Hz motion capture). :func:`match` pairs every estimate sample with the
*nearest* ground-truth sample within a tolerance (no interpolation: the ground truth is the
denser stream, so its nearest sample is within half its period, and no pose is made up);
estimate samples without a partner are smoothed with the rest but do not enter the loss.

A :class:`Run` is one batch the loss sees: the estimates ``Q`` ``(B, N, 8)`` (all of them
smoothed), their timestamps, the indices ``idx`` ``(M,)`` of the matched samples and the
ground truth ``truth`` ``(B, M, 8)`` at them, and for relative errors the index pairs of every
delta (in frames of the matched samples, or in seconds).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

__all__ = ["Run", "match", "pairs", "runs_from", "MATCH_TOL"]

MATCH_TOL = 0.01  # seconds: evo's default (its nearest-time association), so figures agree
"""Seconds: an estimate sample matches the nearest ground-truth sample this close (evo's
default association, so that the figures agree with evo's)."""


class Run(NamedTuple):
    """One batch of training trajectories (module doc). ``t`` is ``None`` without
    timestamps; ``pairs`` maps a delta's name (``"1 frames"``, ``"1.0 s"``) to the index
    arrays ``(i, j)`` into the matched samples."""

    Q: np.ndarray
    t: np.ndarray | None
    idx: np.ndarray
    truth: np.ndarray
    pairs: dict[str, tuple[np.ndarray, np.ndarray]]


def match(
    t_est: np.ndarray, t_truth: np.ndarray, tol: float = MATCH_TOL
) -> tuple[np.ndarray, np.ndarray]:
    """Indices ``(i_est, i_truth)`` pairing each estimate time with the nearest ground-truth
    time within ``tol`` seconds (estimate samples without one are left out). Both time
    arrays must be non-decreasing."""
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
    with times ``t`` ``(m,)``: ``frames`` (``j = i + d``) and ``seconds`` (``j`` the sample
    nearest to ``t_i + d``, pairs more than a tenth of ``d`` off are left out)."""
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for d in frames:
        d = int(d)
        if d < 1:
            raise ValueError(f"fit: an RPE delta in frames must be >= 1, got {d}")
        if m > d:
            out[f"{d} frames"] = (np.arange(m - d), np.arange(d, m))
    for d in seconds:
        if t is None:
            raise ValueError("fit: RPE deltas in seconds need timestamps")
        if not d > 0:
            raise ValueError(f"fit: an RPE delta in seconds must be positive, got {d}")
        i = np.arange(m)
        j = np.clip(np.searchsorted(t, t + d), 0, m - 1)
        ok = (np.abs(t[j] - t - d) <= 0.1 * d) & (j > i)
        if ok.any():
            out[f"{d} s"] = (i[ok], j[ok])
    if not out:
        raise ValueError(f"fit: no RPE pairs: {m} matched samples are too few for the deltas")
    return out


def _trajectory(x: Any, what: str, k: int) -> tuple[np.ndarray, np.ndarray]:
    """A ``(t, Q)`` pair (or an object with ``.t`` and ``.Q``, as the io readers return)."""
    if hasattr(x, "t") and hasattr(x, "Q"):
        t, Q = x.t, x.Q
    else:
        try:
            t, Q = x
        except (TypeError, ValueError):
            raise TypeError(
                f"fit: {what} {k} must be a (t, Q) pair or a PoseFile, got {type(x)!r}"
            ) from None
    t, Q = np.asarray(t, np.float64), np.asarray(Q)
    if Q.ndim != 2 or Q.shape[-1] != 8 or t.shape != (len(Q),):
        raise ValueError(f"fit: {what} {k} needs t (N,) and Q (N, 8), got {t.shape}, {Q.shape}")
    return t, Q


def runs_from(
    estimates: Sequence[Any],
    truths: Sequence[Any],
    tol: float = MATCH_TOL,
    frames: Sequence[int] = (1,),
    seconds: Sequence[float] = (),
) -> list[Run]:
    """One :class:`Run` per estimate/ground-truth pair (matched by position in the two
    lists), matched by time (:func:`match`)."""
    if len(estimates) != len(truths):
        raise ValueError(
            f"fit: {len(estimates)} estimates but {len(truths)} ground truths (one each)"
        )
    if not estimates:
        raise ValueError("fit: no training trajectories")
    runs = []
    for k, (e, g) in enumerate(zip(estimates, truths, strict=True)):
        te, Qe = _trajectory(e, "estimate", k)
        tg, Qg = _trajectory(g, "ground truth", k)
        ie, ig = match(te, tg, tol)
        if len(ie) < 3:
            raise ValueError(
                f"fit: estimate {k} has {len(ie)} samples within {tol} s of a ground-truth "
                f"sample (times {te[0]:.3f}..{te[-1]:.3f} vs {tg[0]:.3f}..{tg[-1]:.3f})"
            )
        runs.append(
            Run(Qe[None], te[None], ie, Qg[ig][None], pairs(te[ie], len(ie), frames, seconds))
        )
    return runs
