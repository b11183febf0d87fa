"""The covariance file that goes beside a trajectory file (how sure each pose is), and the
conversion to and from ROS's convention.

One line per pose: its time (seconds, as the trajectory's) and the 21 upper-triangular
entries of its 6x6 covariance, row by row (``c00 c01 .. c05 c11 .. c15 .. c55``), in
dqjax's convention (:func:`dqjax.smooth`'s ``covariance=``): the error ``e`` of ``Q_true =
Q exp(e / 2)``, rotation (radians) then translation (the poses' unit), in the body frame.
A file may hold the one-frame increments' covariances too: then every line has 21 more
entries, those of the increment from its pose to the next (``conj(Q_i) Q_(i+1)``), and the
last line's are ``nan`` (it has no next pose). Lines starting with ``#`` are comments (the
writer's first line says what the columns are). Its name is the trajectory's with the
extension replaced by ``.cov.txt`` (:func:`covariance_path`), where :func:`dqjax.io.read`
looks for it.

ROS (``geometry_msgs/PoseWithCovariance``, ``nav_msgs/Odometry``) orders a pose's covariance
``x, y, z``, then rotation about the fixed X, Y, Z axes, both in the message's frame (the
pose's parent): with ``R`` the pose's rotation, ``cov_ros = A cov A'``, ``A = [[0, R], [R,
0]]`` (:func:`to_ros`, :func:`from_ros`; to first order, as the small-angle perturbations
are).
"""

from __future__ import annotations

import os
from typing import NamedTuple

import numpy as np

from .common import FormatError, atomic_write, data_lines, matrix_from_quat, numbers

__all__ = [
    "Covariances",
    "covariance_path",
    "read_covariance",
    "write_covariance",
    "to_ros",
    "from_ros",
    "HEADER",
]

HEADER = (
    "# dqjax pose covariance: t, then the 21 upper-triangular entries of the 6x6 covariance "
    "row by row; rotation [rad] then translation, body frame, Q_true = Q exp(e / 2)"
)
_HEADER_INC = "; then the 21 of the increment to the next pose (nan on the last line)"
_IU = np.triu_indices(6)
_PSD_TOL = 1e-9  # of the largest variance: a smallest eigenvalue below minus this is an error


class Covariances(NamedTuple):
    """A covariance file: the times ``t`` ``(N,)``, the poses' covariances ``poses``
    ``(N, 6, 6)`` and the one-frame increments' ``increments`` ``(N - 1, 6, 6)``, or
    ``None`` where the file has none."""

    t: np.ndarray
    poses: np.ndarray
    increments: np.ndarray | None


def covariance_path(path: str | os.PathLike) -> str:
    """The covariance file beside the trajectory file ``path``: its name with the extension
    replaced by ``.cov.txt`` (``out.tum`` -> ``out.cov.txt``)."""
    return os.path.splitext(os.fspath(path))[0] + ".cov.txt"


def write_covariance(
    path: str | os.PathLike,
    t: np.ndarray,
    C: np.ndarray,
    overwrite: bool = False,
    increments: np.ndarray | None = None,
) -> None:
    """Write the covariances ``C`` ``(N, 6, 6)`` at times ``t`` ``(N,)`` (module doc), and
    the increments' ``(N - 1, 6, 6)`` where given, atomically; an existing file only with
    ``overwrite``."""
    C = np.asarray(C, np.float64)
    t = np.asarray(t, np.float64)
    if C.ndim != 3 or C.shape[1:] != (6, 6) or t.shape != C.shape[:1]:
        raise ValueError(
            f"io.write_covariance: need t (N,) and C (N, 6, 6), got {t.shape} and {C.shape}"
        )
    tri = C[:, _IU[0], _IU[1]]
    head = HEADER
    if increments is not None:
        inc = np.asarray(increments, np.float64)
        if inc.shape != (len(C) - 1, 6, 6):
            raise ValueError(f"io.write_covariance: increments must be ({len(C) - 1}, 6, 6), got "
                             f"{inc.shape}")  # fmt: skip
        tail = np.full((len(C), 21), np.nan)
        tail[:-1] = inc[:, _IU[0], _IU[1]]
        tri, head = np.concatenate([tri, tail], 1), HEADER + _HEADER_INC
    rows = [head] + [f"{ti:.9f} " + " ".join(f"{x:.9g}" for x in r)
                     for ti, r in zip(t, tri, strict=True)]  # fmt: skip
    atomic_write(path, "\n".join(rows) + "\n", overwrite=overwrite)


