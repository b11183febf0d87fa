"""EuRoC ground-truth CSV: ``#timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z, ...`` (integer
nanoseconds, metres, the scalar first); columns after the quaternion (velocities, biases) are
ignored; a header line starting with ``#`` is optional. A file is written back as it came: its
header, separator, comments and the other columns (:mod:`.layout`)."""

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
    same_stamps,
    split_rt,
)
from .layout import Layout, layout_of

__all__ = ["read_euroc", "write_euroc"]

HEADER = (
    "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z []"  # noqa: E501
)
SLOTS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")
#: How :func:`write_euroc` lays out a file that was not read as EuRoC.
LAYOUT = Layout(head=(HEADER,), header=0, sep=",", slots=SLOTS)


def read_euroc(path: str | os.PathLike, normalize_tol: float = NORMALIZE_TOL) -> PoseFile:
    """Read a EuRoC CSV (module doc); ``t`` in seconds, ``stamps`` the nanoseconds as written.
    Errors name the file and line (fewer than 8 columns, a timestamp that is not an integer
    number of nanoseconds, and the checks of every format)."""
    text = read_text(path)
    fields, lines = data_lines(
        path,
        lambda k: k >= 8,
        "at least 8 comma-separated columns (timestamp [ns], p_x, p_y, p_z, q_w, q_x, q_y, q_z)",
        comma=True,
        text=text,
    )
    for no, parts in zip(lines, fields, strict=True):
        if not parts[0].isdigit():
            raise FormatError(
                f"{path}:{no}: the timestamp {parts[0]!r} is not an integer (nanoseconds)"
            )
    width = len(fields[0])
    slots = (*SLOTS, *[None] * (width - 8))
    names = [no for no, x in enumerate(text[: lines[0] - 1], start=1)
             if x.strip().startswith("#") and x.count(",") == width - 1]  # fmt: skip
    same_width = all(len(p) == width for p in fields)
    layout = layout_of(text, lines, slots if same_width else SLOTS,
                       header=names[-1] if names else None)  # fmt: skip
    fields = [p[:8] for p in fields]
    a = np.asarray([numbers(path, no, p[1:]) for no, p in zip(lines, fields, strict=True)])
    ns = np.asarray([int(p[0]) for p in fields], dtype=np.int64)
    t = (ns - ns[0]) * 1e-9 + ns[0] * 1e-9  # seconds; the exact stamps are kept as strings
    Q = poses_from(path, np.asarray(lines), t, a[:, 3:7], a[:, 0:3], normalize_tol)
    digits = digits_of(fields, ((), (1, 2, 3), (4, 5, 6, 7)))
    return PoseFile(t, Q, "euroc", tuple(p[0] for p in fields), digits, layout=layout)


def write_euroc(
    path: str | os.PathLike,
    t: np.ndarray,
    Q: np.ndarray,
    overwrite: bool = False,
    like: PoseFile | None = None,
) -> None:
    """Write poses at times ``t`` (seconds) as a EuRoC CSV (8 columns), atomically. The
    input's nanosecond stamps are kept when ``t`` is the input's times (``like``), else ``t``
    is rounded to the nanosecond; its decimal places too (default 9), and, where ``like``
    was read as EuRoC, its header, separator and (the poses its own, row for row) its other
    columns, copied as written, and its comments."""
    r, tr = split_rt(Q, "write_euroc")
    t = check_times(t, len(r), "write_euroc")
    if t is None:
        raise ValueError("write_euroc: EuRoC files need timestamps")
    _, dx, dq = (like.digits if like is not None else Digits()).specs()
    if same_stamps(t, like, "ns"):
        stamps = list(like.stamps)  # type: ignore[union-attr, arg-type]
    else:
        stamps = [str(int(round(v * 1e9))) for v in t]
    atomic_write(path, laid_out("euroc", LAYOUT, like, t, r, tr, stamps, dx, dq), overwrite)
