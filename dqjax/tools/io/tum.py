"""TUM files: one pose a line, ``timestamp tx ty tz qx qy qz qw`` (seconds, the scalar last),
``#`` comments; commas are accepted as separators."""

from __future__ import annotations

import os

import numpy as np

from .common import (
    NORMALIZE_TOL,
    Digits,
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

__all__ = ["read_tum", "write_tum"]

HEADER = "# timestamp tx ty tz qx qy qz qw"


def read_tum(path: str | os.PathLike, normalize_tol: float = NORMALIZE_TOL) -> PoseFile:
    """Read a TUM file (module doc). Errors name the file and line: a wrong column count, a
    field that is not a number, NaN/Inf, an empty file, a decreasing timestamp, a quaternion
    far from unit length (nearer than ``normalize_tol`` ones are normalised)."""
    fields, lines = data_lines(path, lambda k: k == 8, "8 columns (t tx ty tz qx qy qz qw)")
    a = np.asarray([numbers(path, no, p) for no, p in zip(lines, fields, strict=True)])
    t = a[:, 0]
    r = a[:, [7, 4, 5, 6]]
    Q = poses_from(path, np.asarray(lines), t, r, a[:, 1:4], normalize_tol)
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
    body = [
        f"{s} {x:{dx}} {y:{dx}} {z:{dx}} {qx:{dq}} {qy:{dq}} {qz:{dq}} {qw:{dq}}"
        for s, (x, y, z), (qw, qx, qy, qz) in zip(stamps, tr, r, strict=True)
    ]
    atomic_write(path, "\n".join([HEADER, *body]) + "\n", overwrite)
