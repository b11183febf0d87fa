"""What a stored filter may hold: one check per setting and leaf, declared beside each class
(``Record._fields``) and applied where a filter is built from a description that did not go
through its constructor (:mod:`dqjax.filters.store`: a filter file is input too).

A check is a function of the value that returns ``None`` (valid) or the problem in words;
:func:`check` names the file, the class and the field. The constructors validate the user's
values in their own forms (``robust_c``, ``scale``); these check the stored forms
(``log_robust``, ``log_scale``), with the same bounds: :data:`MAX_ITERS` and
:data:`MAX_WINDOW` bound the work a file can ask for.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["MAX_ITERS", "MAX_WINDOW", "MAX_LOG", "Check", "check", "array", "flag", "choice",
           "count", "odd", "number", "tuple_of", "increasing", "distinct", "one_window",
           "optional", "leaf", "log_leaf"]  # fmt: skip

MAX_ITERS = 1000
"""The most robust reweighting steps a filter takes (Loess's default is 3, IRLS's 10)."""
MAX_WINDOW = 100_001
"""The most poses a window gathers."""
MAX_LOG = 30.0
"""The largest magnitude of a stored logarithm (``log_scale``, ``log_robust``,
``log_noise``): ``exp(30)`` is 1e13, beyond any scale, cut-off or noise a pose stream has,
and finite in float32 squared."""

Check = Callable[[Any], "str | None"]


def _is_int(v: Any) -> bool:
    return isinstance(v, (int, np.integer)) and not isinstance(v, bool)


def _is_real(v: Any) -> bool:
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)


def log_leaf(shapes: tuple[tuple[int, ...], ...]) -> Check:
    """A stored logarithm: :func:`leaf` within ``[-MAX_LOG, MAX_LOG]``."""
    return leaf(shapes, -MAX_LOG, MAX_LOG)


def flag(v: Any) -> str | None:
    return None if isinstance(v, bool) else "must be true or false"


def choice(*options: Any) -> Check:
    def ok(v: Any) -> str | None:
        if not any(v == o and isinstance(v, bool) == isinstance(o, bool) for o in options):
            return f"must be one of {', '.join(repr(o) for o in options)}"
        return None

    return ok


def count(lo: int, hi: int) -> Check:
    def ok(v: Any) -> str | None:
        return None if _is_int(v) and lo <= v <= hi else f"must be an integer in [{lo}, {hi}]"

    return ok


def odd(lo: int, hi: int = MAX_WINDOW) -> Check:
    def ok(v: Any) -> str | None:
        if _is_int(v) and lo <= v <= hi and v % 2 == 1:
            return None
        return f"must be an odd integer in [{lo}, {hi}]"

    return ok


def number(lo: float = -np.inf, hi: float = np.inf, open_lo: bool = False) -> Check:
    """A finite real number in ``[lo, hi]`` (``(lo, hi]`` with ``open_lo``)."""

    def ok(v: Any) -> str | None:
        good = _is_real(v) and np.isfinite(v) and (v > lo if open_lo else v >= lo) and v <= hi
        if good:
            return None
        where = f"{'(' if open_lo else '['}{lo:g}, {hi:g}]"
        return f"must be a finite number in {where}"

    return ok


def tuple_of(item: Check, lo: int, hi: int) -> Check:
    """A list of ``lo`` to ``hi`` items, each passing ``item``."""

    def ok(v: Any) -> str | None:
        if not isinstance(v, (tuple, list)) or not lo <= len(v) <= hi:
            return f"must be a list of {lo} to {hi} items" if lo != hi else f"must be {lo} items"
        for k, x in enumerate(v):
            bad = item(x)
            if bad:
                return f"item {k} ({x!r}) {bad}"
        return None

    return ok


def increasing(item: Check, lo: int, hi: int) -> Check:
    """:func:`tuple_of`, strictly increasing."""
    base = tuple_of(item, lo, hi)

    def ok(v: Any) -> str | None:
        bad = base(v)
        if bad or all(a < b for a, b in zip(v, v[1:], strict=False)):
            return bad
        return "must be increasing"

    return ok


def distinct(item: Check, lo: int, hi: int) -> Check:
    """:func:`tuple_of`, no item twice."""
    base = tuple_of(item, lo, hi)
    return lambda v: base(v) or (None if len(set(v)) == len(v) else "must be distinct")


def one_window(w: Any) -> str | None:
    """A window for both blocks: not a pair of sizes or of bandwidths (those are Loess's)."""
    paired = getattr(w, "paired", False) or np.ndim(getattr(w, "bandwidth", 0)) > 0
    return "must be one window for both blocks (a pair is Loess's)" if paired else None


def optional(inner: Check) -> Check:
    return lambda v: None if v is None else inner(v)


def leaf(shapes: tuple[tuple[int, ...], ...], lo: float = -np.inf, hi: float = np.inf,
         open_lo: bool = False) -> Check:  # fmt: skip
    """A stored array (its ``{"dtype", "value"}`` already read, :func:`array`) of one of
    ``shapes``, finite, within ``[lo, hi]`` (``(lo, hi]`` with ``open_lo``)."""

    def ok(v: Any) -> str | None:
        x = np.asarray(v)
        if x.shape not in shapes:
            return f"must have shape {' or '.join(str(s) for s in shapes)}, got {x.shape}"
        if not np.all(np.isfinite(x)):
            return "must be finite"
        if np.any(x <= lo if open_lo else x < lo) or np.any(x > hi):
            return f"must be within {'(' if open_lo else '['}{lo:g}, {hi:g}], got {x.tolist()!r}"
        return None

    return ok


FLOATS = ("float16", "float32", "float64")


def array(v: Any, where: str) -> np.ndarray:
    """A stored leaf ``{"dtype": ..., "value": ...}`` as an array: a floating dtype, numbers
    only (``where`` names the field in the error)."""
    if not isinstance(v, dict) or set(v) != {"dtype", "value"}:
        raise ValueError(f'{where} must be {{"dtype": ..., "value": ...}}, got {v!r}')
    if v["dtype"] not in FLOATS:
        raise ValueError(f"{where}: dtype must be one of {', '.join(FLOATS)}, got {v['dtype']!r}")
    try:
        raw = np.asarray(v["value"], dtype=object)
        x = np.asarray(v["value"], dtype=np.dtype(v["dtype"]))
    except (TypeError, ValueError):
        raise ValueError(f"{where}: value must be numbers, got {v['value']!r}") from None
    if any(isinstance(e, bool) for e in raw.ravel()):
        raise ValueError(f"{where}: value must be numbers, got {v['value']!r}")
    return x


def check(fields: dict[str, Check], values: dict[str, Any], where: str) -> None:
    """Raise ``ValueError`` naming ``where`` and the field for the first value that fails
    its check in ``fields``."""
    for name, ok in fields.items():
        bad = ok(values[name])
        if bad:
            raise ValueError(f"{where} {name} {bad}, got {values[name]!r}"
                             if "got" not in bad else f"{where} {name} {bad}")  # fmt: skip
