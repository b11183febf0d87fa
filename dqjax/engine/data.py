"""The checks of the data every entry point makes: :func:`prepare` returns the poses as a
float array and the timestamps as offsets from each sequence's first sample."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from ..checks import check_finite, check_timestamps, check_unit, float_array, is_concrete
from ..geometry import dualquat
from . import sharded

__all__ = ["prepare"]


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
    ``Q`` is concrete."""
    Q = float_array(Q, 8, "Q", func)
    if Q.ndim < 2:
        raise ValueError(f"{func}: Q must have shape (..., N, 8), got {Q.shape}")
    n = Q.shape[-2]
    if n < 2:
        raise ValueError(f"{func}: need at least N = 2 poses, got N = {n}")
    concrete = is_concrete(Q)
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
    t = None if timestamps is None else _times(timestamps, Q, func)
    return Q, t, concrete


def _times(timestamps: ArrayLike, Q: Array, func: str) -> Array | np.ndarray:
    """Timestamps ``(..., N)`` as offsets from each sequence's first sample: float64 NumPy
    when concrete (epoch times lose their sub-second digits in float32, and so do the
    offsets of a long sequence), else in ``Q``'s dtype."""
    if is_concrete(timestamps):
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
    return (t - jax.lax.stop_gradient(t[..., :1])).astype(Q.dtype)
