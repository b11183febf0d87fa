"""The covariance file that goes beside a trajectory file: how sure each pose is.

One line per pose: its time (seconds, as the trajectory's) and the 21 upper-triangular
entries of its 6x6 covariance, row by row (``c00 c01 .. c05 c11 .. c15 .. c55``), in
dqjax's convention (:func:`dqjax.smooth`'s ``covariance=``): the error ``e`` of ``Q_true =
Q exp(e / 2)``, rotation (radians) then translation (the poses' unit), in the body frame.
Lines starting with ``#`` are comments (the writer's first line says what the columns are).
Its name is the trajectory's with the extension replaced by ``.cov.txt``
(:func:`covariance_path`), where :func:`dqjax.io.read` looks for it.
"""

from __future__ import annotations

import os

import numpy as np

from .common import FormatError, atomic_write, data_lines, numbers

__all__ = ["covariance_path", "read_covariance", "write_covariance", "HEADER"]

HEADER = (
    "# dqjax pose covariance: t, then the 21 upper-triangular entries of the 6x6 covariance "
    "row by row; rotation [rad] then translation, body frame, Q_true = Q exp(e / 2)"
)
_IU = np.triu_indices(6)
_PSD_TOL = 1e-9  # of the largest variance: a smallest eigenvalue below minus this is an error


def covariance_path(path: str | os.PathLike) -> str:
    """The covariance file beside the trajectory file ``path``: its name with the extension
    replaced by ``.cov.txt`` (``out.tum`` -> ``out.cov.txt``)."""
    return os.path.splitext(os.fspath(path))[0] + ".cov.txt"


def write_covariance(
    path: str | os.PathLike, t: np.ndarray, C: np.ndarray, overwrite: bool = False
) -> None:
    """Write the covariances ``C`` ``(N, 6, 6)`` at times ``t`` ``(N,)`` (module doc),
    atomically; an existing file only with ``overwrite``."""
    C = np.asarray(C, np.float64)
    t = np.asarray(t, np.float64)
    if C.ndim != 3 or C.shape[1:] != (6, 6) or t.shape != C.shape[:1]:
        raise ValueError(
            f"io.write_covariance: need t (N,) and C (N, 6, 6), got {t.shape} and {C.shape}"
        )
    rows = [HEADER]
    for ti, Ci in zip(t, C, strict=True):
        rows.append(f"{ti:.9f} " + " ".join(f"{x:.9g}" for x in Ci[_IU]))
    atomic_write(path, "\n".join(rows) + "\n", overwrite=overwrite)


def read_covariance(path: str | os.PathLike, n: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The times ``(N,)`` and covariances ``(N, 6, 6)`` of a covariance file; ``n``: the
    count of poses it must hold. A line that is not 22 numbers, a NaN, or a matrix that is
    not positive semi-definite is an error naming its line."""
    fields, lines = data_lines(path, lambda k: k == 22, "a time and 21 covariance entries",
                               what="covariances")  # fmt: skip
    vals = np.asarray([numbers(path, no, p) for no, p in zip(lines, fields, strict=True)])
    bad = ~np.isfinite(vals).all(1)
    if bad.any():
        raise FormatError(f"{path}:{lines[int(np.argmax(bad))]}: NaN or Inf")
    C = np.zeros((len(vals), 6, 6))
    C[:, _IU[0], _IU[1]] = vals[:, 1:]
    C = C + np.swapaxes(np.triu(C, 1), 1, 2)
    low = np.linalg.eigvalsh(C)[:, 0] < -_PSD_TOL * np.maximum(np.max(np.abs(C), (1, 2)), 1e-300)
    if low.any():
        raise FormatError(f"{path}:{lines[int(np.argmax(low))]}: not a covariance (a negative "
                          "eigenvalue)")  # fmt: skip
    if n is not None and len(C) != n:
        raise FormatError(f"{path}: {len(C)} covariances for {n} poses")
    return vals[:, 0], C
