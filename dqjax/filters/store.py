"""Filters saved to and loaded from JSON files.

The file holds the class, its settings (static fields) and its leaves as stored (the
reparameterised values: ``log_scale``, ``log_robust``, ``L``, ... with their dtype), so
``load(save(f))`` is ``f`` bit for bit::

    {"format": "dqjax.filter", "version": 1, "class": "Loess",
     "static": {"max_window": 31, "degree": [2, 2], ...},
     "leaves": {"bandwidth": {"dtype": "float32", "value": [0.12, 0.4]}, "h": null, ...},
     "note": "..."}

``note`` is free text (the command line records what the filter was tuned on).
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from ..tools.io.common import atomic_write
from .aliases import METHODS
from .auto import Auto
from .base import Filter

__all__ = ["save", "load", "to_dict", "from_dict", "CLASSES"]

FORMAT, VERSION = "dqjax.filter", 1
CLASSES: dict[str, type[Filter]] = {c.__name__: c for c in (*METHODS.values(), Auto)}


def _plain(v: Any) -> Any:
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, (np.integer, np.floating, np.bool_)):
        return v.item()
    return v


def _static(v: Any) -> Any:
    return tuple(_static(x) for x in v) if isinstance(v, list) else v


def to_dict(filt: Filter, note: str = "") -> dict[str, Any]:
    """The JSON-ready description of a concrete filter (module doc)."""
    if not isinstance(filt, Filter):
        raise TypeError(f"save: need a dqjax.filters filter, got {type(filt)!r}")
    if not filt.is_concrete():
        raise ValueError("save: the filter holds traced values; save it outside jit")
    leaves = {}
    for n in filt._leaves:
        v = getattr(filt, n)
        leaves[n] = (
            None
            if v is None
            else {
                "dtype": str(np.asarray(v).dtype),
                "value": np.asarray(v).tolist(),
            }
        )
    return {
        "format": FORMAT,
        "version": VERSION,
        "class": type(filt).__name__,
        "static": {n: _plain(getattr(filt, n)) for n in filt._static},
        "leaves": leaves,
        "note": note,
    }


def from_dict(d: dict[str, Any], source: str = "filter") -> Filter:
    """The filter a :func:`to_dict` dictionary describes; checks the format, the class, the
    field names and that every leaf is finite."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"{source}: not a dqjax filter file (format must be {FORMAT!r})")
    if d.get("version") != VERSION:
        raise ValueError(f"{source}: unsupported version {d.get('version')!r} (this is {VERSION})")
    cls = CLASSES.get(d.get("class"))
    if cls is None:
        raise ValueError(
            f"{source}: unknown filter class {d.get('class')!r}; known: {sorted(CLASSES)}"
        )
    st, lv = d.get("static", {}), d.get("leaves", {})
    for what, given, names in (("settings", st, cls._static), ("leaves", lv, cls._leaves)):
        if set(given) != set(names):
            raise ValueError(
                f"{source}: {cls.__name__} {what} must be {sorted(names)}, got {sorted(given)}"
            )
    leaves = []
    for n in cls._leaves:
        v = lv[n]
        if v is None:
            leaves.append(None)
            continue
        x = np.asarray(v["value"], dtype=np.dtype(v["dtype"]))
        if not np.all(np.isfinite(x)):
            raise ValueError(f"{source}: leaf {n} is not finite")
        leaves.append(x)
    return cls._unflatten(tuple(_static(st[n]) for n in cls._static), leaves)


def save(filt: Filter, path: str | os.PathLike, *, note: str = "", overwrite: bool = False) -> None:
    """Write ``filt`` to the JSON file ``path`` (atomically: :func:`dqjax.io.atomic_write`);
    an existing file is kept unless ``overwrite``."""
    atomic_write(path, json.dumps(to_dict(filt, note), indent=1) + "\n", overwrite)


def load(path: str | os.PathLike) -> Filter:
    """The filter saved in the JSON file ``path``."""
    try:
        with open(path, encoding="utf-8") as f:
            d = json.load(f)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}:{e.lineno}: not valid JSON ({e.msg})") from None
    return from_dict(d, str(path))