def read_covariance(path: str | os.PathLike, n: int | None = None) -> Covariances:
    """The :class:`Covariances` of a covariance file; ``n``: the count of poses it must
    hold. A line that is not 22 (or, for a file with increments, 43) numbers, a NaN, or a
    matrix that is not positive semi-definite is an error naming its line."""
    fields, lines = data_lines(path, lambda k: k in (22, 43),
                               "a time and 21 covariance entries (or 42 with the increments)",
                               what="covariances")  # fmt: skip
    width = len(fields[0])
    for no, p in zip(lines, fields, strict=True):
        if len(p) != width:
            raise FormatError(f"{path}:{no}: {len(p)} numbers where the first line has {width}")
    vals = np.asarray([numbers(path, no, p) for no, p in zip(lines, fields, strict=True)])
    finite = np.isfinite(vals[:, :22]).all(1)
    if width == 43:
        finite[:-1] &= np.isfinite(vals[:-1, 22:]).all(1)
        if not np.isnan(vals[-1, 22:]).all():
            raise FormatError(f"{path}:{lines[-1]}: the last pose has no increment: its 21 "
                              "increment entries must be nan")  # fmt: skip
    if not finite.all():
        raise FormatError(f"{path}:{lines[int(np.argmax(~finite))]}: NaN or Inf")
    C = _matrices(path, lines, vals[:, 1:22])
    inc = _matrices(path, lines[:-1], vals[:-1, 22:]) if width == 43 else None
    if n is not None and len(C) != n:
        raise FormatError(f"{path}: {len(C)} covariances for {n} poses")
    return Covariances(vals[:, 0], C, inc)


def _matrices(path: str | os.PathLike, lines: list[int], tri: np.ndarray) -> np.ndarray:
    """The symmetric matrices ``(K, 6, 6)`` of upper triangles ``(K, 21)``, each checked to
    be a covariance (an error naming its line)."""
    C = np.zeros((len(tri), 6, 6))
    C[:, _IU[0], _IU[1]] = tri
    C = C + np.swapaxes(np.triu(C, 1), 1, 2)
    if not len(C):
        return C
    low = np.linalg.eigvalsh(C)[:, 0] < -_PSD_TOL * np.maximum(np.max(np.abs(C), (1, 2)), 1e-300)
    if low.any():
        raise FormatError(f"{path}:{lines[int(np.argmax(low))]}: not a covariance (a negative "
                          "eigenvalue)")  # fmt: skip
    return C


def _turn(Q: np.ndarray, C: np.ndarray, func: str) -> tuple[np.ndarray, np.ndarray]:
    """The ``A`` of the module doc ``(N, 6, 6)`` for poses ``Q`` ``(N, 8)``, and ``C`` as
    ``(N, 6, 6)``, checked."""
    Q = np.asarray(Q, np.float64)
    C = np.asarray(C, np.float64)
    if Q.ndim != 2 or Q.shape[1] != 8 or C.shape not in ((len(Q), 6, 6), (len(Q), 36)):
        raise ValueError(f"io.{func}: need poses (N, 8) and covariances (N, 6, 6) or (N, 36), "
                         f"got {Q.shape} and {C.shape}")  # fmt: skip
    R = matrix_from_quat(Q[:, :4] / np.linalg.norm(Q[:, :4], axis=1, keepdims=True))
    A = np.zeros((len(Q), 6, 6))
    A[:, :3, 3:] = R
    A[:, 3:, :3] = R
    return A, C.reshape(-1, 6, 6)


def to_ros(Q: np.ndarray, C: np.ndarray) -> np.ndarray:
    """The covariances ``C`` ``(N, 6, 6)`` of poses ``Q`` ``(N, 8)`` in dqjax's convention
    as ROS's ``(N, 36)`` (module doc): row-major, ``x y z`` then rotation about the fixed
    axes, in the parent's frame."""
    A, C = _turn(Q, C, "to_ros")
    return (A @ C @ np.swapaxes(A, 1, 2)).reshape(-1, 36)


def from_ros(Q: np.ndarray, C: np.ndarray) -> np.ndarray:
    """ROS's covariances ``(N, 36)`` (or ``(N, 6, 6)``) of poses ``Q`` ``(N, 8)`` in dqjax's
    convention ``(N, 6, 6)``: :func:`to_ros` undone."""
    A, C = _turn(Q, C, "from_ros")
    return np.swapaxes(A, 1, 2) @ C @ A
