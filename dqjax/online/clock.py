"""A stream's clock (:class:`~dqjax.online.Stream`): its origin, kept beside the buffer as
two numbers of the poses' dtype (:class:`~dqjax.online.State` ``origin``), so that a push
outside a trace takes any clock in float64 (Unix-epoch seconds with float32 poses), and the
check of a traced push's times against their float type (:data:`CLOCK_RESOLUTION`)."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..checks import device_array, known
from . import default
from .records import State

__all__ = ["CLOCK_RESOLUTION", "REBASE", "rebase", "split", "eager_origin", "traced_origin"]


CLOCK_RESOLUTION = 0.01
"""Seconds: the coarsest spacing of a traced pushed time in its float type that a traced
:meth:`Stream.push` takes (float32 holds 1.4e9 epoch seconds to 128 s); beyond it the poses
released are NaN. A push outside a trace takes any clock (:func:`eager_origin`)."""
REBASE = 64.0
"""Seconds the clock's origin moves by, each time the times after it reach twice it (a
push outside a trace; float32 then holds them to 8 microseconds)."""


def split(x: float, dtype: Any) -> np.ndarray:
    """``x`` (float64) as two numbers of ``dtype`` whose sum is ``x`` to its precision."""
    hi = np.asarray(x, np.float64).astype(dtype)
    return np.asarray([hi, np.float64(x) - np.float64(hi)], np.float64).astype(dtype)


def eager_origin(state: State, t: Any, func: str) -> tuple[State, np.ndarray, np.ndarray, float]:
    """For a push outside a trace: the state with its origin (the first pose's time, moved
    on by :data:`REBASE` as the clock grows), the times ``t`` as seconds after it in the
    poses' dtype, how far the buffer's times move back, and the origin (float64)."""
    dtype = state.t.dtype
    t64 = np.asarray(t, np.float64)
    if not np.all(np.isfinite(t64)):
        raise ValueError(f"{func}: the time is NaN/Inf ({t64!r})")
    n, origin = jax.device_get((state.n, state.origin))
    o = float(t64.reshape(-1)[0]) if int(n) == 0 else float(np.sum(np.asarray(origin, np.float64)))
    rel = t64 - o
    shift = 0.0
    first = float(rel.reshape(-1)[0])
    if first >= 2 * REBASE:  # the origin moves on: the buffer's times stay small
        shift = REBASE * (np.floor(first / REBASE) - 1)
        o, rel = o + shift, rel - shift
    hold = split(o, dtype)
    state = state._replace(origin=device_array(hold))
    o = float(np.sum(hold.astype(np.float64)))
    return state, (t64 - o).astype(dtype), np.asarray(shift, dtype), o


def traced_origin(state: State, t: Array) -> tuple[State, Array, Array]:
    """For a traced push: the state with its origin (the first pose's time), the times ``t``
    after it (taken in ``t``'s own float type, then the poses'), and whether any time is
    held more coarsely than :data:`CLOCK_RESOLUTION` (by its own float type, or by the
    poses' at its offset)."""
    dtype = state.Q.dtype
    t = jnp.asarray(t)
    if not jnp.issubdtype(t.dtype, jnp.floating):
        t = t.astype(dtype)
    first = t.reshape(-1)[0]
    hi = first.astype(dtype)
    start = jnp.stack([hi, (first - hi.astype(t.dtype)).astype(dtype)])
    origin = jnp.where(state.n == 0, start, state.origin)
    rel = ((t - origin[0].astype(t.dtype)) - origin[1].astype(t.dtype)).astype(dtype)
    held = jax.lax.stop_gradient
    gap = jnp.maximum(jnp.spacing(jnp.abs(held(t))).astype(dtype), jnp.spacing(jnp.abs(held(rel))))
    return state._replace(origin=origin), rel, jnp.any(gap > CLOCK_RESOLUTION)


def rebase(state: Any, seconds: float) -> Any:
    """The state with its clock's origin moved ``seconds`` earlier: the times pushed next
    are then ``seconds`` earlier too (a push outside a trace moves the origin itself; a
    stream pushed inside a trace keeps its times small with it)."""
    if isinstance(state, default.Default):
        inner = None if state.state is None else rebase(state.state, seconds)
        return state._replace(t0=state.t0 - float(seconds), state=inner)
    if known(state.origin):
        held = float(np.sum(np.asarray(state.origin, np.float64))) - float(seconds)
        return state._replace(origin=device_array(split(held, state.origin.dtype)))
    return state._replace(origin=state.origin - jnp.asarray([0.0, seconds], state.origin.dtype))
