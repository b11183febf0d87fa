"""Plain CSV with a header that names its columns: a time column (``t``, ``time``,
``timestamp``; optional), the position (``x y z``, ``tx ty tz`` or ``px py pz``) and the
quaternion (``qw qx qy qz`` in any order); names are matched without case or units in
brackets, other columns are ignored. Comma-separated (or whitespace, if no comma); ``#``
lines are comments. A file is written back as it came (:mod:`.layout`)."""

from __future__ import annotations

import os
import re

import numpy as np

from .common import (
    NORMALIZE_TOL,
    Digits,
    FormatError,
    PoseFile,
    atomic_write,
    check_times,
    digits_of,
    laid_out,
    numbers,
    poses_from,
    read_text,
    seconds,
    split_rt,
    stamps_for,
)
from .layout import Layout, layout_of

__all__ = ["read_csv", "write_csv", "columns"]

TIME = ("t", "time", "timestamp", "stamp", "times")
POSITION = (("x", "y", "z"), ("tx", "ty", "tz"), ("px", "py", "pz"), ("p_x", "p_y", "p_z"))
QUAT = ("qw", "qx", "qy", "qz")
SLOTS = ("t", "x", "y", "z", *QUAT)
#: How :func:`write_csv` lays out a file that was not read as CSV.
LAYOUT = Layout(head=(",".join(SLOTS),), header=0, sep=",", slots=SLOTS)


def _norm(name: str) -> str:
    return re.sub(r"\[.*?\]|\(.*?\)", "", name).strip().lstrip("#").strip().lower()


def _split(line: str) -> list[str]:
    return [p.strip() for p in line.split(",")] if "," in line else line.split()


def columns(header: list[str]) -> tuple[int | None, list[int], list[int]] | None:
    """Indices of the time column (or ``None``), of ``x y z`` and of ``qw qx qy qz`` in a
    header, or ``None`` when it does not name them."""
    names = [_norm(h) for h in header]
    t = next((names.index(n) for n in TIME if n in names), None)
    pos = next((list(map(names.index, p)) for p in POSITION if all(c in names for c in p)), None)
    q = list(map(names.index, QUAT)) if all(c in names for c in QUAT) else None
    if pos is None or q is None:
        return None
    return t, pos, q


def read_csv(path: str | os.PathLike, normalize_tol: float = NORMALIZE_TOL) -> PoseFile:
    """Read a CSV whose first line (after any ``#`` comments) names its columns (module
    doc); its layout (header, separator, column order, other columns, comments) is kept in
    ``layout`` for :func:`write_csv`."""
    text = read_text(path)
    rows = [(no, s.strip()) for no, s in enumerate(text, start=1) if s.strip()]
    if not rows:
        raise FormatError(f"{path}: no poses (an empty file)")
    at = next((i for i, (_, s) in enumerate(rows) if not s.startswith("#")
               or columns(_split(s)) is not None), len(rows) - 1)  # fmt: skip
    hno, head = rows[at]
    cols = columns(_split(head))
    if cols is None:
        raise FormatError(
            f"{path}:{hno}: the header must name x y z (or tx ty tz) and qw qx qy qz, got {head!r}"
        )
    ti, pi, qi = cols
    width = len(_split(head))
    fields, lines = [], []
    for no, s in rows[at + 1 :]:
        if s.startswith("#"):
            continue
        parts = _split(s)
        if len(parts) != width:
            raise FormatError(
                f"{path}:{no}: expected {width} columns (the header's), got {len(parts)}"
            )
        fields.append(parts)
        lines.append(no)
    if not fields:
        raise FormatError(f"{path}: a header but no poses")
    used = ([ti] if ti is not None else []) + pi + qi
    a = np.asarray(
        [numbers(path, no, [p[c] for c in used]) for no, p in zip(lines, fields, strict=True)]
    )
    off = 1 if ti is not None else 0
    t, unit = seconds(path, a[:, 0]) if ti is not None else (None, "s")
    Q = poses_from(
        path, np.asarray(lines), t, a[:, off + 3 : off + 7], a[:, off : off + 3], normalize_tol
    )
    digits = digits_of(fields, (() if ti is None else (ti,), pi, qi))
    stamps = None if ti is None else tuple(p[ti] for p in fields)
    slots: list[str | None] = [None] * width
    for c, k in zip(used, (["t"] if ti is not None else []) + list(SLOTS[1:]), strict=True):
        slots[c] = k
    layout = layout_of(text, lines, slots, first=hno, header=hno)
    return PoseFile(t, Q, "csv", stamps, digits, unit=unit, layout=layout)


def write_csv(
    path: str | os.PathLike,
    t: np.ndarray | None,
    Q: np.ndarray,
    overwrite: bool = False,
    like: PoseFile | None = None,
) -> None:
    """Write poses ``Q`` ``(N, 8)`` at times ``t`` (seconds; left out when ``None``) as a CSV,
    atomically: by default ``t,x,y,z,qw,qx,qy,qz`` under that header, 9 decimal places;
    ``like`` (a CSV read) keeps its header, separator, column order, decimal places and
    stamps, and, where the poses are its own row for row, its other columns and comments."""
    r, tr = split_rt(Q, "write_csv")
    t = check_times(t, len(r), "write_csv")
    dt, dx, dq = (like.digits if like is not None else Digits()).specs()
    stamps = None if t is None else stamps_for(t, like, dt)
    atomic_write(path, laid_out("csv", LAYOUT, like, t, r, tr, stamps, dx, dq), overwrite)
