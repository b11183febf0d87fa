"""A recorded trajectory through a live stream (:func:`replay`): what a fixed-lag smoother
would have given, and when; and the local frame a stream runs in (:class:`Local`), for a
trajectory far from the origin on an epoch clock (``dqjax stream``, ``dqjax smooth
--lag``)."""

from __future__ import annotations

from typing import Any

import numpy as np
from jaxtyping import ArrayLike

from ..tools.io.common import dq_from_rt, rt_from_dq
from .stream import Stream

__all__ = ["Local", "replay", "CHUNK"]

CHUNK = 256
"""The most poses pushed in one compiled call."""


class Local:
    """The frame a stream runs in: positions from the first pose's, taken in float64 and
    then given in float32 (which then sees local motion only); the times as they came, in
    float64 (the stream keeps its clock's origin: :class:`~dqjax.online.Stream`)."""

    def __init__(self, t0: float, Q0: ArrayLike) -> None:
        self.t0 = float(t0)
        self.p0 = rt_from_dq(np.asarray(Q0, np.float64)[None])[1][0]

    def to(self, state: Any, t: np.ndarray, Q: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray]:
        """The state, the times ``(K,)`` (float64) and the poses ``(K, 8)`` in the local
        frame, float32."""
        r, p = rt_from_dq(np.asarray(Q, np.float64))  # NumPy float64, whatever JAX's dtype
        local = dq_from_rt(r, p - self.p0).astype(np.float32)
        return state, np.asarray(t, np.float64), local

    def back(self, Q: ArrayLike) -> np.ndarray:
        """Poses ``(K, 8)`` of the local frame back in the input's, float64 (unit rotations)."""
        q = np.asarray(Q, np.float64)
        r, p = rt_from_dq(q / np.linalg.norm(q[:, :4], axis=1)[:, None])
        return dq_from_rt(r, p + self.p0)


def replay(
    Q: ArrayLike, t: ArrayLike, filt: Any = None, *, lag: float | int, rate: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """A recorded trajectory ``Q`` ``(N, 8)`` at ``t`` ``(N,)`` seconds through
    ``Stream(filt, lag=lag, rate=rate)``: the poses it gives ``(N, 8)`` (float64, each as it
    was when it was released) and, for each, the index of the sample whose arrival released
    it ``(N,)`` (``Out.by``: the last sample for those the end of the stream released)."""
    Q, t = np.asarray(Q, np.float64), np.asarray(t, np.float64)
    stream = Stream(filt, lag=lag, rate=rate)
    frame = Local(t[0], Q[0])
    state = stream.init(np.float32)
    out, by = np.zeros((len(t), 8)), np.zeros(len(t), np.int64)
    for a in range(0, len(t), CHUNK):
        b = min(a + CHUNK, len(t))
        idx = np.minimum(np.arange(a, a + CHUNK), b - 1)  # the padding repeats the last
        state, tt, qq = frame.to(state, t[idx], Q[idx])
        state, o = stream.push_many(state, tt, qq, np.arange(CHUNK) < b - a)
        _land(out, by, o, frame)
    _land(out, by, stream.flush(state), frame)
    return out, by


def _land(out: np.ndarray, by: np.ndarray, o: Any, frame: Local) -> None:
    """The poses ``o`` releases, written into ``out`` at their indices, and who released
    them into ``by``."""
    r = np.asarray(o.ready).reshape(-1)
    if r.any():
        i = np.asarray(o.index).reshape(-1)[r]
        out[i] = frame.back(np.asarray(o.q).reshape(-1, 8)[r])
        by[i] = np.asarray(o.by).reshape(-1)[r]
