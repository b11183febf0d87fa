"""The default online (``Stream(lag=...)``): the choice of :class:`~dqjax.filters.Auto`
for the lag, made on the host as the poses come.

The default chooses as :class:`~dqjax.filters.Auto` does, from the data
alone, for the lag it is given (``Auto.choose(..., lag=)``: each candidate's risk is that of
the one-sided or lagged fit the stream runs, a linear smoother's risk too; a block whose
predicted gain is not sure is left as it is). It passes its first poses through unchanged,
as they arrive: :data:`WARMUP` of them, or :data:`WARMUP_SECONDS` of them where that ends
sooner (at least :data:`WARMUP_MIN`: 128 poses are 4.3 s at 30 Hz but 91 s at 1.4 Hz); it
then chooses from the poses so far, and again after
each quarter of :data:`WARMUP` more up to four times it, then after each :data:`WARMUP`, from
the last :data:`HISTORY` at most (candidates of degree 0 too:
:data:`DEGREES`), each choice on the host in NumPy (a pause of a fraction of a second at
that pose), and streams the chosen filter's
compiled pushes in between; poses waiting at a choice are released by the new filter. Its
state (:class:`Default`) lives on the host, so its ``push`` is not jittable (under a trace
it says so, :func:`check_concrete`): call it outside ``jit`` (it runs compiled programs), or
stream a chosen filter (``Auto().choose(Q, t, lag=k).filter``) as any other.

At a lag of 0 the default passes every pose through as it comes: there the fit extrapolates
to its newest pose, and on real runs (``benchmarks/README.md``) the risk estimate of those
one-sided fits missed in the harmful direction (a predicted 0.76 of the raw one-frame error
measured 0.94-1.0, and one run's choice raised it by 4 %); for a causal smoother pass a
filter (``Kalman()``, ``Loess(..., causal=True)``).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from .records import Out, State

if TYPE_CHECKING:
    from .stream import Stream

__all__ = ["Default", "WARMUP", "WARMUP_SECONDS", "WARMUP_MIN", "HISTORY", "DEGREES", "start",
           "push", "flush", "warming"]  # fmt: skip


HISTORY = 4096
"""The poses the default stream keeps for its choice (the last ones)."""
WARMUP = 128
"""The poses the default stream passes through unchanged before its first choice; it chooses
again from the poses it keeps (:func:`_every`)."""
WARMUP_SECONDS = 10.0
"""Seconds: the warm-up ends after this long where that is sooner than :data:`WARMUP` poses."""
WARMUP_MIN = WARMUP // 4
"""The fewest poses the warm-up passes through (the first choice needs some evidence)."""
DEGREES = (0, 1, 2)
"""The degrees of the default stream's candidates: the batch's, and the local mean, which a
short lag needs (a one-sided line or quadratic extrapolates to its centre, and its slope's
noise with it; a lagged mean's error in an increment is the motion's change over the lag)."""


class Default(NamedTuple):
    """The default stream's state, on the host: the last poses ``Q`` ``(K, 8)`` and their
    times ``t`` (float64 seconds after ``t0``; up to :data:`HISTORY`), ``n`` the poses
    pushed, ``done`` released, the stream of the filter chosen so far with its state
    (``None`` during the warm-up), ``t0`` the first pose's time, ``next`` the pose count of
    the next choice (0: not yet known) and ``first`` the poses the warm-up passed through."""

    Q: np.ndarray
    t: np.ndarray
    n: int
    done: int
    stream: Any
    state: Any
    t0: float = 0.0
    next: int = 0
    first: int = 0


def _none(dtype: Any) -> Out:
    z, no = np.zeros(0, np.int32), np.zeros(0, bool)
    return Out(z, np.zeros(0, dtype), np.zeros((0, 8), dtype), no, z, no)


def _out(o: Out) -> Out:
    """An :class:`Out` flattened to NumPy ``(K,)``."""
    flat = lambda x, *tail: np.asarray(x).reshape((-1,) + tail)
    return Out(flat(o.index), flat(o.t), flat(o.q, 8), flat(o.ready), flat(o.by), flat(o.early))


def _choose(stream: Stream, st: Default) -> Stream:
    """The stream of the default's choice from the poses ``st`` keeps, for the lag."""
    from ..filters import Auto
    from ..filters.windowing import median_step

    step = float(median_step(st.t))
    lag = stream.lag if isinstance(stream.lag, int) else int(np.floor(stream.lag / step + 1e-6))
    choice = Auto(degrees=DEGREES).choose(st.Q, st.t, lag=lag)
    rate = stream.rate
    if rate is None and not isinstance(stream.lag, int):  # a power of two: the same at each
        rate = 2.0 ** math.ceil(math.log2(1.5 / step))  # choice, so one compiled program
    return stream.chosen(choice.filter, rate)


def start(dtype: Any) -> Default:
    """The default stream's empty state."""
    return Default(np.zeros((0, 8), dtype), np.zeros(0), 0, 0, None, None)


