"""Filters saved to and loaded from JSON files.

The file holds the class, its settings (static fields) and its leaves as stored (the
reparameterised values: ``log_scale``, ``log_robust``, ``L``, ... with their dtype), a nested
record (the window, :mod:`dqjax.filters.windowing`) as a class of its own, so
``load(save(f))`` is ``f`` bit for bit::

    {"format": "dqjax.filter", "version": 2, "class": "Loess",
     "static": {"degree": [2, 2], "space": "split", ...},
     "leaves": {"window": {"class": "Seconds", "static": {"max_window": 31},
                           "leaves": {"bandwidth": {"dtype": "float32",
                                                    "value": [0.12, 0.4]}}}, ...},
     "note": "..."}

``note`` is free text (the command line records what the filter was tuned on). Files of
version 1 (the window's settings and leaves in the filter's own: ``max_window``, ``tau``,
``windows``, ``h``, ``bandwidth``) load as the same filter; a setting added since a file
was written takes the value of the filter it described (:data:`ADDED`).
"""

from __future__ import annotations

import json
import os
from typing import Any

import numpy as np

from ..checks import require_known
from ..tools.io.common import atomic_write
from . import fields
from .aliases import METHODS
from .auto import Auto
from .base import Filter, Record
from .windowing import Fixed, Seconds, Soft, Window

__all__ = ["save", "load", "to_dict", "from_dict", "CLASSES"]

FORMAT, VERSION = "dqjax.filter", 2
CLASSES: dict[str, type[Filter]] = {c.__name__: c for c in (*METHODS.values(), Auto)}
WINDOWS: dict[str, type[Window]] = {c.__name__: c for c in (Fixed, Soft, Seconds)}
#: Settings added to a class after files of it were written, each with the value that gives
#: the filter an older file (written without it) described: ``Auto``'s ``min_rate`` (None:
#: chosen at any rate, as before the setting).
ADDED: dict[str, dict[str, Any]] = {"Auto": {"min_rate": None}}


def _plain(v: Any) -> Any:
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, (np.integer, np.floating, np.bool_)):
        return v.item()
    return v


def _static(v: Any) -> Any:
    return tuple(_static(x) for x in v) if isinstance(v, list) else v


def _record(r: Record) -> dict[str, Any]:
    leaves: dict[str, Any] = {}
    for n in r._leaves:
        v = getattr(r, n)
        if isinstance(v, Record):
            leaves[n] = {"class": type(v).__name__, **_record(v)}
        elif v is None:
            leaves[n] = None
        else:
            leaves[n] = {"dtype": str(np.asarray(v).dtype), "value": np.asarray(v).tolist()}
    return {"static": {n: _plain(getattr(r, n)) for n in r._static}, "leaves": leaves}


def to_dict(filt: Filter, note: str = "") -> dict[str, Any]:
    """The JSON-ready description of a concrete filter (module doc)."""
    if not isinstance(filt, Filter):
        raise TypeError(f"save: need a dqjax.filters filter, got {type(filt)!r}")
    require_known(filt, message="save: the filter holds traced values; save it outside jit")
    body = _record(filt)
    return {"format": FORMAT, "version": VERSION, "class": type(filt).__name__, **body,
            "note": note}  # fmt: skip


def _build(cls: type[Record], d: dict[str, Any], source: str, classes: dict[str, Any]) -> Any:
    """The record of class ``cls`` that the ``static`` and ``leaves`` of ``d`` describe."""
    st, lv = d.get("static", {}), d.get("leaves", {})
    if isinstance(st, dict):
        st = {**ADDED.get(cls.__name__, {}), **st}
    for what, given, names in (("settings", st, cls._static), ("leaves", lv, cls._leaves)):
        if not isinstance(given, dict) or set(given) != set(names):
            got = sorted(given) if isinstance(given, dict) else given
            raise ValueError(f"{source}: {cls.__name__} {what} must be {sorted(names)}, got {got}")
    where = f"{source}: {cls.__name__}"
    leaves = []
    for n in cls._leaves:
        v = lv[n]
        if isinstance(v, dict) and "class" in v:
            sub = WINDOWS.get(v["class"])
            if sub is None:
                raise ValueError(
                    f"{source}: unknown window class {v['class']!r}; known: {sorted(WINDOWS)}"
                )
            leaves.append(_build(sub, v, source, classes))
        else:
            leaves.append(None if v is None else fields.array(v, f"{where} {n}"))
    static = tuple(_static(st[n]) for n in cls._static)
    fields.check(cls._fields, {**dict(zip(cls._static, static, strict=True)),
                               **dict(zip(cls._leaves, leaves, strict=True))}, where)  # fmt: skip
    return cls._unflatten(static, leaves)


_V1_WINDOW = {"static": ("max_window", "tau", "windows"), "leaves": ("h", "bandwidth")}


def _from_v1(d: dict[str, Any], cls: type[Filter], source: str) -> dict[str, Any]:
    """A version 1 description as a version 2 one: the window's fields, kept in the
    filter's own in version 1, gathered into its window."""
    if not issubclass(cls, tuple(c for c in CLASSES.values() if "window" in c._leaves)):
        return d
    st, lv = dict(d.get("static", {})), dict(d.get("leaves", {}))
    try:
        win = {k: st.pop(k, None) for k in _V1_WINDOW["static"]}
        h, bw = (lv.pop(k) for k in _V1_WINDOW["leaves"])
    except KeyError as e:
        raise ValueError(f"{source}: a version 1 {cls.__name__} needs the leaf {e}") from None
    if h is not None:
        window = {"class": "Soft", "static": {"max_window": win["max_window"], "tau": win["tau"]},
                  "leaves": {"h": h}}  # fmt: skip
    elif bw is not None:
        window = {"class": "Seconds", "static": {"max_window": win["max_window"]},
                  "leaves": {"bandwidth": bw}}  # fmt: skip
    else:
        sizes = win["windows"] or [win["max_window"]]
        window = {"class": "Fixed", "static": {"sizes": sizes}, "leaves": {}}
    return {**d, "static": st, "leaves": {"window": window, **lv}}


def from_dict(d: dict[str, Any], source: str = "filter") -> Filter:
    """The filter a :func:`to_dict` dictionary describes (version 1 or 2); checks the
    format, the class, the field names and every setting and leaf
    (:mod:`dqjax.filters.fields`), each error naming ``source`` and the field."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ValueError(f"{source}: not a dqjax filter file (format must be {FORMAT!r})")
    if d.get("version") not in (1, VERSION):
        raise ValueError(
            f"{source}: unsupported version {d.get('version')!r} (this reads 1 and {VERSION})"
        )
    cls = CLASSES.get(d.get("class"))
    if cls is None:
        raise ValueError(
            f"{source}: unknown filter class {d.get('class')!r}; known: {sorted(CLASSES)}"
        )
    if d["version"] == 1:
        d = _from_v1(d, cls, source)
    return _build(cls, d, source, CLASSES)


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
