"""TUM trajectory files: ``timestamp tx ty tz qx qy qz qw`` per line, ``#`` comments.

:func:`read_tum` reports a malformed line with its file name and line number;
:func:`write_tum` never overwrites an existing file unless ``overwrite=True``.
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from ..geometry import dualquat, quat

__all__ = ["PoseFile", "read_tum", "write_tum"]


class PoseFile(NamedTuple):
    """``t`` ``(N,)`` seconds and ``Q`` ``(N, 8)`` unit dual quaternions (float64)."""

    t: np.ndarray
    Q: np.ndarray


def read_tum(path: str | os.PathLike, normalize_tol: float = 1e-3) -> PoseFile:
    """Read a TUM file. Quaternions within ``normalize_tol`` of unit norm are normalised;
    anything else (wrong column count, non-numbers, NaN, a zero or far-from-unit quaternion)
    raises ``ValueError`` naming the file and line."""
    rows, lines = [], []
    with open(path, encoding="utf-8") as f:
        for no, line in enumerate(f, start=1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.replace(",", " ").split()
            if len(parts) != 8:
                raise ValueError(
                    f"{path}:{no}: expected 8 columns (t tx ty tz qx qy qz qw), got {len(parts)}"
                )
            try:
                vals = [float(p) for p in parts]
            except ValueError:
                raise ValueError(f"{path}:{no}: not a number in {s!r}") from None
            if not np.all(np.isfinite(vals)):
                raise ValueError(f"{path}:{no}: NaN or Inf in {s!r}")
            nq = np.linalg.norm(vals[4:])
            if abs(nq - 1) > normalize_tol:
                raise ValueError(
                    f"{path}:{no}: quaternion norm {nq:.6g} is not 1 (tol {normalize_tol})"
                )
            rows.append(vals)
            lines.append(no)
    if not rows:
        raise ValueError(f"{path}: no poses")
    a = np.asarray(rows, np.float64)
    d = np.diff(a[:, 0])
    if np.any(d < 0):  # equal timestamps are simultaneous samples (real files repeat them)
        k = int(np.argmax(d < 0))
        raise ValueError(
            f"{path}:{lines[k + 1]}: timestamp {a[k + 1, 0]!r} is before the previous {a[k, 0]!r}"
        )
    r = np.asarray(quat.normalize(quat.from_xyzw(a[:, 4:])))
    Q = np.asarray(dualquat.make_continuous(dualquat.from_rt(r, a[:, 1:4])))
    return PoseFile(a[:, 0], Q)


def write_tum(
    path: str | os.PathLike, t: np.ndarray, Q: np.ndarray, overwrite: bool = False
) -> None:
    """Write poses ``Q`` ``(N, 8)`` with timestamps ``t`` ``(N,)`` as a TUM file."""
    if os.path.exists(path) and not overwrite:
        raise FileExistsError(f"{path} exists; pass overwrite=True (CLI: --force) to replace it")
    Q = np.asarray(Q, np.float64)
    t = np.asarray(t, np.float64)
    if Q.ndim != 2 or Q.shape[1] != 8 or t.shape != (Q.shape[0],):
        raise ValueError(f"write_tum: need t (N,) and Q (N, 8), got {t.shape} and {Q.shape}")
    r, tr = dualquat.to_rt(Q)
    xyzw = np.asarray(quat.to_xyzw(r))
    data = np.column_stack([t, np.asarray(tr), xyzw])
    tmp = f"{path}.tmp-{os.getpid()}"
    np.savetxt(tmp, data, fmt="%.9f", header="timestamp tx ty tz qx qy qz qw")
    os.replace(tmp, path)
