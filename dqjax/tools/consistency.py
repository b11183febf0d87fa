"""How well a covariance holds against a truth: the normalised estimation error squared
(NEES), ``e' C^-1 e`` of each error ``e`` and its covariance ``C``, as OpenVINS' ``ov_eval``
and the filtering literature (Bar-Shalom et al., *Estimation with Applications to Tracking
and Navigation*, 5.4) define it. A calibrated covariance of ``d`` dimensions gives a mean
NEES of ``d``; over ``n`` independent errors the mean lies within the chi-square bounds
``chi2(0.025, n d) / n`` and ``chi2(0.975, n d) / n`` (95 %), and 95 % of the errors lie
inside their own ``chi2(0.95, d)`` ellipsoid. (The bounds are for independent errors; a
smoother's errors are correlated over its kernel's width, so its mean NEES strays further.)

The errors are those of dqjax's convention (:func:`dqjax.smooth`'s ``covariance=``): ``e``
of ``Q_true = Q exp(e / 2)`` (:func:`errors`), rotation (radians) then translation, in the
body frame, for the poses and for the one-frame increments ``conj(Q_i) Q_(i+1)``; each
block (rotation, translation) apart and both together. NumPy, float64 (the logarithm is
:func:`dqjax.dualquat.log`'s).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..geometry import dualquat
from ..geometry.align import MATCH_TOL, associate
from . import metrics

__all__ = ["errors", "nees", "Block", "Consistency", "consistency"]

_BLOCKS = (("rotation", slice(0, 3)), ("translation", slice(3, 6)), ("pose", slice(0, 6)))


def errors(est: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """The errors ``(..., 6)`` of poses ``est`` against ``ref`` ``(..., 8)``: ``e`` with
    ``ref = est exp(e / 2)`` (twice :func:`dqjax.dualquat.log` of ``conj(est) ref``)."""
    d = dualquat.mul(dualquat.conj(np.asarray(est, np.float64)), np.asarray(ref, np.float64))
    return 2 * np.asarray(dualquat.log(d), np.float64)


def nees(e: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``e' C^-1 e`` of each error ``e`` ``(N, d)`` with its covariance ``C`` ``(N, d, d)``;
    a singular covariance is an error naming it."""
    e, C = np.asarray(e, np.float64), np.asarray(C, np.float64)
    try:
        return np.einsum("ni,ni->n", e, np.linalg.solve(C, e[..., None])[..., 0])
    except np.linalg.LinAlgError:
        k = int(np.argmin(np.linalg.eigvalsh(C)[:, 0]))
        raise ValueError(f"nees: covariance {k} is singular (no inverse)") from None


class Block(NamedTuple):
    """The NEES of one block: its ``dof``, the ``count`` of errors, their ``mean``, the 95 %
    ``bounds`` of the mean for a calibrated covariance, and the share ``inside`` its own
    95 % ellipsoid (0.95 for a calibrated one)."""

    dof: int
    count: int
    mean: float
    bounds: tuple[float, float]
    inside: float

    @property
    def calibrated(self) -> bool:
        """Whether the mean lies within its bounds."""
        return self.bounds[0] <= self.mean <= self.bounds[1]


def _block(v: np.ndarray, dof: int) -> Block:
    from scipy.stats import chi2

    n = len(v)
    lo, hi = (float(chi2.ppf(p, n * dof) / n) for p in (0.025, 0.975))
    return Block(dof, n, float(np.mean(v)), (lo, hi), float(np.mean(v <= chi2.ppf(0.95, dof))))


class Consistency(NamedTuple):
    """The NEES of the poses and of the one-frame increments, each a dict of
    :class:`Block` by ``"rotation"``, ``"translation"`` and ``"pose"`` (both); the
    increments' is ``None`` where there are no covariances of them. ``matched``: the poses
    matched to the truth; ``align``: the alignment of the poses (their NEES only)."""

    poses: dict[str, Block]
    increments: dict[str, Block] | None
    matched: int
    align: str


def _blocks(e: np.ndarray, C: np.ndarray) -> dict[str, Block]:
    return {name: _block(nees(e[:, s], C[:, s, s]), s.stop - s.start) for name, s in _BLOCKS}


def consistency(
    t_est: np.ndarray,
    est: np.ndarray,
    cov: np.ndarray,
    t_ref: np.ndarray,
    ref: np.ndarray,
    *,
    increments: np.ndarray | None = None,
    align: str = "none",
    tol: float = MATCH_TOL,
) -> Consistency:
    """The NEES (module doc) of an estimate ``(t_est (N,), est (N, 8))`` with its poses'
    covariances ``cov`` ``(N, 6, 6)`` (and its increments' ``(N - 1, 6, 6)``) against a
    truth ``(t_ref (M,), ref (M, 8))``, samples associated within ``tol`` seconds as
    ``dqjax eval`` does. The poses are compared after ``align`` (:func:`metrics.alignment`;
    with ``"sim3"`` the translations' covariances are scaled with them); the increments
    need none: those between consecutive estimate samples both matched."""
    est, cov = np.asarray(est, np.float64), np.asarray(cov, np.float64)
    if cov.shape != (len(est), 6, 6):
        raise ValueError(f"consistency: need a covariance (6, 6) for each of the {len(est)} "
                         f"poses, got shape {cov.shape}")  # fmt: skip
    if increments is not None and np.shape(increments) != (len(est) - 1, 6, 6):
        raise ValueError(f"consistency: increments must be ({len(est) - 1}, 6, 6), got "
                         f"{np.shape(increments)}")  # fmt: skip
    ie, ir = associate(t_est, t_ref, tol)
    if len(ie) < 3:
        raise ValueError(f"consistency: only {len(ie)} estimate samples have a truth sample "
                         f"within {tol} s; check that both files use the same clock")  # fmt: skip
    e, r = est[ie], np.asarray(ref, np.float64)[ir]
    T = metrics.alignment(e, r, align)
    scale = np.repeat([1.0, metrics._scale(T)], 3)
    C = cov[ie] * scale[:, None] * scale[None, :]
    poses = _blocks(errors(metrics.apply_alignment(T, e), r), C)
    inc = None
    if increments is not None:
        k = np.flatnonzero(np.diff(ie) == 1)  # consecutive estimate samples, both matched
        if len(k) < 2:
            raise ValueError(f"consistency: only {len(k)} consecutive estimate samples match "
                             "the truth; no increments to compare")  # fmt: skip
        step = lambda X, i: dualquat.mul(dualquat.conj(X[i]), X[i + 1])
        ref_all = np.asarray(ref, np.float64)
        d_ref = dualquat.mul(dualquat.conj(ref_all[ir[k]]), ref_all[ir[k + 1]])
        inc = _blocks(errors(np.asarray(step(est, ie[k])), np.asarray(d_ref)),
                      np.asarray(increments, np.float64)[ie[k]])  # fmt: skip
    return Consistency(poses, inc, len(ie), align)
