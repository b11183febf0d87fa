"""The checks of the data every entry point makes: :func:`prepare` returns the poses as a
float array and the timestamps as offsets from each sequence's first sample."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from ..checks import check_finite, check_timestamps, check_unit, float_array, known
from ..geometry import dualquat
from . import sharded

__all__ = ["prepare", "TIME_RESOLUTION", "unresolved"]


TIME_RESOLUTION = 0.1
"""The coarsest rounding of a traced time, as a fraction of the median step between samples,
that a fit takes (:func:`unresolved`): float32 holds times to a tenth of a 20 Hz step up to
about 65,000 s, and Unix-epoch seconds only to 128 s."""


def prepare(
    Q: ArrayLike,
    timestamps: ArrayLike | None = None,
    normalize: bool = False,
    unit_tol: float | None = None,
    func: str = "smooth",
) -> tuple[Array, Array | None, bool]:
    """The checks of :func:`smooth`: returns ``Q`` as a float array (projected onto the
    manifold with ``normalize``), the timestamps as offsets from each sequence's first sample
    (or ``None``): float64 NumPy when they are concrete, else in ``Q``'s dtype; and whether
    ``Q`` (as a JAX array: NumPy poses are traced inside the caller's ``jit``) and the
    timestamps are both concrete."""
    Q = float_array(Q, 8, "Q", func)
    if Q.ndim < 2:
        raise ValueError(f"{func}: Q must have shape (..., N, 8), got {Q.shape}")
    n = Q.shape[-2]
    if n < 2:
        raise ValueError(f"{func}: need at least N = 2 poses, got N = {n}")
    concrete, timed = known(Q), known(timestamps)  # Q as a JAX array: traced in a jit
    if concrete:
        tol = None
        if not normalize:
            tol = unit_tol if unit_tol is not None else (1e-4 if Q.dtype == jnp.float32 else 1e-6)
        # a sharded Q is checked where it lies; it is gathered only to name a bad pose
        if sharded.spec_of(Q) is None or sharded.any_bad(Q, tol):
            Qn = np.asarray(Q)
            check_finite(Qn, "Q", func)
            if tol is not None:
                check_unit(Qn, tol, func)
    if normalize:
        Q = dualquat.normalize(Q)
    t = None if timestamps is None else _times(timestamps, Q, func, timed)
    return Q, t, concrete and timed


def _times(timestamps: ArrayLike, Q: Array, func: str, concrete: bool) -> Array | np.ndarray:
    """Timestamps ``(..., N)`` as offsets from each sequence's first sample: float64 NumPy
    where ``concrete`` (epoch times lose their sub-second digits in float32, and so do the
    offsets of a long sequence), else in ``Q``'s dtype."""
    if concrete:
        t64 = np.asarray(timestamps, np.float64)
        if t64.shape != Q.shape[:-1]:
            try:
                t64 = np.broadcast_to(t64, Q.shape[:-1])
            except ValueError:
                raise ValueError(
                    f"{func}: timestamps must have shape {Q.shape[:-1]} (..., N), got {t64.shape}"
                ) from None
        check_timestamps(t64, func)
        # NumPy, float64: stays concrete inside a trace (the gathered window can follow it),
        # and keeps its digits on long sequences (float32 offsets 10,000 s from the start
        # resolve 1e-3 s); consumers take differences first, then Q's dtype
        return t64 - t64[..., :1]
    t = jnp.asarray(timestamps)
    if t.shape != Q.shape[:-1]:
        raise ValueError(
            f"{func}: timestamps must have shape {Q.shape[:-1]} (..., N), got {t.shape}"
        )
    off = (t - jax.lax.stop_gradient(t[..., :1])).astype(Q.dtype)
    if not jnp.issubdtype(t.dtype, jnp.floating):
        return off
    bad = unresolved(t, off)  # NaN, not a finite wrong pose: nothing can be raised here
    return jnp.where(bad[..., None], jnp.asarray(jnp.nan, off.dtype), off)


def unresolved(t: Array, *held: Array) -> Array:
    """Whether the traced times ``t`` ``(..., N)`` (and ``held``, the same times or queries
    as a fit takes them, offsets in the poses' dtype, shapes ``(..., M)``) are rounded by
    their float type to more than :data:`TIME_RESOLUTION` of the median step of ``t``:
    ``(...)`` booleans. Float32 epoch seconds (about 1.4e9, held to 128 s) are; seconds since
    the start of a run are. The check is computed in the trace, so the program stays one
    for every clock (module doc of :mod:`dqjax.smoothing`: the remedy)."""
    t = jax.lax.stop_gradient(t)
    step = jnp.median(jnp.diff(t, axis=-1), axis=-1)
    worst = jnp.spacing(jnp.max(jnp.abs(t), axis=-1)).astype(step.dtype)
    for x in held:
        x = jax.lax.stop_gradient(x)
        worst = jnp.maximum(worst, jnp.spacing(jnp.max(jnp.abs(x), axis=-1)).astype(step.dtype))
    return ~(worst <= TIME_RESOLUTION * step)  # a step of 0 (times lost) is unresolved too
