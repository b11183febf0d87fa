"""TUM files: one pose a line, ``timestamp tx ty tz qx qy qz qw`` (seconds, the scalar last),
``#`` comments; commas are accepted as separators."""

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
    numbers,
    poses_from,
    split_rt,
    stamps_for,
)

__all__ = ["read_tum", "write_tum", "parse_line", "format_line"]

HEADER = "# timestamp tx ty tz qx qy qz qw"
_T, _XYZ, _WXYZ = 0, [1, 2, 3], [7, 4, 5, 6]  # the columns of a line


def parse_line(
    text: str, no: int, source: str = "<stdin>", normalize_tol: float = NORMALIZE_TOL
) -> tuple[str, float, np.ndarray] | None:
    """One line of a TUM stream: ``(stamp as written, t, Q (8,))`` float64, or ``None`` for a
    blank or ``#`` line; errors name ``source`` and the line ``no`` as :func:`read_tum`'s
    do (the order of timestamps is the caller's to check)."""
    s = text.strip()
    if not s or s.startswith("#"):
        return None
    parts = s.replace(",", " ").split()
    if len(parts) != 8:
        raise FormatError(
            f"{source}:{no}: expected 8 columns (t tx ty tz qx qy qz qw), got {len(parts)}"
        )
    a = np.asarray([numbers(source, no, parts)])
    Q = poses_from(source, np.asarray([no]), a[:, _T], a[:, _WXYZ], a[:, _XYZ], normalize_tol)
    return parts[_T], float(a[0, _T]), Q[0]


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
    fields, lines = data_lines(path, lambda k: k == 8, "8 columns (t tx ty tz qx qy qz qw)")
    a = np.asarray([numbers(path, no, p) for no, p in zip(lines, fields, strict=True)])
    t = a[:, _T]
    Q = poses_from(path, np.asarray(lines), t, a[:, _WXYZ], a[:, _XYZ], normalize_tol)
    digits = digits_of(fields, ((0,), (1, 2, 3), (4, 5, 6, 7)))
    return PoseFile(t, Q, "tum", tuple(p[0] for p in fields), digits)


def write_tum(
    path: str | os.PathLike,
    t: np.ndarray,
    Q: np.ndarray,
    overwrite: bool = False,
    like: PoseFile | None = None,
) -> None:
    """Write poses ``Q`` ``(N, 8)`` at times ``t`` ``(N,)`` (seconds) as a TUM file, atomically.
    ``like`` (the input's :class:`PoseFile`) keeps its timestamps as written and its decimal
    places; the default is 9 places."""
    r, tr = split_rt(Q, "write_tum")
    t = check_times(t, len(r), "write_tum")
    if t is None:
        raise ValueError("write_tum: TUM files need timestamps")
    dt, dx, dq = (like.digits if like is not None else Digits()).specs()
    stamps = stamps_for(t, like, dt)
    body = [format_line(s, a, b, dx, dq) for s, a, b in zip(stamps, tr, r, strict=True)]
    atomic_write(path, "\n".join([HEADER, *body]) + "\n", overwrite)
