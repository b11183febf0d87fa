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

**The default** (``filt=None``): :mod:`dqjax.online.default`.

**Where the stream and the batch can differ.**

- A window in samples over timestamps, and ``Kalman``'s step, take the clock's median step
  as their unit: the batch takes it over the whole sequence, the stream over the steps in
  its buffer. On an even clock the two agree.
- The buffer holds :attr:`Stream.capacity` poses: the window's reach into the past plus the
  lag. Where the lag or the window is in seconds this is in poses at ``rate`` (Hz), the
  highest rate the stream will see; poses that arrive faster than that overrun it, and then
  the oldest pose waiting is released when it would leave the buffer, before its lag
  (``Out.early`` says so), and a centre's window loses the poses that have left.
- Times: a push outside a trace takes them in float64 and keeps the clock's origin beside
  the buffer (:class:`State`; it moves on by :data:`REBASE` as the clock grows), so float32
  poses take Unix-epoch seconds; do not ``jit`` ``push`` yourself (it is compiled). Inside
  your own ``jit`` or ``vmap`` the times arrive in their dtype (float32 without x64:
  epoch seconds held to 128 s): pass seconds since the start; a time held more coarsely
  than :data:`CLOCK_RESOLUTION` makes the poses released NaN, never finite wrong ones.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..checks import device_array, known
from ..engine.call import Call
from ..filters import Filter
from ..filters.base import Record, check_filter
from ..filters.windowing import frames
from ..geometry import dualquat
from . import default, inputs
from .clock import CLOCK_RESOLUTION, REBASE, eager_origin, rebase, split, traced_origin
from .records import Out, State

__all__ = ["Stream", "DefaultStream", "State", "Out", "rebase", "CLOCK", "CLOCK_RESOLUTION",
           "REBASE"]  # fmt: skip


