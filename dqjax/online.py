"""Online smoothing: a fixed-lag smoother for a live pose stream (:class:`Stream`).

A stream takes one pose at a time (:meth:`Stream.push`) and gives each pose back exactly
once, smoothed, as soon as a pose at least ``lag`` later has arrived (``lag`` in seconds, a
float, or in samples, an int); :meth:`Stream.flush` gives the rest at the end. Its state
(:class:`State`) is a pytree of fixed shape: the last :attr:`Stream.capacity` poses, so
``push`` is jittable, composes with ``vmap`` over many streams, and runs as one compiled
program per filter.

**What comes out.** The pose released for sample ``i`` when sample ``j`` arrives is
``smooth(Q[:j + 1], filt, timestamps=t[:j + 1])[i]``: the batch result on what was known
then. A windowed filter's window about ``i`` is cut at ``j`` exactly as a sequence's own end
cuts it, so at a lag of at least the window's half-width the stream gives the batch result
of the whole sequence. While fewer poses than the window have arrived (where the batch
refuses so short a sequence), a pose comes out fitted on the poses there are, as the
batch's first poses are; the very first pose of a stream, alone, comes out as it went in.

**The filters.** Every windowed filter (``Loess``, ``PCA``, ``WPCA``, ``IRLS``) streams:
each push fits the pose due out (the window engine on the buffer, as :func:`dqjax.smooth`
with ``lengths=`` sees a padded sequence).
``Kalman`` streams as the forward filter (``rts=False``, any lag: it is causal) or as the
fixed-lag Rauch-Tung-Striebel smoother (``rts=True``): the buffer keeps the forward filter's
states, and each push runs the backward pass over them.

**The default** (``filt=None``) chooses as :class:`~dqjax.filters.Auto` does, from the data
alone, for the lag it is given (``Auto.choose(..., lag=)``: each candidate's risk is that of
the one-sided or lagged fit the stream runs, a linear smoother's risk too; a block whose
predicted gain is not sure is left as it is). It passes the first :data:`WARMUP` poses
through unchanged, as they arrive; it then chooses from the poses so far, and again each
time their count doubles, from the last :data:`HISTORY` at most, each choice on the host in
NumPy (a pause of up to about a second at that pose), and streams the chosen filter's
compiled pushes in between; poses waiting at a choice are released by the new filter. Its
state (:class:`Default`) lives on the host, so its ``push`` is not jittable; a chosen filter
(``Auto().choose(Q, t, lag=k).filter``) streams as any other.

**Where the stream and the batch can differ.**

- A window in samples over timestamps, and ``Kalman``'s step, take the clock's median step
  as their unit: the batch takes it over the whole sequence, the stream over the steps in
  its buffer. On an even clock the two agree.
- The buffer holds :attr:`Stream.capacity` poses: the window's reach into the past plus the
  lag. Where the lag or the window is in seconds this is in poses at ``rate`` (Hz), the
  highest rate the stream will see; poses that arrive faster than that overrun it, and then
  the oldest pose waiting is released when it would leave the buffer (before its lag), and
  a centre's window loses the poses that have left.
- Timestamps are in the poses' dtype: in float32 pass seconds since the start of the stream,
  not epoch seconds (``dqjax stream`` does), which float32 rounds to minutes.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .engine.call import Call
from .filters import Filter
from .filters.base import Record, check_filter
from .filters.windowing import frames
from .geometry import dualquat

__all__ = ["Stream", "State", "Out", "CLOCK"]


class State(NamedTuple):
    """A stream's state: the buffer of the last ``M`` poses ``Q`` ``(M, 8)`` and their times
    ``t`` ``(M,)`` (oldest first; slot ``k`` holds sample ``max(n - M, 0) + k``), ``n`` the
    poses pushed, ``done`` the poses released, and ``carry`` what the filter keeps per slot
    beyond the poses (``Kalman``: the forward filter's states; else ``None``)."""

    Q: Float[Array, "M 8"]
    t: Float[Array, " M"]
    n: Int[Array, ""]
    done: Int[Array, ""]
    carry: Any = None


class Out(NamedTuple):
    """What a push or a flush gives back, per slot of the buffer ``(M,)``: ``index`` the
    sample's index in the stream, ``t`` its time, ``q`` ``(M, 8)`` the smoothed pose, and
    ``ready`` whether it is released now (each sample is released exactly once)."""

    index: Int[Array, " M"]
    t: Float[Array, " M"]
    q: Float[Array, "M 8"]
    ready: Bool[Array, " M"]


class Stream(Record):
    """A fixed-lag smoother of a live pose stream (module doc).

    Args:
      filt: a windowed filter or ``Kalman`` (a pytree leaf of the stream).
      lag: how long a pose waits for later ones before it is released: seconds (a float) or
        samples (an int), at least 0.
      rate: the highest sampling rate (Hz) the stream will see; needed where the lag or the
        window is in seconds (it sizes the buffer).

    Use ``state = stream.init()``, then ``state, out = stream.push(state, t, q)`` per pose
    (``t`` seconds, ``q`` ``(8,)``; jit it), and ``stream.flush(state)`` at the end.
    """

    _static = ("lag", "capacity", "rate")
    _leaves = ("filt",)

    def __init__(self, filt: Filter | None, *, lag: float | int, rate: float | None = None):
        if isinstance(lag, bool) or not isinstance(lag, (int, float, np.integer, np.floating)):
            raise ValueError(
                f"Stream: lag must be seconds (a float) or samples (an int), got {lag!r}"
            )
        if not np.isfinite(lag) or lag < 0:
            raise ValueError(f"Stream: lag must be at least 0, got {lag!r}")
        if rate is not None and not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"Stream: rate must be a positive number of Hz, got {rate!r}")
        lag = int(lag) if isinstance(lag, (int, np.integer)) else float(lag)
        if filt is None:  # the default: chosen on the host (Default)
            self._set(filt=None, lag=lag, capacity=HISTORY, rate=rate)
            return
        check_filter(filt, "Stream")
        filt, half = filt.streamed(rate)
        back = frames(lag, rate, "the lag")
        # the window's reach into the past and the lag; a carried state keeps a clock's worth
        cap = max(2 * half + 1, half + back + 1, CLOCK if half == 0 else 0)
        self._set(filt=filt, lag=lag, capacity=int(cap), rate=rate)

    def primed(self, Q: Any, t: Any, n: int, done: int) -> State:
        """The state of a stream that has taken ``n`` poses and released the first ``done``,
        its buffer the last of them, ``Q`` ``(K, 8)`` at ``t`` ``(K,)`` (at least the
        buffer's worth, or all ``n``); for a filter that carries nothing beyond its buffer."""
        Q, t = np.asarray(Q), np.asarray(t)
        M, k = self.capacity, min(len(t), self.capacity, n)
        Qb = np.zeros((M, 8), Q.dtype)
        Qb[:, 0] = 1
        tb = np.zeros(M, Q.dtype)
        Qb[:k], tb[:k] = Q[len(t) - k :], t[len(t) - k :]
        i32 = lambda x: jnp.asarray(x, jnp.int32)
        return State(jnp.asarray(Qb), jnp.asarray(tb), i32(n), i32(done), None)

    # Operations.
    def init(self, dtype: Any = None) -> State:
        """The empty state, in ``dtype`` (default: JAX's default float)."""
        dtype = dtype or jnp.result_type(float)
        if self.filt is None:
            return Default(np.zeros((0, 8), dtype), np.zeros(0, dtype), 0, 0, None, None)
        M = self.capacity
        Q = jnp.zeros((M, 8), dtype).at[:, 0].set(1)
        zero = jnp.zeros((), jnp.int32)
        return State(Q, jnp.zeros(M, dtype), zero, zero, self.filt.carry(M, dtype))

    def push(self, state: State, t: Any, q: Any) -> tuple[State, Out]:
        """Take the pose ``q`` ``(8,)`` at time ``t`` (seconds, after the last); returns the
        new state and the poses released (:class:`Out`)."""
        if self.filt is None:
            return _default(self, state, np.asarray([t]), np.asarray([q]))
        M = self.capacity
        dtype = state.Q.dtype
        q = jnp.asarray(q, dtype)
        t = jnp.asarray(t, dtype)
        if q.shape != (8,) or t.shape != ():
            raise ValueError(
                f"Stream.push: q must be (8,) and t a number, got {q.shape}, {t.shape}"
            )
        full = state.n >= M
        k = jnp.minimum(state.n, M - 1)
        slot = jnp.arange(M)
        # shifted by a slot where full, the pose written at slot k (selects, not scatters:
        # under vmap each stream has its own k)
        put = lambda x, v: jnp.where(
            (slot == k).reshape((M,) + (1,) * (x.ndim - 1)),
            v,
            jnp.where(full, jnp.roll(x, -1, axis=0), x),
        )
        Qb, tb = put(state.Q, q), put(state.t, t)
        n = state.n + 1
        kal = state.carry
        if kal is not None:
            kal = self.filt.carry_push(kal, full, k, Qb, tb)
        cnt = jnp.minimum(n, M)
        index = jnp.maximum(n - M, 0) + slot
        pending = (slot < cnt) & (index >= state.done)
        if isinstance(self.lag, int):
            due = index <= n - 1 - self.lag
        else:
            tol = 8 * jnp.finfo(dtype).eps * jnp.maximum(jnp.abs(t), 1)
            due = t - tb >= self.lag - tol
        due = due | ((cnt == M) & (slot == 0))  # the oldest leaves the buffer next
        ready = pending & due
        first = jnp.clip(state.done - (n - cnt), 0, M - 1)  # the oldest slot waiting
        out = Out(index, tb, self._smoothed(Qb, tb, cnt, kal, first, jnp.sum(ready)), ready)
        new = State(Qb, tb, n, state.done + jnp.sum(ready, dtype=jnp.int32), kal)
        return new, out

    def push_many(self, state: State, t: Any, q: Any, active: Any = None) -> tuple[State, Out]:
        """:meth:`push` of ``K`` poses in turn, ``t`` ``(K,)`` and ``q`` ``(K, 8)``, as one
        ``lax.scan`` (a recording replayed, or the lines a pipe holds at once); ``active``
        ``(K,)``: which of them to push (the rest padding, so that one compiled size serves
        any count). Returns the state and each push's :class:`Out`, stacked ``(K, M)``."""
        if self.filt is None:
            on = slice(None) if active is None else np.asarray(active, bool)
            return _default(self, state, np.asarray(t)[on], np.asarray(q)[on])
        t = jnp.asarray(t, state.Q.dtype)
        active = jnp.ones(t.shape, bool) if active is None else jnp.asarray(active, bool)

        def one(st: State, x: tuple) -> tuple[State, Out]:
            tj, qj, on = x
            new, out = self.push(st, tj, qj)
            new = jax.tree_util.tree_map(lambda a, b: jnp.where(on, a, b), new, st)
            return new, out._replace(ready=out.ready & on)

        return jax.lax.scan(one, state, (t, jnp.asarray(q, state.Q.dtype), active))

    def flush(self, state: State) -> Out:
        """Every pose still waiting, released on what is known (the end of the stream)."""
        if self.filt is None:
            if state.stream is None:  # every pose already out
                return _none(state.Q.dtype)
            return _out(jax.jit(Stream.flush)(state.stream, state.state))
        M = self.capacity
        slot = jnp.arange(M)
        cnt = jnp.minimum(state.n, M)
        index = jnp.maximum(state.n - M, 0) + slot
        ready = (slot < cnt) & (index >= state.done)
        q = self._smoothed(state.Q, state.t, cnt, state.carry, 0, M)
        return Out(index, state.t, q, ready)

    def _smoothed(
        self, Qb: Array, tb: Array, cnt: Array, kal: Any, first: Any, count: Any
    ) -> Array:
        """The buffer ``Qb`` of ``cnt`` valid poses with the filter's result at the slots
        ``first .. first + count`` (at least those; the others as they are)."""
        M = self.capacity
        if kal is not None:
            out = dualquat.align(self.filt.carry_poses(kal, cnt, Qb), Qb)
            return jnp.where((jnp.arange(M) < cnt)[:, None], out, Qb)
        filt = self.filt.astype(Qb.dtype)
        t = tb - tb[0]  # offsets from the buffer's first sample, as smooth gives a filter

        def fit(a0: Any, L: int) -> Array:
            call = Call(False, None, None, jnp.maximum(cnt, 2), (a0, L))
            out = filt.apply(Qb, t, call)
            if L == M:
                return out
            return jnp.where((jnp.arange(M) == a0)[:, None], out[0], Qb)  # L == 1

        if isinstance(count, int):  # a flush: every slot
            out = fit(0, M)
        elif isinstance(self.lag, int):  # a lag in samples releases one pose a push
            out = fit(first, 1)
        else:  # the oldest waiting pose alone, unless more are due at once
            out = jax.lax.cond(count <= 1, lambda: fit(first, 1), lambda: fit(0, M))
        return jnp.where(cnt < 2, Qb, out)  # the stream's first pose, alone, as it is


