"""Where tuning starts when the ground truth is at hand (``dqjax tune``): each block
(rotation, translation) decided from the truth, not from the data-only choice.

:func:`from_truth` smooths the training estimates with a grid of fixed
:class:`~dqjax.filters.Loess` filters, one block at a time (the other left as it is): kernel
half-widths of :data:`HALFWIDTHS` median time steps, degree 1 or 2, split space. A block's
score is its relative pose error over one frame and over one second (the ``"rpe"`` loss's
terms, each as a ratio to the raw estimate's), averaged over the runs; the block starts at
the best candidate where that beats the raw estimate, and is left as it is (blend 0)
otherwise. Starting from the data-only choice instead inherits its mistakes: a block it
leaves alone stays alone, and one it smooths too little starts far from the optimum.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from ..filters import Loess, Seconds
from ..smoothing import smooth
from ..tools import metrics
from .runs import MATCH_TOL

__all__ = ["HALFWIDTHS", "BlockStart", "best_of_grid", "from_truth"]

HALFWIDTHS = (1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0)
"""The kernel half-widths (median steps) a truth-chosen start is picked from."""


class BlockStart(NamedTuple):
    """One block's start: ``smoothed`` (or left as it is), the ``degree``, the kernel
    ``halfwidth`` in median steps and ``bandwidth`` in seconds, and its ``score`` (the mean
    RPE ratio to the raw estimate; 1 where left alone)."""

    smoothed: bool
    degree: int
    halfwidth: float
    bandwidth: float
    score: float

    def __str__(self) -> str:
        if not self.smoothed:
            return "left as it is (no candidate beat the raw estimate)"
        return (
            f"degree {self.degree}, half-width {self.halfwidth:g} steps "
            f"({self.bandwidth:.3g} s), RPE {self.score:.3f} of the raw"
        )


def _score(est: Sequence[Any], ref: Sequence[Any], raw: list, filt: Loess, cols, tol: float):
    """The mean over the runs of the figures ``cols`` (indices into
    :class:`~dqjax.tools.metrics.Figures`) as ratios to the raw estimate's."""
    ratios = []
    for e, g, r in zip(est, ref, raw, strict=True):
        out = np.asarray(smooth(e.Q, filt, timestamps=e.t))
        f = metrics.evaluate(e.t, out, g.t, g.Q, tol)
        ratios += [f[c] / r[c] for c in cols if np.isfinite(f[c]) and r[c] > 0]
    return float(np.mean(ratios))


def best_of_grid(
    est: Sequence[Any],
    ref: Sequence[Any],
    block: int,
    cols: Sequence[int],
    *,
    halfwidths: Sequence[float] = HALFWIDTHS,
    degrees: Sequence[int] = (1, 2),
    tol: float = MATCH_TOL,
) -> BlockStart:
    """The best fixed split-space :class:`~dqjax.filters.Loess` for ``block`` (0: rotation,
    1: translation; the other left as it is) on the runs, by the mean ratio of the figures
    ``cols`` (:class:`~dqjax.tools.metrics.Figures` indices) to the raw estimates'; the
    block left alone (score 1) where no candidate beats the raw estimate."""
    step = float(np.median(np.concatenate([np.diff(np.asarray(e.t)) for e in est])))
    raw = [metrics.evaluate(e.t, e.Q, g.t, g.Q, tol) for e, g in zip(est, ref, strict=True)]
    widest = max(halfwidths)  # one gathered window (one kernel) for every half-width
    blend = (1.0, 0.0) if block == 0 else (0.0, 1.0)
    best = BlockStart(False, 2, float(halfwidths[0]), halfwidths[0] * step, 1.0)
    for degree in degrees:
        for h in halfwidths:
            window = Seconds.reaching(h * step, 1.0, margin=1, widest=widest)
            f = Loess(window, degree=degree, space="split", blend=blend)
            s = _score(est, ref, raw, f, cols, tol)
            if s < best.score:
                best = BlockStart(True, degree, float(h), h * step, s)
    return best


def from_truth(
    est: Sequence[Any],
    ref: Sequence[Any],
    *,
    halfwidths: Sequence[float] = HALFWIDTHS,
    degrees: Sequence[int] = (1, 2),
    tol: float = MATCH_TOL,
) -> tuple[Loess, tuple[BlockStart, BlockStart]]:
    """The starting :class:`~dqjax.filters.Loess` for :func:`dqjax.tune.fit` on the runs
    ``est`` and ``ref`` (each with ``t`` seconds and ``Q`` ``(N, 8)``, as
    :func:`dqjax.io.read` gives), and each block's :class:`BlockStart` (module doc). Its
    window gathers 1.5 times the widest chosen half-width, so that tuning can widen it."""
    if not est or len(est) != len(ref):
        raise ValueError("tune.start.from_truth: give one ground truth per estimate")
    for e in est:
        if e.t is None:
            raise ValueError("tune.start.from_truth: the estimates need timestamps")
    kw = dict(halfwidths=halfwidths, degrees=degrees, tol=tol)
    # the "rpe" loss's terms of each block: one frame and one second (Figures' indices)
    rot = best_of_grid(est, ref, 0, (2, 4), **kw)
    tr = best_of_grid(est, ref, 1, (1, 3), **kw)
    # the window gathers 1.5 times the widest smoothed half-width and a pose (in samples)
    widest = max([b.halfwidth for b in (rot, tr) if b.smoothed], default=4)
    window = Seconds.reaching((rot.bandwidth, tr.bandwidth), 1.0, 1.5, (4, 36), margin=1,
                              widest=widest)  # fmt: skip
    start = Loess(
        window,
        degree=(rot.degree, tr.degree),
        space="split",
        blend=(float(rot.smoothed), float(tr.smoothed)),
    )
    return start, (rot, tr)
