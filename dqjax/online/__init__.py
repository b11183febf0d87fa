"""Online smoothing: a fixed-lag smoother for a live pose stream (:class:`Stream`,
:mod:`dqjax.online.stream`), and the default's choice for it as the poses come
(:mod:`dqjax.online.default`)."""

from __future__ import annotations

from .default import HISTORY, WARMUP, Default
from .stream import CLOCK, Out, State, Stream, rebase

__all__ = ["Stream", "State", "Out", "Default", "rebase", "CLOCK", "WARMUP", "HISTORY"]
