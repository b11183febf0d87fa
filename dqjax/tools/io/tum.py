"""TUM files: one pose a line, ``timestamp tx ty tz qx qy qz qw`` (seconds, the scalar last),
``#`` comments; commas are accepted as separators. A file is written back as it came: its
comments where they stood, its separator (:mod:`.layout`)."""

from __future__ import annotations

import os

import numpy as np

from .common import (
    NORMALIZE_TOL,
    Digits,
    FormatError,
    PoseFile,
    atomic_write,
    check_times,
    data_lines,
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

__all__ = ["read_tum", "write_tum", "parse_lines", "format_line"]

HEADER = "# timestamp tx ty tz qx qy qz qw"
_T, _XYZ, _WXYZ = 0, [1, 2, 3], [7, 4, 5, 6]  # the columns of a line
SLOTS = ("t", "x", "y", "z", "qx", "qy", "qz", "qw")
#: How :func:`write_tum` lays out a file that was not read as TUM.
LAYOUT = Layout(head=(HEADER,), slots=SLOTS)


def parse_lines(
    texts: list[str], first: int = 1, source: str = "<stdin>", normalize_tol: float = NORMALIZE_TOL
) -> tuple[list[str], np.ndarray, np.ndarray, list[int]]:
    """Lines of a TUM stream, the first of them line ``first``: the stamps as written, the
    times ``(K,)`` and poses ``(K, 8)`` float64 of the data lines (blank and ``#`` lines
    skipped) and their line numbers; errors name ``source`` and the line as
    :func:`read_tum`'s do (the order of timestamps is the caller's to check, across lines
    read apart)."""
    fields, lines = [], []
    for no, text in enumerate(texts, start=first):
        s = text.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        if len(parts) != 8:
            raise FormatError(
                f"{source}:{no}: expected 8 columns (t tx ty tz qx qy qz qw), got {len(parts)}"
            )
        fields.append(parts)
        lines.append(no)
    if not fields:
        return [], np.zeros(0), np.zeros((0, 8)), []
    try:
        a = np.asarray(fields, np.float64)
    except ValueError:  # the line and column named
        a = np.asarray([numbers(source, no, p) for no, p in zip(lines, fields, strict=True)])
    Q = poses_from(source, np.asarray(lines), None, a[:, _WXYZ], a[:, _XYZ], normalize_tol)
    bad = ~np.isfinite(a[:, _T])
    if bad.any():
        raise FormatError(f"{source}:{lines[int(np.argmax(bad))]}: NaN or Inf")
    return [p[_T] for p in fields], a[:, _T], Q, lines


def format_line(
    stamp: str, xyz: np.ndarray, wxyz: np.ndarray, dx: str = ".9f", dq: str = ".9f"
) -> str:
    """A TUM line of a pose: its stamp as written, the translation and the rotation (wxyz)."""
    (x, y, z), (qw, qx, qy, qz) = xyz, wxyz
    return f"{stamp} {x:{dx}} {y:{dx}} {z:{dx}} {qx:{dq}} {qy:{dq}} {qz:{dq}} {qw:{dq}}"


def read_tum(path: str | os.PathLike, normalize_tol: float = NORMALIZE_TOL) -> PoseFile:
    """Read a TUM file (module doc). Errors name the file and line: a wrong column count, a
    field that is not a number, NaN/Inf, an empty file, a decreasing timestamp, a quaternion
    far from unit length (nearer than ``normalize_tol`` ones are normalised)."""
    text = read_text(path)
    fields, lines = data_lines(path, lambda k: k == 8, "8 columns (t tx ty tz qx qy qz qw)",
                               text=text)  # fmt: skip
    a = np.asarray([numbers(path, no, p) for no, p in zip(lines, fields, strict=True)])
    t, unit = seconds(path, a[:, _T])
    Q = poses_from(path, np.asarray(lines), t, a[:, _WXYZ], a[:, _XYZ], normalize_tol)
    digits = digits_of(fields, ((0,), (1, 2, 3), (4, 5, 6, 7)))
    layout = layout_of(text, lines, SLOTS)
    return PoseFile(t, Q, "tum", tuple(p[0] for p in fields), digits, unit=unit, layout=layout)


def write_tum(
    path: str | os.PathLike,
    t: np.ndarray,
    Q: np.ndarray,
    overwrite: bool = False,
    like: PoseFile | None = None,
) -> None:
    """Write poses ``Q`` ``(N, 8)`` at times ``t`` ``(N,)`` (seconds) as a TUM file, atomically.
    ``like`` (the input's :class:`PoseFile`) keeps its timestamps as written, its decimal
    places, its separator and its comments (where the poses are its own, row for row); the
    default is 9 places, separated by spaces, under :data:`HEADER`."""
    r, tr = split_rt(Q, "write_tum")
    t = check_times(t, len(r), "write_tum")
    if t is None:
        raise ValueError("write_tum: TUM files need timestamps")
    dt, dx, dq = (like.digits if like is not None else Digits()).specs()
    text = laid_out("tum", LAYOUT, like, t, r, tr, stamps_for(t, like, dt), dx, dq)
    atomic_write(path, text, overwrite)
