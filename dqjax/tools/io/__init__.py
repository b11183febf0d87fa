"""Trajectory files: one reader and one writer per format, and :func:`read` / :func:`write`
that pick the format (given, or guessed from the file and reported in ``PoseFile.format``).

| format | module | a line | times |
|---|---|---|---|
| ``tum`` | :mod:`.tum` | ``t tx ty tz qx qy qz qw`` | seconds |
| ``kitti`` | :mod:`.kitti` | the 3x4 matrix ``[R | t]``, row-major | an optional times file |
| ``euroc`` | :mod:`.euroc` | ``t_ns, px, py, pz, qw, qx, qy, qz[, ...]`` | integer nanoseconds |
| ``csv`` | :mod:`.table` | columns named by the header | a ``t``/``time`` column, optional |

Beside any of them, a covariance file (:mod:`.cov`: each pose's 6x6 covariance, 21 entries a
line, and optionally its increment's) is read into ``PoseFile.cov`` (``cov_increments``) and
written by :func:`write_covariance`; :func:`to_ros` and :func:`from_ros` convert to and from
ROS's convention.

Robot recordings (ROS 1 bags, ROS 2 bags, MCAP files; the ``ros`` extra): :func:`read_bag`
reads one topic's poses (``format="bag"``, the stamps in integer nanoseconds) with their
frames and covariance, :func:`write_bag` writes a copy with new poses as a new topic, and
:func:`topics` lists a recording (:mod:`.ros`).

Readers return a :class:`PoseFile`: ``t`` (seconds, float64, or ``None``), ``Q`` ``(N, 8)``
(signs made continuous), ``format``, the ``stamps`` as written, the input's decimal places
and, for the text formats with comments (TUM, EuRoC, CSV), its ``layout``
(:mod:`.layout`): a file written back with ``like=`` comes as it came, its header,
separator, column order, other columns and comments kept, and a pose left as it is
written as it was. A malformed file raises :class:`FormatError`
(a ``ValueError``) whose message starts with ``path:line:``. Writes are atomic (a temporary
file renamed into place) and never replace an existing file unless ``overwrite=True``.
"""

from __future__ import annotations

import os

import numpy as np

from .common import KINDS, Digits, FormatError, PoseFile, atomic_write, not_text
from .cov import Covariances, covariance_path, from_ros, read_covariance, to_ros, write_covariance
from .euroc import read_euroc, write_euroc
from .kitti import read_kitti, read_times, times_path, write_kitti
from .results import write_results
from .ros import BagPoses, read_bag, topics, write_bag
from .table import columns, read_csv, write_csv
from .tum import read_tum, write_tum

__all__ = [
    "Covariances",
    "covariance_path",
    "read_covariance",
    "write_covariance",
    "to_ros",
    "from_ros",
    "FORMATS",
    "PoseFile",
    "FormatError",
    "Digits",
    "read",
    "write",
    "guess",
    "read_tum",
    "write_tum",
    "read_kitti",
    "write_kitti",
    "read_times",
    "times_path",
    "read_euroc",
    "write_euroc",
    "read_csv",
    "write_csv",
    "write_results",
    "atomic_write",
    "BagPoses",
    "read_bag",
    "write_bag",
    "topics",
]

FORMATS = ("tum", "kitti", "euroc", "csv")
"""The file formats :func:`read` and :func:`write` know (bags apart)."""


def _split(line: str) -> list[str]:
    return [p.strip() for p in line.split(",")] if "," in line else line.split()


