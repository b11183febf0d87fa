"""The string form: :func:`make` builds a filter from a method name and that method's
options, as optax's ``adam`` is built from its parts. ``dqjax.smooth(Q, method="irls",
window=11)`` calls it, so one-liners stay one line."""

from __future__ import annotations

from typing import Any

from .base import Filter
from .kalman import Kalman
from .lines import IRLS, PCA, WPCA
from .loess import Loess

__all__ = ["METHODS", "make"]

METHODS: dict[str, type[Filter]] = {
    "loess": Loess,
    "pca": PCA,
    "wpca": WPCA,
    "irls": IRLS,
    "kalman": Kalman,
}
"""Each method's name (the string form, :func:`make`) and its filter class."""

_WINDOWED = ("window", "max_window", "tau", "bandwidth", "causal", "space", "scale")
OPTIONS: dict[str, tuple[str, ...]] = {
    "pca": _WINDOWED + ("placement", "dtype"),
    "wpca": _WINDOWED + ("placement", "metric", "dtype"),
    "irls": _WINDOWED + ("placement", "metric", "iters", "delta", "dtype"),
    "loess": _WINDOWED + ("degree", "robust", "robust_c", "iters", "metric", "dtype"),
    "kalman": ("noise", "rts", "causal", "dtype"),
}


def make(method: str = "loess", **options: Any) -> Filter:
    """The filter for ``method`` (``"loess"``, ``"pca"``, ``"wpca"``, ``"irls"`` or
    ``"kalman"``) with ``options`` (the keyword arguments of its class; ``None`` means not
    given). An option that does not belong to the method is an error that says which methods
    take it."""
    if method not in METHODS:
        raise ValueError(f"smooth: method must be one of {tuple(METHODS)}, got {method!r}")
    given = {k: v for k, v in options.items() if v is not None}
    for name in given:
        if name not in OPTIONS[method]:
            takers = [m for m, opts in OPTIONS.items() if name in opts]
            if not takers:
                raise TypeError(f"smooth: unknown option {name!r}")
            raise ValueError(
                f"smooth: {name} applies to method={' or '.join(map(repr, takers))} only, "
                f"not to method={method!r}"
            )
    if method == "kalman":
        if given.pop("causal", False) and given.get("rts", False):
            raise ValueError(
                "smooth: the RTS smoother is not causal; use rts=False with causal=True"
            )
    return METHODS[method](**given)