def check_concrete(t: Any, q: Any, func: str) -> None:
    """Refuse traced poses or times: the default stream chooses on the host (module doc)."""
    from ..checks import require_known

    require_known(t, q, message=(
        f"{func}: the default stream (no filter) chooses its filter on the host as the poses "
        "come, so it cannot run under jit or vmap: call push outside jit (it runs compiled "
        "programs itself), or give a filter: Stream(filters.Loess(9), lag=4)"))  # fmt: skip


def last_time(st: Default) -> tuple[float, float] | None:
    """The time (seconds) of the last pose pushed, and how far it may lie from the time
    pushed (float64 offsets from the first), or ``None`` before the first."""
    if st.n == 0:
        return None
    last = st.t0 + float(st.t[-1])
    return last, 4 * float(np.spacing(abs(last)))


def flush(st: Default) -> Out:
    """Every pose still waiting (none during the warm-up: each is out on arrival)."""
    if st.stream is None:
        return _none(st.Q.dtype)
    return _out(st.stream.flush(st.state))


def push(stream: Stream, st: Default, t: np.ndarray, q: np.ndarray) -> tuple[Default, Out]:
    """The default stream's pushes of the poses ``q`` ``(K, 8)`` at ``t`` ``(K,)``: during
    the warm-up each pose out as it came in; at each choice the chosen stream primed with
    the poses kept (those not yet out stay waiting); between choices, its compiled pushes."""
    t = np.asarray(t, np.float64)
    outs = []
    i = 0
    while i < len(t):
        n = st.n
        if n == 0:
            st = st._replace(t0=float(t[i]))
        causal = stream.lag == 0  # no pose after the centre: out as it came in (module doc)
        if st.stream is None and (causal or not st.next):  # the warm-up: out as it came in
            k = len(t) - i if causal else _warm_left(st, t[i:])
            idx = np.arange(n, n + k, dtype=np.int32)
            outs.append(Out(idx, t[i : i + k], q[i : i + k], np.ones(k, bool), idx,
                            np.zeros(k, bool)))  # fmt: skip
            st = _kept(st, t[i : i + k], q[i : i + k])._replace(done=n + k)
            i += k
            if not causal and _over(st):
                st = st._replace(next=st.n, first=st.n)  # the first choice is due
            continue
        if n >= st.next:  # choose again from what is kept
            new = _choose(stream, st)
            st = st._replace(stream=new, state=new.primed(st.Q, st.t, n, st.done, st.t0),
                             next=n + _every(n))  # fmt: skip
        k = min(len(t) - i, st.next - n)  # up to the next choice
        state, o = _push_many(st.stream, st.state, t[i : i + k], q[i : i + k])
        outs.append(_out(o))
        released = int(np.sum(outs[-1].ready))
        st = _kept(st, t[i : i + k], q[i : i + k])._replace(state=state, done=st.done + released)
        i += k
    if not outs:
        return st, _none(st.Q.dtype)
    return st, Out(*(np.concatenate(parts) for parts in zip(*outs, strict=True)))


def warming(st: Default) -> bool:
    """Whether the default stream is still in its warm-up (passing poses through)."""
    return st.stream is None


def _over(st: Default) -> bool:
    """The warm-up is over: :data:`WARMUP` poses, or :data:`WARMUP_SECONDS` since the first
    with at least :data:`WARMUP_MIN` of them, whichever came sooner."""
    late = st.n >= WARMUP_MIN and float(st.t[-1]) >= WARMUP_SECONDS
    return st.n >= WARMUP or late


def _warm_left(st: Default, t: np.ndarray) -> int:
    """How many of the poses at ``t`` the warm-up still passes through (:func:`_over`)."""
    ks = np.arange(1, len(t) + 1)
    n = st.n + ks
    done = (n >= WARMUP) | ((n >= WARMUP_MIN) & (t - st.t0 >= WARMUP_SECONDS))
    return int(ks[np.argmax(done)]) if done.any() else len(t)


def _every(n: int) -> int:
    """How many poses after ``n`` the default chooses again: a quarter of :data:`WARMUP`
    while fewer than four times it are kept (the first evidence is thin and comes quickly),
    then :data:`WARMUP`."""
    return WARMUP // 4 if n < 4 * WARMUP else WARMUP


def _kept(st: Default, t: np.ndarray, q: np.ndarray) -> Default:
    """``st`` with the poses ``q`` at ``t`` pushed onto what it keeps."""
    Q = np.concatenate([st.Q, np.asarray(q, st.Q.dtype)])[-HISTORY:]
    tt = np.concatenate([st.t, np.asarray(t, np.float64) - st.t0])[-HISTORY:]
    return st._replace(Q=Q, t=tt, n=st.n + len(t))


_CHUNK = 256


def _push_many(stream: Stream, state: State, t: np.ndarray, q: np.ndarray) -> tuple[State, Out]:
    """:meth:`Stream.push_many` in chunks of one compiled size."""
    outs = []
    for a in range(0, len(t), _CHUNK):
        b = min(a + _CHUNK, len(t))
        idx = np.minimum(np.arange(a, a + _CHUNK), b - 1)
        state, o = stream.push_many(state, t[idx], q[idx], np.arange(a, a + _CHUNK) < b)
        outs.append(_out(o))
    return state, Out(*(np.concatenate(parts) for parts in zip(*outs, strict=True)))
