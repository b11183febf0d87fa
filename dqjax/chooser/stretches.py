"""Which poses the default's choice reads from a long sequence (:class:`~dqjax.filters.Auto`,
its module doc, 5): :data:`STRETCHES` contiguous stretches spread evenly over it,
:data:`SAMPLED` poses in all, so that the choice's time and memory do not grow with the
sequence. NumPy."""

from __future__ import annotations

import numpy as np

__all__ = ["SAMPLED", "STRETCHES", "sampled", "joined_times"]

#: The most poses of one sequence the choice reads, and in how many stretches.
SAMPLED, STRETCHES = 1 << 17, 8


def sampled(n: int) -> np.ndarray | None:
    """The indices of the poses the choice reads from a sequence of ``n`` (``None``: all):
    :data:`STRETCHES` contiguous stretches spread evenly over it, :data:`SAMPLED` in all."""
    if n <= SAMPLED:
        return None
    m = SAMPLED // STRETCHES
    starts = np.rint(np.linspace(0, n - m, STRETCHES)).astype(np.int64)
    return (starts[:, None] + np.arange(m)[None, :]).reshape(-1)


def joined_times(t: np.ndarray | None, idx: np.ndarray, step: float) -> np.ndarray:
    """Times for the sampled stretches that keep each stretch's steps and break the grid
    between stretches (a step of half a median step is no whole number of steps)."""
    d = np.ones(len(idx) - 1) * step if t is None else np.diff(t[idx])
    d[np.diff(idx) != 1] = 0.5 * step
    return np.concatenate([[0.0], np.cumsum(d)])