CLOCK = 16
"""The fewest slots of a stream whose filter carries a state beyond its buffer (``Kalman``):
the steps whose median is its time unit."""


HISTORY = 4096
"""The poses the default stream keeps for its choice (the last ones)."""
WARMUP = 128
"""The poses the default stream passes through unchanged before its first choice; it chooses
again, from every pose it keeps, each time the count doubles, up to :data:`HISTORY`."""


class Default(NamedTuple):
    """The default stream's state, on the host: the last poses ``Q`` ``(K, 8)`` and times
    ``t`` (up to :data:`HISTORY`), ``n`` the poses pushed, ``done`` released, and the stream
    of the filter chosen so far with its state (``None`` during the warm-up)."""

    Q: np.ndarray
    t: np.ndarray
    n: int
    done: int
    stream: Any
    state: Any


def _none(dtype: Any) -> Out:
    z = np.zeros(0, np.int32)
    return Out(z, np.zeros(0, dtype), np.zeros((0, 8), dtype), np.zeros(0, bool))


def _out(o: Out) -> Out:
    """An :class:`Out` flattened to NumPy ``(K,)``."""
    ready = np.asarray(o.ready).reshape(-1)
    flat = lambda x, *tail: np.asarray(x).reshape((-1,) + tail)
    return Out(flat(o.index), flat(o.t), flat(o.q, 8), ready)


