"""The noise propagated through a local polynomial smoother: the covariance of each smoothed
pose and one-frame increment from the blocks' equivalent kernels
(:mod:`~dqjax.chooser.equivalent`) under the default's noise model
(:mod:`~dqjax.chooser.risk`) or a given white noise, with each block's local squared bias.
NumPy, float64. :func:`dqjax.filters.covariance.of` applies it to a filter's output.

**Linear in the data.** With its weights fixed, a windowed fit's value at a centre is a
weighted sum of its neighbours' tangent coordinates: ``x_hat_i = sum_a l_ia x_(i + o_a)``, the
fit's equivalent kernel ``l`` (:mod:`dqjax.chooser.equivalent`: a weighted least-squares
polynomial in the neighbours' time offsets, evaluated at the centre's; the tricube weight of the
kernel half-width, the neighbours outside the sequence given none, the same fallback to a
lower degree on a degenerate design as the fit). A filter's blend ``b`` mixes it with the
input, ``b l + (1 - b) delta``. The robust fit's weights are taken as those of the kernel:
where the robust steps give an outlying neighbour less weight, its true weight is less.

**The noise it propagates.** The default's noise model (:mod:`dqjax.chooser.risk`) is of the
*increments*' noise ``n``: moving averages of order ``L``, autocovariance ``gamma(0 .. L)``.
The smoothed one-frame increment is a weighted sum of increments (its weights on the poses
sum to zero; :func:`variances`), so its variance is ``c' Gamma c`` from ``gamma`` directly.
A pose's error needs the poses' own noise ``e`` (``n_i = e_(i+1) - e_i``): its stationary
part, whose autocovariance ``c`` satisfies ``gamma(j) = 2 c(j) - c(j - 1) - c(j + 1)`` with
``gamma``'s power at frequency zero (``q = gamma(0) + 2 sum gamma(j)``, a random walk's: the
estimator's drift, which no window averages and which has no stationary variance) taken out
(:func:`pose_noise`). White pose noise of variance ``s^2`` reads ``gamma = (2 s^2, -s^2)``,
``q = 0`` and ``c = (s^2,)``. A covariance the user gives is taken as white pose noise.

**Frames.** The error is a perturbation on the right, ``Q_true = Q_est exp(e / 2)`` (twice
:func:`dqjax.dualquat.log`'s vector: rotation in radians, then translation in the poses'
unit, in the body frame); an increment's error is that of ``conj(S_i) S_(i+1)``. The model's
noise is isotropic (its variance summed over the three components, a third each), so the
world frame it is read in and the body frame agree. To first order in the window's motion
the tangent coordinates of the neighbours are those at the centre (the fit is local).

**The bias.** A kernel that cuts a turn has an error that no noise model holds. Each block's
local squared bias is read from the data: the fit against one of half its kernel width
(whose bias is the smaller), the mean square of that difference over the window less the
noise's share of it (:func:`variances` of the kernels' difference), at least 0, added to
the poses' and the increments' variances; a kernel already within three steps is not
compared.

What the covariance leaves out: the drift ``q`` in the poses (it is in the increments), the
robust steps' weights (an outlying pose that the fit gives no weight passes no noise
through: where such poses are many, the covariance is too large), and the correlation
between the rotation and the translation blocks (fitted apart).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .equivalent import movavg, neighbours

__all__ = [
    "Covariance", "pose_noise", "variances", "white", "assemble", "from_model", "bias2",
    "white_acovs",
]  # fmt: skip


class Covariance(NamedTuple):
    """The covariance of each smoothed pose's error ``poses`` ``(..., N, 6, 6)`` and of each
    one-frame increment's ``increments`` ``(..., N - 1, 6, 6)`` (module doc: se(3)
    coordinates, rotation in radians then translation, a perturbation on the right)."""

    poses: np.ndarray
    increments: np.ndarray


def pose_noise(gamma: np.ndarray) -> tuple[np.ndarray, float]:
    """The stationary part of the poses' noise from the increments' noise autocovariance
    ``gamma`` ``(L + 1,)`` (module doc): its autocovariance ``c`` ``(L,)`` at lags ``0 ..
    L - 1`` and the random walk's power ``q`` (the drift's): ``gamma(j) = 2 c(j) - c(j - 1)
    - c(j + 1) + q [j = 0]``, solved from the top lag down (``q`` at least 0), its
    correlations shrunk where needed to make it an autocovariance (a spectral density
    nowhere negative). Where ``c(0)`` is not positive, every increment's noise is read as
    white pose noise: ``c = (gamma(0) / 2,)``, ``q = 0`` (the larger pose variance of the two
    readings)."""
    g = np.asarray(gamma, np.float64)
    L = len(g) - 1
    c = np.zeros(L + 2)  # c(L) = c(L + 1) = 0
    for j in range(L, 0, -1):
        c[j - 1] = 2 * c[j] - c[j + 1] - g[j]
    q = g[0] - 2 * c[0] + 2 * c[1]
    c = c[:L]
    if not c[0] > 0:
        return np.asarray([max(g[0], 0.0) / 2]), 0.0
    w = np.linspace(0, np.pi, 257)
    off = 2 * np.cos(np.outer(w, np.arange(1, L))) @ c[1:]  # the density less c(0)
    worst = float(-off.min()) if L > 1 else 0.0
    if worst > c[0]:
        c[1:] *= c[0] / worst
    return c, float(max(q, 0.0))


def _lagged(c: np.ndarray, acov: np.ndarray) -> np.ndarray:
    """``sum_(k, k') c_k c_k' acov(|k - k'|)`` per row of ``c`` ``(n, K)`` (``acov`` zero
    beyond its length)."""
    out = acov[0] * np.sum(c * c, -1)
    for lag in range(1, min(len(acov), c.shape[1])):
        out += 2 * acov[lag] * np.sum(c[:, lag:] * c[:, :-lag], -1)
    return out


def variances(
    l: np.ndarray, offs: np.ndarray, blend: float, pose_acov: np.ndarray, drift: float,
    inc_acov: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The error variances of the smoothed poses ``(n,)`` and one-frame increments
    ``(n - 1,)`` of a block with equivalent kernel ``l`` ``(n, W)`` over the consecutive
    offsets ``offs`` ``(W,)`` and ``blend``, under stationary pose noise of autocovariance
    ``pose_acov`` (lags ``0 ..``, in samples) beside a random walk whose steps have the
    variance ``drift`` (:func:`pose_noise`; the walk enters the increments only).
    ``inc_acov``: the increments' noise autocovariance itself, whose quadratic form is the
    increments' variance where it is the larger (the two readings agree where the pose noise
    solved from it needed no repair; a fitted autocovariance need not be one, and its form
    can then fall below what the pose noise gives, even below 0)."""
    w = _blended(l, offs, blend)
    g = _step(w)
    c = -np.cumsum(g, -1)[:, :-1]  # the increment's weights on the increments (sum g = 0)
    vi = _lagged(g, pose_acov) + drift * np.sum(c * c, -1)
    if inc_acov is not None:
        vi = np.maximum(vi, _lagged(c, np.asarray(inc_acov, np.float64)))
    return _lagged(w, pose_acov), vi


def _blended(l: np.ndarray, offs: np.ndarray, blend: float) -> np.ndarray:
    """The weights ``(n, W)`` of ``blend`` times the fit plus the rest of the input."""
    w = blend * l
    w[:, int(np.flatnonzero(offs == 0)[0])] += 1.0 - blend
    return w


def _step(w: np.ndarray) -> np.ndarray:
    """The one-frame increment ``i`` as weights ``(n - 1, W + 1)`` on the poses ``i + o_0 ..
    i + 1 + o_(W-1)``: the weights of pose ``i + 1`` shifted, minus those of pose ``i``
    (they sum to zero)."""
    g = np.zeros((len(w) - 1, w.shape[1] + 1))
    g[:, 1:] += w[1:]
    g[:, :-1] -= w[:-1]
    return g


def white(
    ls: tuple[np.ndarray, np.ndarray], offs: np.ndarray, blends: tuple[float, float], C: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The covariances ``(n, 6, 6)`` and ``(n - 1, 6, 6)`` under white pose noise of
    covariance ``C`` ``(n, 6, 6)`` (one per pose) with the blocks' equivalent kernels ``ls``
    ``(n, W)`` over the offsets ``offs`` and their blends: ``sum_a w_a^(p) w_a^(q) C_(i +
    o_a)[p, q]``."""
    n = ls[0].shape[0]
    blk = np.repeat(np.arange(2), 3)
    ws = [_blended(l, offs, b) for l, b in zip(ls, blends, strict=True)]
    idx = neighbours(n, offs)[0]  # a missing one has no weight
    Wp = np.stack([ws[k] for k in blk], -1)  # (n, W, 6)
    poses = np.einsum("nwp,nwq,nwpq->npq", Wp, Wp, C[idx])
    pos = np.concatenate([offs, [offs[-1] + 1]])
    idx2 = neighbours(n, pos)[0][:-1]
    Gp = np.stack([_step(ws[k]) for k in blk], -1)  # (n - 1, W + 1, 6)
    return poses, np.einsum("nwp,nwq,nwpq->npq", Gp, Gp, C[idx2])


def assemble(var_rot: np.ndarray, var_trans: np.ndarray) -> np.ndarray:
    """Block-diagonal covariances ``(n, 6, 6)`` from each block's total variance ``(n,)``
    (isotropic: a third on each axis)."""
    out = np.zeros(var_rot.shape + (6, 6))
    for k in range(3):
        out[..., k, k] = var_rot / 3
        out[..., 3 + k, 3 + k] = var_trans / 3
    return out


def from_model(
    ls: tuple[np.ndarray, np.ndarray], offs: np.ndarray, blends: tuple[float, float],
    gammas: tuple[np.ndarray, np.ndarray],
) -> Covariance:  # fmt: skip
    """The covariances of one sequence under the increments' noise models ``gammas`` (per
    block, :class:`~dqjax.chooser.risk.Evidence`'s ``gamma``) with the blocks' equivalent
    kernels ``ls`` and blends (module doc)."""
    pv, iv = [], []
    for l, b, g in zip(ls, blends, gammas, strict=True):
        p, i = variances(l, offs, float(b), *pose_noise(g), g)
        pv.append(p)
        iv.append(i)
    return Covariance(assemble(*pv), assemble(*iv))


def bias2(
    X: np.ndarray, l: np.ndarray, l2: np.ndarray, offs: np.ndarray, blend: float,
    noise: tuple[np.ndarray, float], half: int,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The local squared bias of a block's poses ``(n,)`` and increments ``(n - 1,)`` (module
    doc) from its poses' tangent coordinates ``X`` ``(n, W, 3)``: the fit of kernel ``l``
    against the one of half its width ``l2``, whose bias is the smaller, ``D``; its mean square
    over ``half`` poses each side less what the noise gives it (``noise``: the pose noise's
    autocovariance and the drift, :func:`pose_noise`; the unbiased estimate), at least 0."""
    D = np.einsum("nw,nwc->nc", blend * (l - l2), X)
    vd, vi = variances(l - l2, offs, blend, *noise)
    bp = np.maximum(movavg(np.sum(D**2, -1), half) - movavg(vd, half), 0.0)
    di = np.sum(np.diff(D, axis=0) ** 2, -1)
    bi = np.maximum(movavg(di, half) - movavg(vi, half), 0.0)
    return bp, bi


def white_acovs(C: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """Each block's white pose noise of a given covariance ``C`` ``(n, 6, 6)`` (its mean
    variance, summed over the block's axes) as :func:`pose_noise` gives it (no drift)."""
    return [(np.asarray([np.trace(C[:, 3 * k : 3 * k + 3, 3 * k : 3 * k + 3], axis1=1,
                                  axis2=2).mean()]), 0.0) for k in range(2)]  # fmt: skip
