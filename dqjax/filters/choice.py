"""What the default filter (:class:`~dqjax.filters.Auto`) decides for one trajectory, from
the leave-one-out errors of its candidate bandwidths, and the record of that decision:
:class:`BlockChoice` (one block: rotation or translation) and :class:`Choice` (both, with
the :class:`~dqjax.filters.Loess` that applies them). The method and its reasons are in
:mod:`dqjax.filters.auto`; this module is NumPy only."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .loess import Loess

__all__ = ["BlockChoice", "Choice", "scores", "decide"]


class BlockChoice(NamedTuple):
    """What :class:`Auto` chose for one block: ``smoothed`` (or left as it is),
    ``bandwidth`` (the kernel half-width, seconds, or samples without timestamps),
    ``noise`` (the RMS leave-one-out error at the best half-width: radians or length
    units), ``reason`` (in words), and the evidence: ``bandwidths`` and their ``scores``
    (mean squared leave-one-out error) and standard errors ``se``."""

    smoothed: bool
    bandwidth: float
    noise: float
    reason: str
    bandwidths: np.ndarray
    scores: np.ndarray
    se: np.ndarray


class Choice(NamedTuple):
    """The choice for one trajectory: the :class:`Loess` ``filter`` that applies it, the
    ``rotation`` and ``translation`` :class:`BlockChoice`, and the median time ``step``."""

    filter: Loess
    rotation: BlockChoice
    translation: BlockChoice
    step: float

    def tunable(self, reach: float = 3.0) -> Loess:
        """The chosen filter as a starting point for :func:`dqjax.tune.fit`: the same
        bandwidths and blend, gathering ``reach`` times the wider bandwidth (9 to 41
        poses) so that the bandwidths can grow."""
        bw = float(np.max(np.asarray(self.filter.bandwidth)))
        half = int(np.clip(math.ceil(reach * bw / self.step), 4, 20))
        return self.filter.replace(max_window=2 * half + 1)

    def __str__(self) -> str:
        def one(name: str, b: BlockChoice, unit: str, k: float) -> str:
            what = f"smoothed, bandwidth {b.bandwidth:.3g}" if b.smoothed else "left as it is"
            return f"{name}: {what} ({b.reason}; apparent noise {b.noise * k:.3g} {unit})"

        return "; ".join(
            [
                one("rotation", self.rotation, "deg", 180 / math.pi),
                one("translation", self.translation, "units", 1.0),
            ]
        )


def _score(e2: np.ndarray, trim: float) -> tuple[float, float]:
    """Trimmed mean of squared errors and its standard error."""
    s = np.sort(e2)
    keep = s[: max(2, int(math.ceil((1 - trim) * len(s))))]
    return float(keep.mean()), float(keep.std(ddof=1) / math.sqrt(len(keep)))


def scores(errs: list[np.ndarray], trim: float) -> tuple[np.ndarray, np.ndarray]:
    """Scores and standard errors ``(2, K)`` from the squared errors of each block
    ``(K, N)``: the mean of each row with the largest ``trim`` fraction left out."""
    K = len(errs[0])
    out, ses = np.zeros((2, K)), np.zeros((2, K))
    for b in range(2):
        for k in range(K):
            out[b, k], ses[b, k] = _score(errs[b][k], trim)
    return out, ses


def decide(
    scores: np.ndarray,
    ses: np.ndarray,
    bws: np.ndarray,
    floors: tuple[float | None, float | None],
) -> tuple[list[BlockChoice], list[int]]:
    """Each block's choice from its scores ``(2, K)`` and standard errors at the
    bandwidths ``bws`` ``(K,)`` (rotation and translation ``floors``: radians and length
    units, or ``None``), and the chosen row of each."""
    blocks, rows = [], []
    for b in range(2):
        best = int(np.argmin(scores[b]))
        k = int(np.flatnonzero(scores[b] <= scores[b, best] + ses[b, best]).max())
        noise = math.sqrt(scores[b, best])
        # the evidence: the best half-width predicts better than the narrowest by 1 %
        if scores[b, 0] - scores[b, best] <= 0.01 * scores[b, 0]:
            smoothed, reason = False, "no benefit from averaging at any bandwidth"
        elif floors[b] is not None and noise < floors[b]:
            smoothed, reason = False, "apparent noise below the floor"
        else:
            smoothed, reason = True, "widest bandwidth within one standard error of the best"
        blocks.append(BlockChoice(smoothed, float(bws[k]), noise, reason, bws, scores[b], ses[b]))
        rows.append(k)
    return blocks, rows
