"""Fleets: a list of trajectories of different lengths smoothed as a few padded batches
(:func:`smooth_many`), each batch one call of :func:`dqjax.smooth` with ``lengths=``."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from jaxtyping import ArrayLike, Float

from .engine import blocks
from .filters import Filter
from .smoothing import smooth

__all__ = ["smooth_many", "buckets"]


def buckets(ns: Sequence[int]) -> list[list[int]]:
    """The indices of trajectories of ``ns`` poses each, in length buckets (the block lengths
    of :func:`dqjax.engine.blocks.bucket`: powers of two up to 1,024, then multiples of
    1,024), so that padding a bucket to its longest costs at most as much again below 1,024
    poses and at most half as much again above; longest bucket first."""
    by: dict[int, list[int]] = {}
    for i, n in enumerate(ns):
        by.setdefault(blocks.bucket(int(n)) if n <= blocks.CHUNK else int(n), []).append(i)
    return [by[k] for k in sorted(by, reverse=True)]


def smooth_many(
    Qs: Sequence[Float[ArrayLike, "N 8"]],
    filt: Filter | None = None,
    *,
    timestamps: Sequence[Float[ArrayLike, " N"]] | None = None,
    report: bool = False,
    **kwargs: Any,
) -> list[Any] | tuple[list[Any], list[Any]]:
    """Smooth a list of trajectories ``Qs`` (each ``(N_i, 8)``, of any lengths) with ``filt``
    (``None``: the default, chosen for each trajectory); ``timestamps``: a list of ``(N_i,)``
    seconds, or ``None``. Returns the list of smoothed trajectories, each as
    ``smooth(Qs[i], filt, timestamps=timestamps[i])`` would (within rounding), and with
    ``report`` also the list of reports.

    The trajectories are padded into length buckets (:func:`buckets`) and each bucket is one
    padded call of :func:`dqjax.smooth` (``lengths=``): a few compiled programs and calls
    instead of one per trajectory. ``kwargs`` go to each call (``normalize``, ``unit_tol``,
    ``progress``...)."""
    if isinstance(Qs, np.ndarray) or not isinstance(Qs, Sequence):
        raise ValueError("smooth_many: Qs must be a list of (N_i, 8) trajectories")
    if timestamps is not None and len(timestamps) != len(Qs):
        raise ValueError(
            f"smooth_many: {len(Qs)} trajectories but {len(timestamps)} timestamp arrays"
        )
    arrs = []
    for i, q in enumerate(Qs):
        a = q if hasattr(q, "dtype") and hasattr(q, "shape") else np.asarray(q, np.float64)
        if a.ndim != 2 or a.shape[-1] != 8:
            raise ValueError(f"smooth_many: trajectory {i} must have shape (N, 8), got {a.shape}")
        arrs.append(a)
    out: list[Any] = [None] * len(arrs)
    reports: list[Any] = [None] * len(arrs)
    for idx in buckets([a.shape[0] for a in arrs]):
        n = max(arrs[i].shape[0] for i in idx)
        dtype = np.result_type(*[arrs[i].dtype for i in idx])
        Q = np.zeros((len(idx), n, 8), dtype)
        for k, i in enumerate(idx):
            Q[k, : arrs[i].shape[0]] = np.asarray(arrs[i])
        lengths = np.asarray([arrs[i].shape[0] for i in idx], np.int32)
        t = None
        if timestamps is not None:
            t = np.zeros((len(idx), n), np.float64)
            for k, i in enumerate(idx):
                ti = np.asarray(timestamps[i], np.float64)
                if ti.shape != (arrs[i].shape[0],):
                    raise ValueError(
                        f"smooth_many: timestamps {i} must have shape ({arrs[i].shape[0]},), "
                        f"got {ti.shape}"
                    )
                t[k, : len(ti)] = ti
        if not any(isinstance(arrs[i], np.ndarray) for i in idx):
            import jax.numpy as jnp

            Q = jnp.asarray(Q)
        res = smooth(Q, filt, timestamps=t, lengths=lengths, report=report, **kwargs)
        poses, rep = res if report else (res, None)
        for k, i in enumerate(idx):
            out[i] = poses[k, : lengths[k]]
            if report:
                reports[i] = rep[k] if isinstance(rep, list) else rep
    return (out, reports) if report else out