def guess(path: str | os.PathLike) -> str:
    """The format of a file, from its first lines: a header naming its columns is ``csv``
    (``euroc`` when it names EuRoC's); data lines of 8 numbers are ``tum``, of 12 ``kitti``,
    of 8 or more comma-separated with an integer nanosecond stamp ``euroc``."""
    first_comment, data = None, None
    try:
        with open(path, encoding="utf-8") as f:
            for no, line in enumerate(f, start=1):
                s = line.strip()
                if not s:
                    continue
                if s.startswith("#"):
                    first_comment = first_comment or s
                    continue
                data = (no, s)
                break
    except UnicodeDecodeError as e:
        raise not_text(path, e) from None
    if data is None:
        raise FormatError(f"{path}: no poses (an empty file, or only comments): give {KINDS}")
    no, s = data
    parts = _split(s)
    if any(c.isalpha() and c.lower() != "e" for c in s.replace("nan", "").replace("inf", "")):
        if columns(parts) is not None:
            return "csv"
        raise FormatError(
            f"{path}:{no}: cannot tell the format: a header that does not name x y z and "
            f"qw qx qy qz ({s[:60]!r}); give the format"
        )
    head = (first_comment or "").lower()
    if (
        "," in s
        and len(parts) >= 8
        and parts[0].isdigit()
        and (len(parts[0]) >= 15 or "[ns]" in head)
    ):
        return "euroc"
    if len(parts) == 8:
        return "tum"
    if len(parts) == 12:
        return "kitti"
    raise FormatError(
        f"{path}:{no}: cannot tell the format from {len(parts)} columns (TUM has 8, KITTI 12, "
        "EuRoC 8 or more with nanosecond stamps); give the format"
    )


def read(
    path: str | os.PathLike,
    format: str | None = None,
    *,
    times: str | os.PathLike | None = None,
) -> PoseFile:
    """Read a trajectory file in ``format`` (one of :data:`FORMATS`; default: :func:`guess`).
    ``times``: KITTI's times file. A covariance file beside it (:func:`covariance_path`) is
    read too, into the result's ``cov``: it must hold a covariance for every pose, at the
    poses' times."""
    fmt = guess(path) if format is None else format
    if fmt not in FORMATS:
        raise ValueError(f"io.read: unknown format {format!r}; known: {', '.join(FORMATS)}")
    if times is not None and fmt != "kitti":
        raise ValueError(f"io.read: a times file is for KITTI poses, not {fmt}")
    if fmt == "tum":
        f = read_tum(path)
    elif fmt == "kitti":
        f = read_kitti(path, times)
    elif fmt == "euroc":
        f = read_euroc(path)
    else:
        f = read_csv(path)
    beside = covariance_path(path)
    if os.path.abspath(beside) == os.path.abspath(path) or not os.path.isfile(beside):
        return f
    tc, C, inc = read_covariance(beside, len(f.Q))
    if f.t is not None and not np.allclose(tc, f.t, rtol=0, atol=1e-6):
        k = int(np.argmax(~np.isclose(tc, f.t, rtol=0, atol=1e-6)))
        raise FormatError(f"{beside}: covariance {k + 1} is at {tc[k]!r} s, its pose at {f.t[k]!r}")
    return PoseFile(f.t, f.Q, f.format, f.stamps, f.digits, C, inc, f.unit, f.layout)


def write(
    path: str | os.PathLike,
    t: np.ndarray | None,
    Q: np.ndarray,
    format: str | None = None,
    *,
    like: PoseFile | None = None,
    times: str | os.PathLike | None = None,
    overwrite: bool = False,
) -> str:
    """Write poses ``Q`` ``(N, 8)`` at times ``t`` in ``format`` (default: ``like``'s format,
    else ``tum``); ``like``: the input, whose stamps, decimal places and layout are kept; ``times``:
    KITTI's times file. Returns the format written."""
    fmt = format or (like.format if like is not None else "tum")
    if fmt not in FORMATS:
        raise ValueError(f"io.write: unknown format {format!r}; known: {', '.join(FORMATS)}")
    if fmt == "tum":
        write_tum(path, t, Q, overwrite, like)
    elif fmt == "kitti":
        write_kitti(path, Q, t if times is not None else None, times, overwrite, like)
    elif fmt == "euroc":
        write_euroc(path, t, Q, overwrite, like)
    else:
        write_csv(path, t, Q, overwrite, like)
    return fmt