class Stream(Record):
    """A fixed-lag smoother of a live pose stream (module doc).

    Args:
      filt: a windowed filter or ``Kalman`` (a pytree leaf of the stream); left out (or
        None), the default online (:mod:`dqjax.online.default`): ``Stream(lag=0.2)``.
      lag: how long a pose waits for later ones before it is released: seconds (a float) or
        samples (an int), at least 0.
      rate: the highest sampling rate (Hz) the stream will see; needed where the lag or the
        window is in seconds (it sizes the buffer).

    Use ``state = stream.init()``, then ``state, out = stream.push(state, t, q)`` per pose
    (``t`` seconds on any clock, ``q`` ``(8,)``; compiled already: under your own ``jit``
    pass seconds since the start), and ``stream.flush(state)`` at the end.
    """

    _static = ("lag", "capacity", "rate")
    _leaves = ("filt",)

    def __new__(cls, filt: Filter | None = None, **kw: Any) -> Stream:
        """``Stream(lag=...)`` without a filter is a :class:`DefaultStream`."""
        if cls is DefaultStream and filt is not None:
            raise TypeError("DefaultStream takes no filter: Stream(filt, lag=...) streams one")
        return object.__new__(DefaultStream if filt is None else Stream)

    @classmethod
    def _unflatten(cls, aux: tuple[Any, ...], leaves: Any) -> Stream:
        """A pytree's stream (or :meth:`replace`'s): a :class:`DefaultStream` where it has no
        filter, else a :class:`Stream`."""
        kind = DefaultStream if leaves[0] is None else Stream
        return Record._unflatten.__func__(kind, aux, leaves)

    def __init__(self, filt: Filter | None = None, *, lag: float | int, rate: float | None = None):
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
            self._set(filt=None, lag=lag, capacity=0, rate=rate)
            return
        check_filter(filt, "Stream")
        filt, half = filt.for_stream(rate)
        back = frames(lag, rate, "the lag")
        # the window's reach into the past and the lag; a carried state keeps a clock's worth
        cap = max(2 * half + 1, half + back + 1, CLOCK if half == 0 else 0)
        self._set(filt=filt, lag=lag, capacity=int(cap), rate=rate)

    def primed(self, Q: Any, t: Any, n: int, done: int, origin: float | None = None) -> State:
        """The state of a stream that has taken ``n`` poses and released the first ``done``,
        its buffer the last of them, ``Q`` ``(K, 8)`` at ``t`` ``(K,)`` seconds after
        ``origin`` (at least the buffer's worth, or all ``n``); for a filter that carries
        nothing beyond its buffer."""
        Q, t = np.asarray(Q), np.asarray(t)
        M, k = self.capacity, min(len(t), self.capacity, n)
        Qb = np.zeros((M, 8), Q.dtype)
        Qb[:, 0] = 1
        tb = np.zeros(M, Q.dtype)
        Qb[:k], tb[:k] = Q[len(t) - k :], t[len(t) - k :]
        i32 = lambda x: jnp.asarray(x, jnp.int32)
        origin = split(0.0 if origin is None else origin, Q.dtype)
        return State(jnp.asarray(Qb), jnp.asarray(tb), i32(n), i32(done), None,
                     device_array(origin))  # fmt: skip

    def chosen(self, filt: Filter, rate: float | None) -> Stream:
        """The stream of ``filt`` at this stream's lag (the default's choice), for poses of
        at most ``rate`` Hz."""
        return Stream(filt, lag=self.lag, rate=rate)

    # Operations.
    def init(self, dtype: Any = None) -> State:
        """The empty state, in ``dtype`` (default: JAX's default float)."""
        dtype = dtype or jnp.result_type(float)
        M = self.capacity
        # built on the host and transferred: eager jnp ops compile a program each
        Q = np.zeros((M, 8), dtype)
        Q[:, 0] = 1
        zero = device_array(np.zeros((), np.int32))
        times = device_array(np.zeros(M, dtype))
        origin = device_array(np.zeros(2, dtype))
        return State(device_array(Q), times, zero, zero, self.filt.carry(M, dtype), origin)

    def push(self, state: State, t: Any, q: Any) -> tuple[State, Out]:
        """Take the pose ``q`` ``(8,)`` at time ``t`` (seconds, after the last; any clock,
        epoch seconds too); returns the new state and the poses released (:class:`Out`).

        Outside a trace it runs as one compiled program and takes ``t`` in float64: the
        clock's origin is kept beside the buffer (:class:`State`), so float32 poses take
        epoch times (do not ``jit`` it yourself). Inside a trace (your ``jit`` or ``vmap``)
        ``t`` arrives in its own dtype: pass seconds since the start; a time its float type
        holds more coarsely than :data:`CLOCK_RESOLUTION` makes the poses released NaN."""
        return self._enter("_push", state, t, q)

    def _enter(self, op: str, state: State, t: Any, q: Any, *active: Any) -> tuple[State, Out]:
        """The push ``op`` (``"_push"``, or ``"_push_many"`` with ``active``), the one place
        a push picks its program: on a concrete state and times, one compiled program, the
        poses checked where they hold values and the times moved to the state's origin in
        float64 (:func:`~dqjax.online.clock.eager_origin`); else traced, ``t`` in its own
        dtype (:func:`~dqjax.online.clock.traced_origin`: NaN out where it is too coarse)."""
        func, many = f"Stream.{op[1:]}", op == "_push_many"
        if known(state.Q, t):  # one compiled program, not op by op
            if known(q, active):
                on = slice(None) if not many or active[0] is None else np.asarray(active[0], bool)
                tc, qc = (np.asarray(t)[on], np.asarray(q)[on]) if many else (t, q)
                inputs.check(tc, qc, inputs.last_time(state), state.Q.dtype, func, many)
            state, rel, shift, origin = eager_origin(state, t, func)
            new, out = _compiled(op)(self, state, rel, q, *active, shift)
            return new, out._replace(t=np.asarray(out.t, np.float64) + origin)
        t = jnp.asarray(t)
        if not many and jnp.ndim(t) != 0:
            raise ValueError(f"{func}: t must be a number, got shape {jnp.shape(t)}")
        state, rel, bad = traced_origin(state, t)
        new, out = getattr(self, op)(state, rel, q, *active, 0.0, bad)
        return new, out._replace(t=out.t + state.origin[0] + state.origin[1])

    def _push(
        self, state: State, t: Any, q: Any, shift: Any, bad: Any = False
    ) -> tuple[State, Out]:
        """:meth:`push` of ``q`` at ``t`` seconds after the state's origin, the buffer's
        times first moved ``shift`` seconds earlier (the origin moved on); ``bad``: the time
        was not held (:data:`CLOCK_RESOLUTION`), and the poses released are NaN."""
        M = self.capacity
        dtype = state.Q.dtype
        q = jnp.asarray(q, dtype)
        t = jnp.asarray(t, dtype)
        if q.shape != (8,) or t.shape != ():
            raise ValueError(
                f"Stream.push: q must be (8,) and t a number, got {q.shape}, {t.shape}"
            )
        t = jnp.where(bad, jnp.asarray(jnp.nan, dtype), t)
        state = state._replace(t=state.t - jnp.asarray(shift, dtype))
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
        leaves = (cnt == M) & (slot == 0)  # the oldest leaves the buffer next
        ready = pending & (due | leaves)
        first = jnp.clip(state.done - (n - cnt), 0, M - 1)  # the oldest slot waiting
        q = self._smoothed(Qb, tb, cnt, kal, first, jnp.sum(ready))
        q = jnp.where(jnp.isnan(tb).any(), jnp.asarray(jnp.nan, dtype), q)  # a time not held
        by = jnp.full(M, n - 1, jnp.int32)
        out = Out(index, tb, q, ready, by, ready & ~due)
        done = state.done + jnp.sum(ready, dtype=jnp.int32)
        return State(Qb, tb, n, done, kal, state.origin), out

    def push_many(self, state: State, t: Any, q: Any, active: Any = None) -> tuple[State, Out]:
        """:meth:`push` of ``K`` poses in turn, ``t`` ``(K,)`` and ``q`` ``(K, 8)`` (a
        recording replayed, or the lines a pipe holds at once); ``active`` ``(K,)``: the
        first of them to push (the rest padding, so that one compiled size serves any
        count). Returns the state and the poses released over the pushes, :class:`Out` of
        one flat axis. A windowed filter at a lag in samples fits them all in one call of
        the window engine (each window cut at its lag, as it was when its pose was due);
        else the pushes run in a ``lax.scan``."""
        return self._enter("_push_many", state, t, q, active)

    def _push_many(
        self, state: State, t: Any, q: Any, active: Any, shift: Any, bad: Any = False
    ) -> tuple[State, Out]:
        """:meth:`push_many` at ``t`` seconds after the state's origin (:meth:`_push`)."""
        dtype = state.Q.dtype
        t = jnp.where(bad, jnp.asarray(jnp.nan, dtype), jnp.asarray(t, dtype))
        t = jnp.broadcast_to(t, jnp.shape(t))
        q = jnp.asarray(q, dtype)
        state = state._replace(t=state.t - jnp.asarray(shift, dtype))
        active = jnp.ones(t.shape, bool) if active is None else jnp.asarray(active, bool)
        if isinstance(self.lag, int) and state.carry is None:
            return self._block(state, t, q, jnp.sum(active, dtype=jnp.int32))

        def one(st: State, x: tuple) -> tuple[State, Out]:
            tj, qj, on = x
            new, out = self._push(st, tj, qj, 0.0)
            new = jax.tree_util.tree_map(lambda a, b: jnp.where(on, a, b), new, st)
            return new, out._replace(ready=out.ready & on, early=out.early & on)

        state, out = jax.lax.scan(one, state, (t, q, active))
        flat = lambda x: x.reshape((-1,) + x.shape[2:])
        return state, Out(*(flat(x) for x in out))

    def _block(self, state: State, t: Array, q: Array, count: Array) -> tuple[State, Out]:
        """:meth:`push_many` of the first ``count`` of ``K`` poses at a lag in samples, for a
        windowed filter: the buffer and the new poses as one sequence, the poses due out
        (at most ``K``) fitted in one engine call, each window reaching ``lag`` samples past
        its centre."""
        M, K, lag = self.capacity, t.shape[0], self.lag
        cnt = jnp.minimum(state.n, M)  # the valid slots of the buffer
        base = state.n - cnt  # the stream index of slot 0
        E = jax.lax.dynamic_update_slice_in_dim(jnp.concatenate([state.Q, q]), q, cnt, 0)
        Et = jax.lax.dynamic_update_slice_in_dim(jnp.concatenate([state.t, t]), t, cnt, 0)
        valid, n = cnt + count, state.n + count
        first = state.done - base  # the slot of the oldest pose waiting
        filt = self.filt.astype(E.dtype)
        call = Call(False, None, None, jnp.maximum(valid, 2), (first, K), lag)
        fit = filt.apply(E, Et - Et[0], call)  # (K, 8)
        fit = jnp.where(jnp.isnan(Et).any(), jnp.asarray(jnp.nan, E.dtype), fit)  # not held
        index = state.done + jnp.arange(K)
        if lag == 0:  # the stream's first pose at lag 0 sees itself alone: as it is
            own = jax.lax.dynamic_slice_in_dim(E, first, K, 0)
            fit = jnp.where((index == 0)[:, None], own, fit)
        ready = index <= n - 1 - lag  # the buffer holds the lag: none leaves before it
        start = jnp.maximum(valid - M, 0)
        new = State(
            jax.lax.dynamic_slice_in_dim(E, start, M, 0),
            jax.lax.dynamic_slice_in_dim(Et, start, M, 0),
            n,
            state.done + jnp.sum(ready, dtype=jnp.int32),
            None,
            state.origin,
        )
        tout = jax.lax.dynamic_slice_in_dim(Et, first, K, 0)
        return new, Out(index, tout, fit, ready, index + lag, jnp.zeros(K, bool))

    def flush(self, state: State) -> Out:
        """Every pose still waiting, released on what is known (the end of the stream)."""
        if known(state.Q):
            out = _compiled("_flush")(self, state)
            origin = float(np.sum(np.asarray(state.origin, np.float64)))
            return out._replace(t=np.asarray(out.t, np.float64) + origin)
        out = self._flush(state)
        return out._replace(t=out.t + state.origin[0] + state.origin[1])

    def _flush(self, state: State) -> Out:
        """:meth:`flush`, the times after the state's origin."""
        M = self.capacity
        slot = jnp.arange(M)
        cnt = jnp.minimum(state.n, M)
        index = jnp.maximum(state.n - M, 0) + slot
        ready = (slot < cnt) & (index >= state.done)
        q = self._smoothed(state.Q, state.t, cnt, state.carry, 0, M)
        q = jnp.where(jnp.isnan(state.t).any(), jnp.asarray(jnp.nan, q.dtype), q)  # not held
        by = jnp.full(M, state.n - 1, jnp.int32)
        return Out(index, state.t, q, ready, by, jnp.zeros(M, bool))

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


