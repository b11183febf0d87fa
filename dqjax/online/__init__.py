"""Online smoothing: a fixed-lag smoother for a live pose stream (:class:`Stream`,
:mod:`dqjax.online.stream`), and the default's choice for it as the poses come
(:mod:`dqjax.online.default`); a recording replayed as if live (:mod:`dqjax.online.replay`)."""

from __future__ import annotations

from .default import HISTORY, WARMUP, Default
from .replay import Local, replay
from .stream import CLOCK, DefaultStream, Out, State, Stream, rebase

__all__ = ["Stream", "DefaultStream", "State", "Out", "Default", "rebase", "replay", "Local",
           "CLOCK", "WARMUP", "HISTORY"]  # fmt: skip
