"""The learning's defaults, in a module of their own so that the package and its loop both
import them (no import of a package from a module inside it)."""

from __future__ import annotations

__all__ = ["STEPS", "LEARNING_RATE"]

STEPS = 100
"""The optimisation steps of :func:`~dqjax.tune.fit` and ``dqjax tune`` by default."""
LEARNING_RATE = 0.02
"""The adam learning rate of :func:`~dqjax.tune.fit` and ``dqjax tune`` by default."""
