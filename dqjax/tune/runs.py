"""Training data for :func:`dqjax.tune.fit`: estimates and ground truths matched by time.

A real estimate and its ground truth have their own timestamps, rates and lengths (EuRoC:
20 Hz estimates, 200 Hz motion capture). :func:`~dqjax.geometry.align.match` pairs every
estimate sample with the *nearest* ground-truth sample within a tolerance; estimate samples
without a partner are smoothed with the rest but do not enter the loss.

A :class:`Run` is one batch the loss sees: the estimates ``Q`` ``(B, N, 8)`` (all of them
smoothed), their timestamps, the indices ``idx`` ``(M,)`` of the matched samples and the
ground truth ``ref`` ``(B, M, 8)`` at them, and for relative errors the index pairs of every
delta (in frames of the matched samples, or in seconds).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..geometry.align import MATCH_TOL, match, pairs

__all__ = ["Run", "Pack", "packs", "match", "pairs", "runs_from", "MATCH_TOL"]
# match, pairs: from geometry.align


class Run(NamedTuple):
    """One batch of training trajectories (module doc). ``t`` is ``None`` without
    timestamps; ``pairs`` maps a delta's name (``"1 frames"``, ``"1.0 s"``) to the index
    arrays ``(i, j)`` into the matched samples."""

    Q: np.ndarray
    t: np.ndarray | None
    idx: np.ndarray
    ref: np.ndarray
    pairs: dict[str, tuple[np.ndarray, np.ndarray]]


class Pack(NamedTuple):
    """Single-trajectory :class:`Run` s of one length bucket as one padded batch, smoothed
    in one call (``smooth(Q, timestamps=t, lengths=lengths)``): ``Q`` ``(B, N, 8)``, ``t``
    ``(B, N)`` offsets from each trajectory's first sample (or ``None``), ``lengths``
    ``(B,)`` and ``members``, the index of each row's run in the list."""

    Q: np.ndarray
    t: np.ndarray | None
    lengths: np.ndarray
    members: tuple[int, ...]


def packs(runs: Sequence[Run]) -> list[Pack]:
    """The runs (one trajectory each) in padded batches, one per length bucket
    (:func:`dqjax.fleet.buckets`), each trajectory's padding its last pose."""
    from ..fleet import buckets

    out = []
    for idx in buckets([r.Q.shape[-2] for r in runs]):
        n = max(runs[i].Q.shape[-2] for i in idx)
        lengths = np.asarray([runs[i].Q.shape[-2] for i in idx], np.int32)
        Q = np.stack([np.pad(runs[i].Q[0], ((0, n - k), (0, 0)), mode="edge")
                      for i, k in zip(idx, lengths, strict=True)])  # fmt: skip
        t = None
        if runs[idx[0]].t is not None:
            t = np.stack([np.pad(runs[i].t[0] - runs[i].t[0, 0], (0, n - k), mode="edge")
                          for i, k in zip(idx, lengths, strict=True)])  # fmt: skip
        out.append(Pack(Q, t, lengths, tuple(idx)))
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
    est: Sequence[Any],
    ref: Sequence[Any],
    tol: float = MATCH_TOL,
    frames: Sequence[int] = (1,),
    seconds: Sequence[float] = (),
) -> list[Run]:
    """One :class:`Run` per estimate/ground-truth pair (matched by position in the two
    lists), matched by time (:func:`match`)."""
    if len(est) != len(ref):
        raise ValueError(f"fit: {len(est)} estimates but {len(ref)} ground truths (one each)")
    if not est:
        raise ValueError("fit: no training trajectories")
    runs = []
    for k, (e, g) in enumerate(zip(est, ref, strict=True)):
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
