"""KITTI odometry poses: one pose a line, the 3x4 matrix ``[R | t]`` row-major (12 numbers);
no timestamps in the file itself, but an optional times file (one time in seconds a line, as
KITTI's ``times.txt``)."""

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
    matrix_from_quat,
    numbers,
    poses_from,
    quat_from_matrix,
    split_rt,
    stamps_for,
)

__all__ = ["read_kitti", "write_kitti", "read_times", "times_path"]


def times_path(path: str | os.PathLike) -> str:
    """The times file that goes with the KITTI poses file ``path``: its name with the
    extension replaced by ``.times.txt`` (``00.txt`` -> ``00.times.txt``); the one rule by
    which every command writes and finds it."""
    return os.path.splitext(os.fspath(path))[0] + ".times.txt"


#: A rotation matrix farther than this from orthonormal (max |R R^T - I|), or with a
#: negative determinant, is an error; nearer ones are projected onto the rotations.
ORTHO_TOL = 1e-3


def read_times(path: str | os.PathLike, n: int | None = None) -> tuple[np.ndarray, list[str]]:
    """A times file: one number (seconds) a line; ``n``: the count it must have."""
    fields, lines = data_lines(path, lambda k: k == 1, "one time per line", what="times")
    vals = [numbers(path, no, p)[0] for no, p in zip(lines, fields, strict=True)]
    strs = [p[0] for p in fields]
    t = np.asarray(vals, np.float64)
    if not np.all(np.isfinite(t)):
        raise FormatError(f"{path}:{lines[int(np.argmax(~np.isfinite(t)))]}: NaN or Inf")
    if n is not None and len(t) != n:
        raise FormatError(
            f"{path}: {len(t)} times for {n} poses: give the times file of these poses "
            "(--times; one time a line, a line a pose), or none (the poses by index)"
        )
    return t, strs


def read_kitti(
    path: str | os.PathLike,
    times: str | os.PathLike | None = None,
    normalize_tol: float = NORMALIZE_TOL,
) -> PoseFile:
    """Read a KITTI poses file (module doc); ``times``: its times file (else ``t`` is
    ``None``: sample indices are the only clock). Errors name the file and line, as for TUM,
    and a matrix that is not a rotation."""
    fields, lines = data_lines(path, lambda k: k == 12, "12 columns (a 3x4 matrix, row-major)")
    a = np.asarray([numbers(path, no, p) for no, p in zip(lines, fields, strict=True)])
    if not np.all(np.isfinite(a)):
        raise FormatError(f"{path}:{lines[int(np.argmax(~np.all(np.isfinite(a), 1)))]}: NaN or Inf")
    M = a.reshape(-1, 3, 4)
    R, tr = M[:, :, :3], M[:, :, 3]
    err = np.abs(R @ np.swapaxes(R, 1, 2) - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(R)
    bad = (err > ORTHO_TOL) | (det < 0)
    if bad.any():
        k = int(np.argmax(bad))
        raise FormatError(
            f"{path}:{lines[k]}: not a rotation matrix (|R R^T - I| = {err[k]:.3g}, det "
            f"{det[k]:.4g}; tolerance {ORTHO_TOL})"
        )
    r = quat_from_matrix(R)
    t, stamps = (None, None) if times is None else read_times(times, len(a))
    Q = poses_from(path, np.asarray(lines), t, r, tr, normalize_tol)
    digits = digits_of(fields, ((), (3, 7, 11), (0, 1, 2, 4, 5, 6, 8, 9, 10)))
    if stamps is not None:
        digits = digits._replace(time=digits_of([[s] for s in stamps], ((0,),)).time)
    return PoseFile(t, Q, "kitti", None if stamps is None else tuple(stamps), digits)


def write_kitti(
    path: str | os.PathLike,
    Q: np.ndarray,
    t: np.ndarray | None = None,
    times: str | os.PathLike | None = None,
    overwrite: bool = False,
    like: PoseFile | None = None,
) -> None:
    """Write poses ``Q`` ``(N, 8)`` as a KITTI file (atomically), and ``t`` to the times file
    ``times`` when both are given. ``like`` keeps the input's decimal places (default: 9)."""
    r, tr = split_rt(Q, "write_kitti")
    t = check_times(t, len(r), "write_kitti")
    if (t is None) != (times is None):
        raise ValueError("write_kitti: give both t and times (the times file), or neither")
    dt, dx, dr = (like.digits if like is not None else Digits()).specs()
    R = matrix_from_quat(r)
    body = []
    for Rk, tk in zip(R, tr, strict=True):
        M = np.concatenate([Rk, tk[:, None]], axis=1)
        body.append(" ".join(f"{v:{dx if j == 3 else dr}}" for row in M for j, v in enumerate(row)))
    if times is not None:
        if os.path.exists(times) and not overwrite:
            raise FileExistsError(f"{times} exists; pass overwrite=True (CLI: --force)")
        if os.path.abspath(times) == os.path.abspath(path):
            raise ValueError("write_kitti: the times file must not be the poses file")
    atomic_write(path, "\n".join(body) + "\n", overwrite)
    if times is not None:
        atomic_write(times, "\n".join(stamps_for(t, like, dt)) + "\n", overwrite)