def _choose(stream: Stream, st: Default) -> Stream:
    """The stream of the default's choice from the poses ``st`` keeps, for the lag."""
    from .filters import Auto
    from .filters.windowing import median_step

    step = float(median_step(np.asarray(st.t, np.float64)))
    lag = stream.lag if isinstance(stream.lag, int) else int(np.floor(stream.lag / step + 1e-6))
    choice = Auto().choose(st.Q, st.t, lag=lag)
    return Stream(choice.filter, lag=stream.lag, rate=stream.rate or 1.5 / step)


def _default(stream: Stream, st: Default, t: np.ndarray, q: np.ndarray) -> tuple[Default, Out]:
    """The default stream's pushes of the poses ``q`` ``(K, 8)`` at ``t`` ``(K,)``: during
    the warm-up each pose out as it came in; at each choice the chosen stream primed with
    the poses kept (those not yet out stay waiting); between choices, its compiled pushes."""
    outs = []
    i = 0
    while i < len(t):
        n = st.n
        if st.stream is None and n < WARMUP:  # the warm-up: out as it came in
            k = min(len(t) - i, WARMUP - n)
            idx = np.arange(n, n + k, dtype=np.int32)
            outs.append(Out(idx, t[i : i + k], q[i : i + k], np.ones(k, bool)))
            st = _kept(st, t[i : i + k], q[i : i + k])._replace(done=n + k)
            i += k
            continue
        if n >= WARMUP and (n & (n - 1)) == 0 and n <= HISTORY:  # a power of two: choose
            new = _choose(stream, st)
            st = st._replace(stream=new, state=new.primed(st.Q, st.t, n, st.done))
        nxt = 1 << n.bit_length()  # the next choice
        k = min(len(t) - i, nxt - n) if nxt <= HISTORY else len(t) - i
        state, o = _push_many(st.stream, st.state, t[i : i + k], q[i : i + k])
        outs.append(_out(o))
        released = int(np.sum(outs[-1].ready))
        st = _kept(st, t[i : i + k], q[i : i + k])._replace(state=state, done=st.done + released)
        i += k
    if not outs:
        return st, _none(st.Q.dtype)
    return st, Out(*(np.concatenate(parts) for parts in zip(*outs, strict=True)))


