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
each push smooths the buffer (:func:`dqjax.smooth` on it, with ``lengths=`` while it fills).
``Kalman`` streams as the forward filter (``rts=False``, any lag: it is causal) or as the
fixed-lag Rauch-Tung-Striebel smoother (``rts=True``): the buffer keeps the forward filter's
states, and each push runs the backward pass over them. The default (``filt=None``, a
bandwidth chosen from the data on the host) does not stream yet: pass a filter.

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

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Bool, Float, Int

from .filters import Filter
from .filters.base import Record, check_filter
from .filters.windowing import frames
from .geometry import dualquat
from .smoothing import smooth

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

    _static = ("lag", "capacity")
    _leaves = ("filt",)

    def __init__(self, filt: Filter | None, *, lag: float | int, rate: float | None = None):
        if filt is None:
            raise ValueError(
                "Stream: the default (a bandwidth chosen from the data) does not stream yet; "
                "pass a filter, e.g. Stream(filters.Loess(bandwidth=0.3), lag=0.3, rate=30)"
            )
        check_filter(filt, "Stream")
        if isinstance(lag, bool) or not isinstance(lag, (int, float, np.integer, np.floating)):
            raise ValueError(
                f"Stream: lag must be seconds (a float) or samples (an int), got {lag!r}"
            )
        if not np.isfinite(lag) or lag < 0:
            raise ValueError(f"Stream: lag must be at least 0, got {lag!r}")
        if rate is not None and not (np.isfinite(rate) and rate > 0):
            raise ValueError(f"Stream: rate must be a positive number of Hz, got {rate!r}")
        lag = int(lag) if isinstance(lag, (int, np.integer)) else float(lag)
        filt, half = filt.streamed(rate)
        back = frames(lag, rate, "the lag")
        # the window's reach into the past and the lag; a carried state keeps a clock's worth
        cap = max(2 * half + 1, half + back + 1, CLOCK if half == 0 else 0)
        self._set(filt=filt, lag=lag, capacity=int(cap))

    # Operations.
    def init(self, dtype: Any = None) -> State:
        """The empty state, in ``dtype`` (default: JAX's default float)."""
        dtype = dtype or jnp.result_type(float)
        M = self.capacity
        Q = jnp.zeros((M, 8), dtype).at[:, 0].set(1)
        zero = jnp.zeros((), jnp.int32)
        return State(Q, jnp.zeros(M, dtype), zero, zero, self.filt.carry(M, dtype))

    def push(self, state: State, t: Any, q: Any) -> tuple[State, Out]:
        """Take the pose ``q`` ``(8,)`` at time ``t`` (seconds, after the last); returns the
        new state and the poses released (:class:`Out`)."""
        M = self.capacity
        dtype = state.Q.dtype
        q = jnp.asarray(q, dtype)
        t = jnp.asarray(t, dtype)
        if q.shape != (8,) or t.shape != ():
            raise ValueError(
                f"Stream.push: q must be (8,) and t a number, got {q.shape}, {t.shape}"
            )
        full = state.n >= M
        shift = lambda x: jnp.where(full, jnp.roll(x, -1, axis=0), x)
        k = jnp.minimum(state.n, M - 1)
        Qb = jax.lax.dynamic_update_index_in_dim(shift(state.Q), q, k, 0)
        tb = jax.lax.dynamic_update_index_in_dim(shift(state.t), t, k, 0)
        n = state.n + 1
        kal = state.carry
        if kal is not None:
            kal = self.filt.carry_push(kal, full, k, Qb, tb)
        cnt = jnp.minimum(n, M)
        slot = jnp.arange(M)
        index = jnp.maximum(n - M, 0) + slot
        pending = (slot < cnt) & (index >= state.done)
        if isinstance(self.lag, int):
            due = index <= n - 1 - self.lag
        else:
            tol = 8 * jnp.finfo(dtype).eps * jnp.maximum(jnp.abs(t), 1)
            due = t - tb >= self.lag - tol
        due = due | ((cnt == M) & (slot == 0))  # the oldest leaves the buffer next
        ready = pending & due
        out = Out(index, tb, self._smoothed(Qb, tb, cnt, kal), ready)
        new = State(Qb, tb, n, state.done + jnp.sum(ready, dtype=jnp.int32), kal)
        return new, out

    def push_many(self, state: State, t: Any, q: Any, active: Any = None) -> tuple[State, Out]:
        """:meth:`push` of ``K`` poses in turn, ``t`` ``(K,)`` and ``q`` ``(K, 8)``, as one
        ``lax.scan`` (a recording replayed, or the lines a pipe holds at once); ``active``
        ``(K,)``: which of them to push (the rest padding, so that one compiled size serves
        any count). Returns the state and each push's :class:`Out`, stacked ``(K, M)``."""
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
        M = self.capacity
        slot = jnp.arange(M)
        cnt = jnp.minimum(state.n, M)
        index = jnp.maximum(state.n - M, 0) + slot
        ready = (slot < cnt) & (index >= state.done)
        q = self._smoothed(state.Q, state.t, cnt, state.carry)
        return Out(index, state.t, q, ready)

    def _smoothed(self, Qb: Array, tb: Array, cnt: Array, kal: Any) -> Array:
        """The filter's result at every slot of the buffer of ``cnt`` valid poses."""
        if kal is not None:
            out = dualquat.align(self.filt.carry_poses(kal, cnt, Qb), Qb)
            return jnp.where((jnp.arange(Qb.shape[0]) < cnt)[:, None], out, Qb)
        filt, M = self.filt, self.capacity
        alone = lambda Q, t: Q
        part = lambda Q, t: smooth(Q, filt, timestamps=t, lengths=jnp.maximum(cnt, 2))
        whole = lambda Q, t: smooth(Q, filt, timestamps=t)
        branch = jnp.where(cnt < 2, 0, jnp.where(cnt < M, 1, 2))
        return jax.lax.switch(branch, (alone, part, whole), Qb, tb)


CLOCK = 16
"""The fewest slots of a stream whose filter carries a state beyond its buffer (``Kalman``):
the steps whose median is its time unit."""
