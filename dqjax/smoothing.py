"""The entry point: :func:`smooth` checks the data and applies a filter to it."""

from __future__ import annotations

from typing import Any

from jaxtyping import Array, ArrayLike, Float

from .engine.data import prepare
from .filters import Auto, Filter, make

__all__ = ["smooth", "prepare"]  # prepare: the data checks, from dqjax.engine.data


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
        ``Kalman``, ``Auto``); ``None`` is ``Auto()``, the default: each block's bandwidth
        chosen from the data, a block left as it is without evidence of noise (concrete
        data only: inside ``jit``/``grad`` pass a filter).
      timestamps: ``(..., N)`` seconds, non-decreasing (equal ones are simultaneous
        samples). The kernel is then over time:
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
        filt = Auto()
    elif not isinstance(filt, Filter):
        raise TypeError(f"smooth: filt must be a dqjax.filters filter, got {type(filt)!r}")
    Q, t, concrete = prepare(Q, timestamps, normalize, unit_tol)
    return filt.astype(Q.dtype).apply(Q, t, concrete)
