"""The entry point: :func:`smooth` checks the data and applies a filter to it."""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from .checks import check_finite, check_timestamps, check_unit, float_array, is_concrete
from .filters import Filter, Loess, make
from .geometry import dualquat

__all__ = ["smooth", "prepare"]


def smooth(
    Q: Float[ArrayLike, "*batch N 8"],
    filt: Filter | None = None,
    *,
    timestamps: Float[ArrayLike, "*batch N"] | None = None,
    normalize: bool = False,
    unit_tol: float | None = None,
    method: str | None = None,
    **options: Any,
) -> Float[Array, "*batch N 8"]:
    """Smooth pose sequences ``Q`` ``(..., N, 8)`` (unit dual quaternions, one trajectory per
    leading index) with the filter ``filt``; returns the smoothed poses, same shape and dtype.

    Main arguments:
      Q: the poses.
      filt: a filter from :mod:`dqjax.filters` (``Loess``, ``PCA``, ``WPCA``, ``IRLS``,
        ``Kalman``); ``None`` is ``Loess()``, the default.
      timestamps: ``(..., N)`` seconds, strictly increasing. The kernel is then over time:
        neighbours farther than the kernel half-width (across a gap) get no weight; the
        Kalman filter steps by the time differences.

    Other arguments:
      normalize: project ``Q`` onto the manifold first instead of rejecting non-unit input.
      unit_tol: tolerance of the unit check (default ``1e-4`` float32, ``1e-6`` float64).
      method, **options: the string form, instead of ``filt``:
        ``smooth(Q, method="irls", window=11)`` is ``smooth(Q, dqjax.filters.IRLS(11))``
        (see :func:`dqjax.filters.make`).

    Outside a trace the input is checked and ``ValueError`` names the problem (shape, N < 2,
    window, NaN/Inf with the first bad index, non-unit poses with the index, timestamps).
    Inside ``jit``/``vmap``/``grad`` only shapes and static settings are checked.

    Called on concrete arrays with a concrete filter, ``smooth`` compiles its kernel once per
    filter configuration (cached) and streams the windows through it in blocks of about
    8,192, which keeps the working set in cache. Inside the caller's ``jit``/``grad`` it is
    one traced computation.
    """
    if method is not None or options:
        if filt is not None:
            raise ValueError("smooth: give a filter or method= with its options, not both")
        filt = make(method or "loess", **options)
    elif filt is None:
        filt = Loess()
    elif not isinstance(filt, Filter):
        raise TypeError(f"smooth: filt must be a dqjax.filters filter, got {type(filt)!r}")
    Q, t, concrete = prepare(Q, timestamps, normalize, unit_tol)
    return filt.astype(Q.dtype).apply(Q, t, concrete)


def prepare(
    Q: ArrayLike,
    timestamps: ArrayLike | None = None,
    normalize: bool = False,
    unit_tol: float | None = None,
    func: str = "smooth",
) -> tuple[Array, Array | None, bool]:
    """The checks of :func:`smooth`: returns ``Q`` as a float array (projected onto the
    manifold with ``normalize``), the timestamps as offsets from each sequence's first sample
    in ``Q``'s dtype (or ``None``), and whether ``Q`` is concrete."""
    Q = float_array(Q, 8, "Q", func)
    if Q.ndim < 2:
        raise ValueError(f"{func}: Q must have shape (..., N, 8), got {Q.shape}")
    n = Q.shape[-2]
    if n < 2:
        raise ValueError(f"{func}: need at least N = 2 poses, got N = {n}")
    concrete = is_concrete(Q)
    if concrete:
        Qn = np.asarray(Q)
        check_finite(Qn, "Q", func)
        if not normalize:
            tol = unit_tol if unit_tol is not None else (1e-4 if Q.dtype == jnp.float32 else 1e-6)
            check_unit(Qn, tol, func)
    if normalize:
        Q = dualquat.normalize(Q)
    t = None if timestamps is None else _times(timestamps, Q, func)
    return Q, t, concrete


def _times(timestamps: ArrayLike, Q: Array, func: str) -> Array | np.ndarray:
    """Timestamps ``(..., N)`` as offsets from each sequence's first sample in ``Q``'s dtype
    (epoch times lose their sub-second digits in float32: the shift is made in float64)."""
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
        # NumPy: stays concrete inside a trace (the gathered window can follow it)
        return (t64 - t64[..., :1]).astype(Q.dtype)
    t = jnp.asarray(timestamps)
    if t.shape != Q.shape[:-1]:
        raise ValueError(
            f"{func}: timestamps must have shape {Q.shape[:-1]} (..., N), got {t.shape}"
        )
    return (t - jax.lax.stop_gradient(t[..., :1])).astype(Q.dtype)
