"""Sliding windows over pose sequences: neighbour offsets, masks, gathered rows and time
offsets.

A window of half-width ``h`` around pose ``i`` holds the neighbours ``i + k`` for the offsets
``k = -h .. h`` (``-h .. 0`` when causal). All windows are gathered at once as static,
shifted views of the edge-padded sequence; neighbours that fall outside the sequence are
replaced by the nearest end pose and get mask weight ``0`` (a truncated window).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

__all__ = [
    "offsets",
    "reach",
    "mask",
    "per_centre",
    "pad",
    "neighbours",
    "rows",
    "per_neighbour",
    "split_rows",
    "time_offsets",
    "window_for_bandwidth",
]


def offsets(half: int, causal: bool = False) -> tuple[int, ...]:
    """Integer offsets of a window of half-width ``half``: ``-half..half`` or ``-half..0``."""
    return tuple(int(k) for k in np.arange(-half, 1 if causal else half + 1))


def reach(offs: tuple[int, ...]) -> tuple[int, int]:
    """``(lo, hi)``: how far the window reaches before and after its centre."""
    return max(0, -min(offs)), max(0, max(offs))


def mask(
    n: Any,
    offs: tuple[int, ...],
    weights: Float[Array, " W"],
    dtype: Any,
    *,
    start: Any = 0,
    length: int | None = None,
    rows: Any = None,
) -> Float[Array, "W length"] | Float[Array, "W B length"]:
    """Neighbour weights ``(W, length)`` for the centres ``start .. start + length`` of a
    sequence of ``n`` poses: 1 where the neighbour exists, times the window's ``weights``
    per offset. ``start`` may be traced; centres at or past ``n`` (padding of a last block)
    get no neighbours.

    ``rows`` ``(B,)``: the valid length of each sequence of a padded batch
    (:mod:`dqjax.engine.ragged`), then ``(W, B, length)``: a valid centre's neighbours are
    those before its sequence's length, a padded centre's those of the whole ``n``."""
    length = n if length is None else length
    centre = start + jnp.arange(length)
    idx = centre[None, :] + jnp.asarray(offs)[:, None]
    centre_ok = centre < n
    if rows is not None:
        r = jnp.asarray(rows)[:, None]
        lim = jnp.where(centre[None, :] < r, r, n)  # (B, length)
        m = (idx[:, None, :] >= 0) & (idx[:, None, :] < lim[None]) & centre_ok[None, None, :]
        return m.astype(dtype) * weights.astype(dtype)[:, None, None]
    m = ((idx >= 0) & (idx < n) & centre_ok[None, :]).astype(dtype)
    return m * weights.astype(dtype)[:, None]


def per_centre(bw: Any, L: int) -> Any:
    """A kernel half-width per sequence ``(B, k)`` as one per centre of ``B`` sequences of
    ``L`` centres: ``(B * L,)`` (``k = 1``) or ``(k, B * L)``; any other as it is (``None``,
    one for all, ``()``, or per block, ``(2,)``)."""
    if bw is None or jnp.ndim(bw) != 2:
        return bw
    cols = jnp.repeat(jnp.asarray(bw), L, axis=0).T  # (k, B * L), as the centres are flat
    return cols[0] if cols.shape[0] == 1 else cols


def pad(x: Array, lo: int, hi: int, extra_b: int = 0, extra_n: int = 0) -> Array:
    """Edge-pad ``(B, N, ...)`` along N by the window's reach (plus ``extra_n`` at the end)
    and along B by ``extra_b`` (NumPy in, NumPy out)."""
    widths = [(0, extra_b), (lo, extra_n + hi)] + [(0, 0)] * (x.ndim - 2)
    return (np if isinstance(x, np.ndarray) else jnp).pad(x, widths, mode="edge")


def neighbours(x: Array, offs: tuple[int, ...], length: int) -> Array:
    """The rows of every offset, ``(W, B, length)``, of padded ``x`` ``(B, length + lo +
    hi)``: one gather, not ``W`` slices stacked (whose graph, fused into each consumer,
    grew the compile time with the window)."""
    lo = reach(offs)[0]
    idx = lo + np.asarray(offs)[:, None] + np.arange(length)[None, :]  # (W, length)
    return jnp.moveaxis(x[:, idx], 1, 0)


def rows(cs: tuple, offs: tuple[int, ...], length: int) -> tuple[tuple, tuple]:
    """Centre components ``(B, length)`` and the neighbours' components ``(W, B, length)``
    (:func:`neighbours`) from padded components ``(B, length + lo + hi)``."""
    lo = reach(offs)[0]
    centre = tuple(c[:, lo : lo + length] for c in cs)
    return centre, tuple(neighbours(c, offs, length) for c in cs)


def per_neighbour(fn: Callable[[tuple, tuple], tuple], x: tuple, ys: tuple) -> Array:
    """``fn(x, y)`` for every neighbour ``y``, ``(W, d, B * L)``: a componentwise map of each
    centre ``x`` (a tuple of ``(B, L)`` arrays) and its neighbours ``ys`` (``(W, B, L)``
    each), as one call of ``fn`` over the stacked window axis: one copy of ``fn``'s graph,
    not ``W`` (the compile time of the whole filter was nearly proportional to the number
    of copies)."""
    out = fn(tuple(c[None] for c in x), ys)
    W = out[0].shape[0]
    return jnp.stack([c.reshape(W, -1) for c in out], axis=1)


def split_rows(p: Array, shape: tuple[int, ...]) -> tuple:
    """``(d, B * L)`` -> ``d`` arrays of ``shape``."""
    return tuple(p[i].reshape(shape) for i in range(p.shape[0]))


def time_offsets(
    Pt: Float[Array, "B S"] | None,
    offs: tuple[int, ...],
    B: int,
    L: int,
    *,
    dtype: Any,
    centre: Float[Array, "B L"] | None = None,
) -> Float[Array, "W n"]:
    """Each neighbour's time offset from its centre, ``(W, B * L)``, from padded timestamps
    ``Pt`` ``(B, L + lo + hi)``; without timestamps the offsets in samples. ``centre``: the
    times the fits are evaluated at, when not the centres' own (``smooth(..., at=)``)."""
    W = len(offs)
    if Pt is None:
        k = jnp.asarray(offs, dtype)[:, None, None]
        return jnp.broadcast_to(k, (W, B, L)).reshape(W, -1)
    lo = reach(offs)[0]
    if centre is None:
        centre = Pt[:, lo : lo + L]
    tau = neighbours(Pt, offs, L) - centre[None]
    return tau.reshape(W, -1).astype(dtype)


def window_for_bandwidth(bw: Any, t: Any, n: int) -> int:
    """The gathered window (an odd count of poses) that covers every neighbour within the
    kernel half-width ``bw`` (seconds with timestamps ``t`` ``(..., N)``, samples without);
    both concrete (a traced bandwidth needs a fixed window: :meth:`Bandwidth.gather
    <dqjax.filters.windowing.Bandwidth.gather>` refuses it)."""
    bw = float(bw)
    if not bw > 0:
        raise ValueError(f"smooth: bandwidth must be positive, got {bw}")
    if t is None:
        side = int(np.ceil(bw)) - 1
    else:
        tn = np.asarray(t, np.float64).reshape(-1, n)
        side = 0
        idx = np.arange(n)
        for row in tn:
            right = np.searchsorted(row, row + bw, side="left") - idx - 1
            left = idx - np.searchsorted(row, row - bw, side="right")
            side = max(side, int(right.max()), int(left.max()))
    # at most n - 1 neighbours each side: a window of up to 2 n - 1 poses, so that a short
    # sequence's first pose sees every later one within the bandwidth (a window of n poses
    # centred on it would see only half of them)
    side = min(max(1, side), max(1, n - 1))
    return 2 * side + 1
