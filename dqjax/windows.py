"""Sliding windows over pose sequences: the neighbour offsets.

A window of half-width ``h`` around pose ``i`` holds the neighbours ``i + k`` for the offsets
``k = -h .. h`` (``-h .. 0`` when causal). :mod:`dqjax.smooth` gathers all windows at once as
static, shifted views of the edge-padded sequence; neighbours that fall outside the sequence
are replaced by the nearest end pose and get mask weight ``0`` (a truncated window).
"""

from __future__ import annotations

import numpy as np

__all__ = ["offsets"]


def offsets(half: int, causal: bool = False) -> np.ndarray:
    """Integer offsets of a window of half-width ``half``: ``-half..half`` or ``-half..0``."""
    return np.arange(-half, 1 if causal else half + 1)
