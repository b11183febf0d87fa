"""Plain CSV with a header that names its columns: a time column (``t``, ``time``,
``timestamp``; optional), the position (``x y z``, ``tx ty tz`` or ``px py pz``) and the
quaternion (``qw qx qy qz`` in any order); names are matched without case or units in
brackets, other columns are ignored. Comma-separated (or whitespace, if no comma)."""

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
    numbers,
    poses_from,
    seconds,
    split_rt,
    stamps_for,
)

__all__ = ["read_csv", "write_csv", "columns"]

TIME = ("t", "time", "timestamp", "stamp", "times")
POSITION = (("x", "y", "z"), ("tx", "ty", "tz"), ("px", "py", "pz"), ("p_x", "p_y", "p_z"))
QUAT = ("qw", "qx", "qy", "qz")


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
    """Read a CSV whose first line names its columns (module doc)."""
    with open(path, encoding="utf-8") as f:
        raw = f.read().splitlines()
    rows = [(no, s.strip()) for no, s in enumerate(raw, start=1) if s.strip()]
    if not rows:
        raise FormatError(f"{path}: no poses (an empty file)")
    hno, head = rows[0]
    cols = columns(_split(head))
    if cols is None:
        raise FormatError(
            f"{path}:{hno}: the header must name x y z (or tx ty tz) and qw qx qy qz, got {head!r}"
        )
    ti, pi, qi = cols
    width = len(_split(head))
    fields, lines = [], []
    for no, s in rows[1:]:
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
    return PoseFile(t, Q, "csv", stamps, digits, unit=unit)


def write_csv(
    path: str | os.PathLike,
    t: np.ndarray | None,
    Q: np.ndarray,
    overwrite: bool = False,
    like: PoseFile | None = None,
) -> None:
    """Write ``t,x,y,z,qw,qx,qy,qz`` (``t`` left out when ``None``) with a header, atomically;
    ``like`` keeps the input's stamps and decimal places (default 9)."""
    r, tr = split_rt(Q, "write_csv")
    t = check_times(t, len(r), "write_csv")
    dt, dx, dq = (like.digits if like is not None else Digits()).specs()
    cells = [
        [f"{v:{dx}}" for v in p] + [f"{v:{dq}}" for v in q] for p, q in zip(tr, r, strict=True)
    ]
    head = ["x", "y", "z", "qw", "qx", "qy", "qz"]
    if t is not None:
        head = ["t", *head]
        cells = [[s, *c] for s, c in zip(stamps_for(t, like, dt), cells, strict=True)]
    atomic_write(path, "\n".join(",".join(c) for c in [head, *cells]) + "\n", overwrite)
