"""Timing helpers shared by the benchmarks: best-of-k wall time of a jitted call."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import jax


def best_time(fn: Callable[..., Any], *args: Any, repeat: int = 5) -> float:
    """Best wall time (seconds) over ``repeat`` runs, after one warm-up (compile) run."""
    jax.block_until_ready(fn(*args))
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        best = min(best, time.perf_counter() - t0)
    return best
