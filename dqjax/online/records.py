"""The records of a stream (:mod:`dqjax.online.stream`): its state (:class:`State`) and what a
push gives back (:class:`Out`)."""

from __future__ import annotations

from typing import Any, NamedTuple

from jaxtyping import Array, Bool, Float, Int

__all__ = ["State", "Out"]


class State(NamedTuple):
    """A stream's state: the buffer of the last ``M`` poses ``Q`` ``(M, 8)`` and their times
    ``t`` ``(M,)`` (oldest first; slot ``k`` holds sample ``max(n - M, 0) + k``), ``n`` the
    poses pushed, ``done`` the poses released, ``carry`` what the filter keeps per slot
    beyond the poses (``Kalman``: the forward filter's states; else ``None``), and
    ``origin`` ``(2,)`` the clock's origin as two numbers of the poses' dtype whose sum holds
    it (float32 pairs hold epoch seconds to microseconds): ``t`` holds seconds after it (the
    first pose's time, moved on as the clock grows)."""

    Q: Float[Array, "M 8"]
    t: Float[Array, " M"]
    n: Int[Array, ""]
    done: Int[Array, ""]
    carry: Any = None
    origin: Any = None


class Out(NamedTuple):
    """What a push or a flush gives back, per slot of the buffer ``(M,)``: ``index`` the
    sample's index in the stream, ``t`` its time (seconds on the clock pushed; float64 NumPy
    from a call outside a trace), ``q`` ``(M, 8)`` the smoothed pose,
    ``ready`` whether it is released now (each sample is released exactly once), ``by`` the
    index of the sample whose push released it (at a flush, the last sample's), and
    ``early`` whether it was released before its lag had passed: the buffer overran (the
    poses came faster than the ``rate`` it was sized for), so its fit saw fewer later poses
    than the lag."""

    index: Int[Array, " M"]
    t: Float[Array, " M"]
    q: Float[Array, "M 8"]
    ready: Bool[Array, " M"]
    by: Int[Array, " M"]
    early: Bool[Array, " M"]