def _kept(st: Default, t: np.ndarray, q: np.ndarray) -> Default:
    """``st`` with the poses ``q`` at ``t`` pushed onto what it keeps."""
    Q = np.concatenate([st.Q, np.asarray(q, st.Q.dtype)])[-HISTORY:]
    tt = np.concatenate([st.t, np.asarray(t, st.t.dtype)])[-HISTORY:]
    return st._replace(Q=Q, t=tt, n=st.n + len(t))


_CHUNK = 256


def _push_many(stream: Stream, state: State, t: np.ndarray, q: np.ndarray) -> tuple[State, Out]:
    """:meth:`Stream.push_many` in chunks of one compiled size."""
    outs = []
    for a in range(0, len(t), _CHUNK):
        b = min(a + _CHUNK, len(t))
        idx = np.minimum(np.arange(a, a + _CHUNK), b - 1)
        state, o = _compiled()(stream, state, t[idx], q[idx], np.arange(a, a + _CHUNK) < b)
        outs.append(_out(o))
    return state, Out(*(np.concatenate(parts) for parts in zip(*outs, strict=True)))


@functools.cache
def _compiled() -> Any:
    """:meth:`Stream.push_many`, jitted with the stream as an argument (one program per
    filter configuration, whatever its bandwidths)."""
    return jax.jit(Stream.push_many)