class DefaultStream(Stream):
    """``Stream(lag=...)``, no filter: the default online (:mod:`dqjax.online.default`),
    which chooses its filter on the host as the poses come (so not under ``jit`` or
    ``vmap``) and runs the chosen :class:`Stream`; its state is a
    :class:`~dqjax.online.default.Default`. The same methods as :class:`Stream`."""

    def init(self, dtype: Any = None) -> Any:
        return default.start(dtype or jnp.result_type(float))

    def push(self, state: Any, t: Any, q: Any) -> tuple[Any, Out]:
        default.check_concrete(t, q, "Stream.push")
        inputs.check(t, q, default.last_time(state), state.Q.dtype, "Stream.push", False)
        return default.push(self, state, np.asarray([t]), np.asarray([q]))

    def push_many(self, state: Any, t: Any, q: Any, active: Any = None) -> tuple[Any, Out]:
        default.check_concrete(t, q, "Stream.push_many")
        on = slice(None) if active is None else np.asarray(active, bool)
        t, q = np.asarray(t)[on], np.asarray(q)[on]
        inputs.check(t, q, default.last_time(state), state.Q.dtype, "Stream.push_many", True)
        return default.push(self, state, t, q)

    def flush(self, state: Any) -> Out:
        return default.flush(state)


@functools.cache
def _compiled(name: str) -> Any:
    """``Stream.<name>`` jitted with the stream as an argument: a call outside a trace runs
    as one compiled program per filter configuration, whatever its leaves."""
    return jax.jit(getattr(Stream, name))
