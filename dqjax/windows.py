"""Sliding windows over pose sequences: neighbour offsets, shifted views and masks.

A window of half-width ``h`` around pose ``i`` holds the neighbours ``i + k`` for the offsets
``k = -h .. h`` (``-h .. 0`` when causal). All windows of a sequence are gathered at once as
static, shifted views of the edge-padded sequence; neighbours that fall outside the sequence
are replaced by the nearest end pose and get mask weight ``0`` (a truncated window).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

__all__ = ["offsets", "shifted", "valid_mask"]


def offsets(half: int, causal: bool = False) -> np.ndarray:
    """Integer offsets of a window of half-width ``half``: ``-half..half`` or ``-half..0``."""
    return np.arange(-half, 1 if causal else half + 1)


def shifted(x: Array, offs: np.ndarray, axis: int = -1) -> list[Array]:
    """``out[j][..., i, ...] = x[..., clip(i + offs[j]), ...]`` along ``axis``, for every ``i``.

    One edge-padded copy of ``x`` and ``len(offs)`` static slices of it.
    """
    axis = axis % x.ndim
    lo, hi = int(max(0, -offs.min())), int(max(0, offs.max()))
    n = x.shape[axis]
    pad = [(0, 0)] * x.ndim
    pad[axis] = (lo, hi)
    P = jnp.pad(x, pad, mode="edge")
    idx = [slice(None)] * x.ndim
    out = []
    for k in offs:
        idx[axis] = slice(lo + int(k), lo + int(k) + n)
        out.append(P[tuple(idx)])
    return out


def valid_mask(n: int, offs: np.ndarray) -> np.ndarray:
    """``(W, n)`` boolean: neighbour ``i + offs[j]`` exists in a sequence of length ``n``."""
    idx = np.arange(n)[None, :] + offs[:, None]
    return (idx >= 0) & (idx < n)
