"""What every trajectory format shares: the :class:`PoseFile` a reader returns, the checks of
its rows (errors name the file and the line), the digits of the input that a writer keeps,
and atomic writes that never replace a file unless asked.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np

from ...geometry import algebra
from ...geometry.components import stack, unstack
from .layout import Layout, pose_cells, render, row_for_row

__all__ = ["PoseFile", "FormatError", "Digits", "poses_from", "digits_of", "atomic_write",
           "user_mode"]  # fmt: skip

#: A quaternion whose norm is within this of 1 is normalised; a farther one is an error.
NORMALIZE_TOL = 1e-3


class FormatError(ValueError):
    """A malformed trajectory file: the message starts with ``path:line:``."""


class Digits(NamedTuple):
    """How the input wrote its numbers, per column group (the timestamps, the translations,
    the rotation's entries): a format spec such as ``".6f"`` or ``".18e"`` (the most decimal
    places seen, fixed or exponent notation); ``None``: not known (the writer's default,
    ``".9f"``)."""

    time: str | None = None
    translation: str | None = None
    rotation: str | None = None

    def specs(self) -> tuple[str, str, str]:
        return tuple(".9f" if v is None else v for v in self)  # type: ignore[return-value]


KINDS = "a TUM, KITTI, EuRoC or CSV trajectory, or a recording (.bag, .mcap, a ROS 2 folder)"
"""What dqjax reads, for the messages about a file that is none of them."""


def not_text(path: str | os.PathLike, e: UnicodeDecodeError) -> FormatError:
    """The error for a file that is not UTF-8 text (a binary file given as a trajectory)."""
    return FormatError(
        f"{path}: not a text file (byte {e.start} is not UTF-8): give {KINDS}; a recording "
        "with its topic (--topic T, or FILE:T)"
    )


#: The unit of each format's stamps as written (a stamp is reused only in the same unit).
STAMP_UNIT = {"tum": "s", "kitti": "s", "csv": "s", "euroc": "ns", "bag": "ns"}


class PoseFile(NamedTuple):
    """A trajectory read from a file.

    ``t`` ``(N,)`` seconds (float64) or ``None`` (a format without times, e.g. KITTI with no
    times file); ``Q`` ``(N, 8)`` unit dual quaternions (float64), signs made continuous;
    ``format``: the format's name; ``stamps``: the timestamps as written in the file (strings,
    so that nanosecond stamps survive a round trip exactly), or ``None``; ``digits``: the
    decimal places of the input (:class:`Digits`), which the writers keep; ``cov``: each
    pose's covariance ``(N, 6, 6)`` where a covariance file is beside it
    (:mod:`dqjax.tools.io.cov`) or the recording's messages carry one, else ``None``;
    ``cov_increments``: each one-frame increment's ``(N - 1, 6, 6)`` where the covariance
    file holds them, else ``None``; ``unit``: the unit of a TUM or CSV file's stamps as
    written (``"s"``; ``"ms"``, ``"us"`` or ``"ns"`` where their magnitude says so:
    :func:`seconds`),
    which the writers keep; ``layout``: how a text file laid its lines out
    (:class:`~dqjax.tools.io.layout.Layout`: comments, header, separator, column order),
    which its format's writer keeps, or ``None``.
    """

    t: np.ndarray | None
    Q: np.ndarray
    format: str = "tum"
    stamps: tuple[str, ...] | None = None
    digits: Digits = Digits()
    cov: np.ndarray | None = None
    cov_increments: np.ndarray | None = None
    unit: str = "s"
    layout: Layout | None = None

    def __len__(self) -> int:  # type: ignore[override]
        return len(self.Q)

    def select(self, index: slice | np.ndarray) -> PoseFile:
        """The poses ``index`` (a slice or indices), their stamps and covariances with
        them (the increments' where the poses kept are consecutive)."""
        idx = np.arange(len(self.Q))[index]
        inc = self.cov_increments
        if inc is not None:
            run = len(idx) > 0 and bool(np.all(np.diff(idx) == 1))
            inc = inc[idx[0] : idx[-1]] if run else None
        return PoseFile(
            None if self.t is None else self.t[idx],
            self.Q[idx],
            self.format,
            None if self.stamps is None else tuple(self.stamps[i] for i in idx),
            self.digits,
            None if self.cov is None else self.cov[idx],
            inc,
            self.unit,
            None if self.layout is None else self.layout.select(idx, len(self.Q)),
        )


def _decimals(s: str) -> int:
    m = s.lower().split("e")[0]
    return len(m.split(".")[1]) if "." in m else 0


def digits_of(fields: Sequence[Sequence[str]], groups: Sequence[Sequence[int]]) -> Digits:
    """The format spec of each group of columns (indices into each row of ``fields``), from
    the first 200 rows: the most decimal places, in exponent notation if any field uses it;
    ``None`` for an empty group."""
    rows = fields[:200]
    out: list[str | None] = []
    for cols in groups:
        cells = [r[c] for r in rows for c in cols]
        if not cells:
            out.append(None)
            continue
        places = max(_decimals(c) for c in cells)
        out.append(f".{places}{'e' if any('e' in c.lower() for c in cells) else 'f'}")
    return Digits(*out)


def poses_from(
    path: str | os.PathLike,
    lines: np.ndarray,
    t: np.ndarray | None,
    r_wxyz: np.ndarray,
    trans: np.ndarray,
    normalize_tol: float = NORMALIZE_TOL,
) -> np.ndarray:
    """Dual quaternions ``(N, 8)`` from rotations (``(N, 4)`` wxyz) and translations, after the
    checks every format shares: finite values, a quaternion near unit length (normalised),
    timestamps that do not decrease (equal ones are simultaneous samples). ``lines`` ``(N,)``
    are the rows' line numbers, for the messages."""
    if len(r_wxyz) == 0:
        raise FormatError(f"{path}: no poses (an empty file, or only comments): give {KINDS}")
    vals = np.column_stack([r_wxyz, trans] + ([] if t is None else [t]))
    bad = ~np.all(np.isfinite(vals), axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise FormatError(f"{path}:{lines[k]}: NaN or Inf")
    n = np.linalg.norm(r_wxyz, axis=1)
    far = np.abs(n - 1) > normalize_tol
    if far.any():
        k = int(np.argmax(far))
        raise FormatError(
            f"{path}:{lines[k]}: quaternion norm {n[k]:.6g} is not 1 (tolerance {normalize_tol}; "
            "nearer ones are normalised)"
        )
    if t is not None and len(t) > 1:
        d = np.diff(t)
        if np.any(d < 0):
            k = int(np.argmax(d < 0))
            raise FormatError(
                f"{path}:{lines[k + 1]}: timestamp {float(t[k + 1])!r} is before the previous one "
                f"{float(t[k])!r} (timestamps must not decrease)"
            )
    return dq_from_rt(np.asarray(r_wxyz, np.float64) / n[:, None], trans)


# Float64 NumPy conversions: files are read and written exactly whatever JAX's dtype is.


def dq_from_rt(r: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``(N, 8)`` poses from unit quaternions ``(N, 4)`` wxyz and translations ``(N, 3)``
    (``s = 1/2 t r``), signs made continuous along the trajectory; float64."""
    r = np.asarray(r, np.float64)
    t = np.asarray(t, np.float64)
    Q = stack(algebra.from_rt_c(unstack(r), unstack(t)))
    flip = np.sum(Q[1:, :4] * Q[:-1, :4], axis=1) < 0
    sign = np.concatenate([[1.0], np.where(flip, -1.0, 1.0)]).cumprod()
    return Q * sign[:, None]


def rt_from_dq(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit quaternions ``(N, 4)`` wxyz and translations ``(N, 3)`` (``t = 2 vec(s conj r)``)."""
    return Q[:, :4], stack(algebra.translation_c(unstack(Q)))


def quat_from_matrix(R: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(N, 3, 3)`` to unit quaternions wxyz (scipy, float64)."""
    from scipy.spatial.transform import Rotation  # imported here: only matrices need it

    xyzw = Rotation.from_matrix(R).as_quat()
    return xyzw[:, [3, 0, 1, 2]]


def matrix_from_quat(r: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(N, 4)`` wxyz to rotation matrices ``(N, 3, 3)`` (float64)."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_quat(r[:, [1, 2, 3, 0]]).as_matrix()


def split_rt(Q: np.ndarray, func: str) -> tuple[np.ndarray, np.ndarray]:
    """Rotations ``(N, 4)`` wxyz and translations ``(N, 3)`` of poses ``(N, 8)`` to write."""
    Q = np.asarray(Q, np.float64)
    if Q.ndim != 2 or Q.shape[1] != 8:
        raise ValueError(f"{func}: poses must be (N, 8), got {Q.shape}")
    if not np.all(np.isfinite(Q)):
        raise ValueError(f"{func}: the poses hold NaN or Inf; nothing written")
    n = np.linalg.norm(Q[:, :4], axis=1)
    if np.any(np.abs(n - 1) > NORMALIZE_TOL):
        k = int(np.argmax(np.abs(n - 1)))
        raise ValueError(f"{func}: pose {k} is not a unit dual quaternion (|r| = {n[k]:.6g})")
    return rt_from_dq(Q)


def check_times(t: np.ndarray | None, n: int, func: str) -> np.ndarray | None:
    if t is None:
        return None
    t = np.asarray(t, np.float64)
    if t.shape != (n,):
        raise ValueError(f"{func}: timestamps must be ({n},) like the poses, got {t.shape}")
    if not np.all(np.isfinite(t)):
        raise ValueError(f"{func}: the timestamps hold NaN or Inf; nothing written")
    return t


#: Seconds per unit of a file's stamps.
SCALE = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}


def seconds(path: str | os.PathLike, t: np.ndarray) -> tuple[np.ndarray, str]:
    """A TUM or CSV file's stamps ``t`` as seconds, and their unit as written: nanoseconds
    where they reach 1e17 (epoch nanoseconds; as seconds, 3e9 years) or, smaller, step by a
    median of 1e6 or more (a nanosecond clock from zero; as seconds, 11 days a pose),
    microseconds where they reach 1e14 (epoch microseconds), milliseconds where they reach
    1e11 (epoch milliseconds; as seconds, 3,000 years); else seconds."""
    if not len(t):
        return t, "s"
    big = float(np.max(np.abs(t)))
    d = np.diff(t)
    d = d[d > 0]
    step = float(np.median(d)) if d.size else 0.0
    if big >= 1e17 or (big < 1e11 and step >= 1e6):
        unit = "ns"
    else:
        unit = "us" if big >= 1e14 else "ms" if big >= 1e11 else "s"
    return t * SCALE[unit], unit


def unit_of(like: PoseFile | None) -> str | None:
    """The unit ``like``'s stamps are written in (``None``: no stamps)."""
    if like is None or like.stamps is None:
        return None
    return like.unit if like.format in ("tum", "csv") else STAMP_UNIT.get(like.format)


def same_stamps(t: np.ndarray, like: PoseFile | None, unit: str) -> bool:
    """Whether ``t`` is ``like``'s times and its stamps are written in ``unit``."""
    return (
        like is not None
        and like.t is not None
        and unit_of(like) == unit
        and len(like.t) == len(t)
        and bool(np.array_equal(like.t, t))
    )


def stamps_for(t: np.ndarray, like: PoseFile | None, spec: str) -> list[str]:
    """The timestamps (seconds) to write: the input's own strings when ``t`` is the input's
    times (a smoothed trajectory at its input's times); in the input's unit where its
    stamps were micro- or nanoseconds (whole numbers); else ``t`` formatted by ``spec`` (the
    input's places), or to the nanosecond where those places would round the times."""
    unit = unit_of(like) if like is not None and like.format in ("tum", "csv") else "s"
    if same_stamps(t, like, unit or "s"):
        return list(like.stamps)  # type: ignore[union-attr, arg-type]
    if unit in ("ms", "us", "ns"):
        return [f"{round(v / SCALE[unit])}" for v in np.asarray(t, np.float64)]
    out = [f"{v:{spec}}" for v in t]
    if spec.endswith("f") and np.abs(np.asarray(out, np.float64) - t).max(initial=0) > 5e-10:
        out = [f"{v:.9f}" for v in t]  # the input's places do not hold these times
    return out


def laid_out(
    fmt: str,
    fallback: Layout,
    like: PoseFile | None,
    t: np.ndarray | None,
    r: np.ndarray,
    tr: np.ndarray,
    stamps: Sequence[str] | None,
    dx: str,
    dq: str,
) -> str:
    """The text of a ``fmt`` file of poses (rotations ``r`` ``(N, 4)`` wxyz, translations
    ``tr`` ``(N, 3)``, formatted by ``dq`` and ``dx``) at times ``t`` written as ``stamps``:
    laid out as ``like`` was where it was read as ``fmt`` (:func:`~.layout.render`; its
    fields kept as written where the poses are its own), else as ``fallback``."""
    own = like is not None and like.format == fmt and like.layout is not None
    same = own and row_for_row(like.t, len(like), t, len(r))  # type: ignore[union-attr]
    before = None
    if same:
        r0, tr0 = rt_from_dq(like.Q)  # type: ignore[union-attr]
        before = pose_cells(tr0, r0, dx, dq, like.stamps)  # type: ignore[union-attr]
    cells = pose_cells(tr, r, dx, dq, stamps)
    return render(like.layout if own else None, fallback, cells, same, before)  # type: ignore[union-attr]


def user_mode(path: str | os.PathLike) -> None:
    """Give a file made by :func:`tempfile.mkstemp` (mode 0600) the mode a plain ``open``
    would: ``0666`` less the user's umask."""
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(path, 0o666 & ~mask)


def atomic_write(path: str | os.PathLike, text: str | bytes, overwrite: bool = False) -> None:
    """Write ``text`` (or bytes) to ``path`` through a temporary file in the same folder,
    renamed into place: a failed or killed write leaves no partial output and the old file
    intact. An existing ``path`` is replaced only with ``overwrite``."""
    path = os.fspath(path)
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (CLI: --force) to replace it")
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix=f".{os.path.basename(path)}.", suffix=".tmp", dir=folder)
    try:
        binary = isinstance(text, bytes)
        opts = {} if binary else {"encoding": "utf-8", "newline": "\n"}
        with os.fdopen(fd, "wb" if binary else "w", **opts) as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        user_mode(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def read_text(path: str | os.PathLike) -> list[str]:
    """The lines of a text file (UTF-8), or the error for one that is not text."""
    try:
        with open(path, encoding="utf-8") as f:
            return f.read().split("\n")
    except UnicodeDecodeError as e:
        raise not_text(path, e) from None


def data_lines(
    path: str | os.PathLike,
    columns: Callable[[int], bool],
    expected: str,
    comma: bool = False,
    what: str = "poses",
    text: Sequence[str] | None = None,
) -> tuple[list[list[str]], list[int]]:
    """The fields of each data line of a text file (blank and ``#`` lines skipped) and the
    line numbers: split on commas (``comma``) or on white space and commas. A line whose
    field count fails ``columns`` is a :class:`FormatError` naming the line, ``expected``
    saying what a line holds; a file without data lines is one too (no ``what``). ``text``:
    the file's lines, where the caller has read them (:func:`read_text`)."""
    fields, lines = [], []
    for no, line in enumerate(read_text(path) if text is None else text, start=1):
        s = line.strip()
        if not s or s.startswith("#"):
            continue
        parts = [p.strip() for p in s.split(",")] if comma else s.replace(",", " ").split()
        if not columns(len(parts)):
            raise FormatError(f"{path}:{no}: expected {expected}, got {len(parts)}")
        fields.append(parts)
        lines.append(no)
    if not fields:
        raise FormatError(f"{path}: no {what} (an empty file, or only comments)")
    return fields, lines


def numbers(path: str | os.PathLike, no: int, parts: Sequence[str]) -> list[float]:
    """The fields of line ``no`` as floats, or a :class:`FormatError` naming the field."""
    out = []
    for k, p in enumerate(parts):
        try:
            out.append(float(p))
        except ValueError:
            raise FormatError(f"{path}:{no}: column {k + 1} is not a number: {p!r}") from None
    return out
