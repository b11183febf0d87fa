"""What the default filter (:class:`~dqjax.filters.Auto`) decides for one block from its
evidence (:mod:`dqjax.chooser.risk`), and the record of that decision, :class:`BlockChoice`
(one block: rotation or translation); :class:`dqjax.filters.Choice` holds both with the
:class:`~dqjax.filters.Loess` that applies them. NumPy only."""

from __future__ import annotations

import os
import sys
import warnings
from typing import NamedTuple

import numpy as np

from .risk import Evidence

__all__ = ["BlockChoice", "decide", "slow", "say_slow", "WEAK", "MIN_RATE"]

WEAK = 0.25
"""A standard error of the predicted RPE ratio at least this large is weak evidence: the
choice's reason says "not enough evidence" where the block is left as it is, and gives the
bound it smoothed on ("at most ...") where it is smoothed."""


class BlockChoice(NamedTuple):
    """What :class:`Auto` chose for one block: ``smoothed`` (or left as it is), the
    ``degree`` and ``bandwidth`` (the kernel half-width, seconds, or samples without
    timestamps), ``noise`` (the RMS noise of the increments, radians or length units per
    step), ``reason`` (in words), and the evidence: each candidate's ``degrees``,
    ``bandwidths``, ``scores`` (the predicted one-frame RPE ratio to the raw, over the noise
    models weighted by their Akaike criterion; ``nan`` where the sampling cannot score it)
    and their standard errors ``se``; ``gamma`` the increments' noise autocovariance at lags
    ``0 .. 4`` (:class:`~dqjax.chooser.risk.Evidence`), the noise behind the covariance of
    the smoothed poses (:mod:`dqjax.filters.covariance`)."""

    smoothed: bool
    degree: int
    bandwidth: float
    noise: float
    reason: str
    degrees: np.ndarray
    bandwidths: np.ndarray
    scores: np.ndarray
    se: np.ndarray
    gamma: np.ndarray | None = None


def _least_biased(ev: Evidence, b: int) -> int:
    """The candidate of the highest degree (least bias: a local quadratic follows a turn or
    an acceleration that a line cuts) among those whose predicted ratio is within one
    standard error of the best ``b``'s, and of those the best predicted: the
    one-standard-error rule (Breiman et al. 1984), toward the fit that least needs the
    prediction's reading of the motion."""
    within = np.flatnonzero(ev.ratios <= ev.ratios[b] + ev.se[b])
    degs = np.asarray([ev.candidates[j][0] for j in within])
    top = within[degs == degs.max()]
    return int(top[np.argmin(ev.ratios[top])])


def decide(ev: Evidence, step: float, gain: float, max_lag1: float | None = None) -> BlockChoice:
    """One block's choice from its :class:`~dqjax.chooser.risk.Evidence` (half-widths in
    steps of ``step`` seconds): the candidate of least predicted one-frame RPE (of least
    leave-one-out pose error where the poses' noise is white), smoothed where the least
    predicted RPE ratio plus its standard error is at most ``1 - gain`` and the lag-one
    correlation of the increments' noise at most ``max_lag1`` (``None``: any)."""
    degs = np.asarray([d for d, _ in ev.candidates])
    bws = np.asarray([h * step for _, h in ev.candidates])

    def record(on: bool, i: int, why: str) -> BlockChoice:
        return BlockChoice(on, int(degs[i]), float(bws[i]), ev.noise, why, degs, bws, ev.ratios,
                           ev.se, ev.gamma)  # fmt: skip

    if ev.reason:
        return record(False, 0, ev.reason)
    b = int(np.nanargmin(ev.ratios))
    best, se = float(ev.ratios[b]), float(ev.se[b])
    if not (np.isfinite(se) and (se > 0 or best >= 1 - gain)):
        # no part of the sequence on its own scores the best (nan), or every part alike (0:
        # degenerate statistics, as of a few uneven updates): no evidence either way
        return record(False, b, f"not enough evidence: predicted one-frame RPE {best:.2f} of "
                                "the raw at best, its standard error unknown")  # fmt: skip
    white = ev.white and not np.isnan(ev.level).all()
    i = int(np.nanargmin(ev.level)) if white else _least_biased(ev, b)
    said = f"predicted one-frame RPE {best:.2f} +- {se:.2f} of the raw at best"
    if best + se > 1 - gain:
        weak = se >= WEAK  # a standard error of that size: the prediction says little
        return record(False, b, f"not enough evidence: {said}" if weak else
                      f"{said}: not below {1 - gain:.2f}")  # fmt: skip
    if max_lag1 is not None and not ev.lag1 <= max_lag1:
        return record(False, b, f"{said}, but the noise is correlated from one step to the "
                                f"next ({ev.lag1:.2f}), as true motion is")  # fmt: skip
    if se >= WEAK:  # smoothed on its bound, not on a ratio that looks like a promise
        said = (f"weak evidence: predicted one-frame RPE at most {best + se:.2f} of the raw "
                f"({best:.2f} +- {se:.2f})")  # fmt: skip
    if white:
        return record(True, i, f"{said}; white noise: the least leave-one-out pose error")
    return record(True, i, said)


MIN_RATE = 15.0
"""Hz: the lowest median sampling rate of a timed sequence that the default smooths
(``Auto(min_rate=)``): the rates its choice was checked at on real estimates with their
ground truth (20-31 Hz). Below it the evidence reads a coarsely sampled motion as noise
(benchmarks/README, ``noise_level.py``: 17-32x the truth's noise at 5 Hz) and the choice made
real 10 Hz and 5 Hz estimates up to 1.7x and 4x worse: where the motion changes within a few
samples, no second-order statistic tells it from an estimator's correlated noise."""


def _slow_reason(step: float, min_rate: float, remedy: bool) -> str:
    why = (f"sampled at {1.0 / step:.3g} Hz, below the {min_rate:g} Hz the default's choice "
           "is checked at")  # fmt: skip
    if not remedy:
        return why
    return (why + " (at lower rates it reads motion as noise and smooths too much); give a "
            "filter to smooth it (Loess(bandwidth=...); dqjax smooth --filter loess --bandwidth "
            "S), or Auto(min_rate=None) to choose at this rate")  # fmt: skip


def slow(blocks: list[BlockChoice], step: float, min_rate: float | None) -> list[BlockChoice]:
    """``blocks`` of a timed sequence of median step ``step`` seconds, each one that would
    be smoothed left as it is where the rate is below ``min_rate`` Hz (``None``: any
    rate)."""
    if min_rate is None or not step * min_rate > 1.0 + 1e-9:
        return blocks
    why = _slow_reason(step, min_rate, remedy=False)
    return [b._replace(smoothed=False, reason=why) if b.smoothed else b for b in blocks]


def say_slow(rates: list[float], n: int, min_rate: float | None) -> None:
    """One warning for the trajectories (their ``rates``, Hz, of the ``n`` chosen for) that
    :func:`slow` left as they are."""
    if rates:
        which = "it" if n == 1 else f"{len(rates)} of its {n} trajectories"
        warnings.warn(f"dqjax: the default filter left {which} as it is: "
                      + _slow_reason(1.0 / min(rates), float(min_rate), remedy=True),
                      stacklevel=_outside())  # fmt: skip


def _outside() -> int:
    """The ``stacklevel`` of the first caller of :func:`say_slow` outside the package (the
    user's line, whichever entry point led here)."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep
    k, f = 2, sys._getframe(2)  # 2: say_slow's caller
    while f is not None and os.path.abspath(f.f_code.co_filename).startswith(root):
        k, f = k + 1, f.f_back
    return k
