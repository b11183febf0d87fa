"""The evidence behind the default filter's choice (:class:`~dqjax.filters.Auto`): each
candidate local polynomial smoother's predicted one-frame relative pose error, from the data
alone. NumPy, float64.

**The model.** A block's increments ``d_i = x_{i+1} - x_i`` (translation: the step of the
position, length units; rotation: the rotation vector of ``r_i^-1 r_{i+1}``, radians) are a
true motion ``v`` plus an estimation noise ``n``: ``d = v + n``. The one-frame RPE is the error
of the increments. In the interior of an evenly sampled sequence a local polynomial fit of
the poses is a fixed linear filter ``k`` (its equivalent kernel, :func:`kernel`), and
filtering commutes with differencing, so the smoothed increments are ``k * d``. With
``gamma`` the noise's autocovariance, the risk of ``k`` (the mean squared increment error
after smoothing) is

    R(k) = E |k * d - d|^2 + 2 sum_j k_j gamma(j) - gamma(0),

and leaving the block alone has ``R = gamma(0)``: Mallows' C_p (Stein's unbiased risk) of a
linear smoother, written for correlated noise. The first term is read off the data, from the
increments' autocovariance ``Gamma_d``; only ``gamma`` needs a model.

**A fixed-lag stream** (:mod:`dqjax.online`) fits each pose from the poses up to ``lag``
samples after it: a one-sided (``lag = 0``) or lagged local polynomial, still a fixed linear
filter in the interior (:func:`kernel` with ``lag``: its taps past the lag are zero), whose
risk is written the same way, ``gamma`` counted at both signs of each tap's offset.

**The noise.** An estimator's error is shared by neighbouring poses (its filter state, its
map), so the noise of the increments is correlated over a few samples, while the true motion
is smooth at the sampling rate. The second differences ``u = d_{i+1} - d_i`` remove most of
the motion: their autocovariance is ``2 gamma(j) - gamma(j-1) - gamma(j+1)`` plus what is
left of the motion, smooth in the lag: an even polynomial in ``j``, of degree 2
(``c_0 + c_2 j^2``) or 4 (``+ c_4 j^4``, :data:`MOTION_DEGREES`; where the sampling is slow
for the motion, a flying camera at 10 Hz, the motion's part bends within the lags used, and
a quadratic leaves the bend to the noise, which then reads too large and too correlated).
With ``gamma`` zero beyond ``L`` lags (moving-average noise of order ``L``), ``gamma(0 ..
L)`` and the ``c`` are the least-squares fit of ``Gamma_u`` at lags ``0 .. L + 7``. Neither
``L`` nor the degree is known: a candidate's predicted ratio is the root of the mean of
``R / gamma(0)`` over the :data:`MODELS` (``L = 1 .. 4``, :data:`NOISE_ORDERS`, by each
degree), weighted by their Akaike criterion (a fit to ``Gamma_u`` weighted by the jackknife
variance of each lag), so that the quartic counts where the data need it. Its standard error
is the jackknife's over :data:`PARTS` contiguous parts of the sequence (the statistics are
sums over the parts). Leave-one-out cross-validation of the poses, the choice before, reads
noise that neighbours share as signal, and saw no benefit where smoothing takes a third off
the RPE (Opsomer, Wang & Yang 2001).

**Where no model holds.** The models describe ``Gamma_u`` only where the motion's part is
smooth in the lag. A motion that turns over within the lags used (a vibration, a gait's
bounce at a few samples a period) leaves a misfit that the jackknife's variance cannot
explain, and then the block is left alone: the best model's weighted residual above
``MISFIT[0]`` (about the ``1e-4`` upper quantile of a sum of eight squared Student-t
variables with ``PARTS - 1`` degrees of freedom, its law where a model holds) and above
``MISFIT[1]`` times the number of pairs (large, not merely significant in a long sequence).
What no second-order statistic tells apart: a velocity that itself changes within a few
samples (a camera shaken at a third of its sampling rate) reads as an estimator's
correlated noise, and is smoothed.

**White noise.** Where the poses' own noise is nearer white (the increments' lag-one noise
correlation ``-1/2``) than a random walk (``0``), the error of the poses themselves is
estimable too, and is what such data are judged by: leave-one-out prediction of the poses
by each (linear) candidate, its largest :data:`TRIM` fraction left out, outlying poses
replaced by a pilot's prediction as the robust fit gives them no weight.

**Sampling.** The model is of an evenly sampled sequence. A step within :data:`STEP_TOL` of
a whole number of median steps keeps the grid (a dropped sample is a missing one; a camera
clock without a hardware trigger, its steps 0.8-1.25 of the median, is a grid); any other
step breaks it, and no statistic spans a break. An irregular step enters the statistics as
the increment at the median step: the increment times its whole number of median steps over
its duration (a motion's increment grows with its step; the fit itself weighs by the true
times). A candidate is scored only where every
lag it needs has at least :data:`MIN_PAIRS` pairs and a tenth of the increments: keyframes
0.1-2.1 s apart have neither.

References: Mallows (1973), *Technometrics* 15; Stein (1981), *Annals of Statistics* 9;
Hall, Kay & Titterington (1990), *Biometrika* 77 (noise from differences); Hart (1991),
*JRSS B* 53, and Opsomer, Wang & Yang (2001), *Statistical Science* 16 (bandwidths under
correlated errors); Efron (1982) (the jackknife).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..fits.loess import BISQUARE_C
from .noise import MODELS, MOTION_DEGREES, NOISE_ORDERS, mixture
from .noise import fit as fit_noise
from .noise import weights as model_weights

__all__ = [
    "NOISE_ORDERS",
    "MOTION_DEGREES",
    "MODELS",
    "MISFIT",
    "STEP_TOL",
    "MIN_PAIRS",
    "PARTS",
    "TRIM",
    "Grid",
    "grid",
    "kernel",
    "Evidence",
    "evidence",
]

STEP_TOL = 0.25
"""A step within this fraction of a whole number of median steps keeps the grid."""
MIN_PAIRS = 32
"""The fewest pairs behind a lag for a statistic to count."""
PARTS = 8
"""The contiguous parts of the jackknife."""
TRIM = 0.05
"""The fraction of largest leave-one-out residuals left out (white noise)."""
MISFIT = (120.0, 0.05)
"""Where no model holds (module doc): the best model's weighted residual above the first
and above the second times the number of pairs."""
_EXTRA = 6  # lags of Gamma_u beyond L + 1 in the noise fit


class Grid(NamedTuple):
    """Where the samples lie on the even grid: ``pos`` ``(N - 1,)`` each increment's grid
    index (that of the sample it starts from), ``ok`` ``(N - 1,)`` whether it spans one
    step, ``on`` ``(N - 1,)`` whether it spans a whole number of steps (else the grid
    breaks there), ``size`` the grid's length (the last sample's index plus one), and
    ``rate`` ``(N - 1,)`` each increment's whole number of median steps over its duration
    (1 on an even clock): the factor that brings an increment to the grid's step."""

    pos: np.ndarray
    ok: np.ndarray
    on: np.ndarray
    size: int
    rate: np.ndarray


def grid(t: np.ndarray | None, n: int, reach: int, step: float = 1.0) -> Grid:
    """The grid of ``n`` samples at times ``t`` (seconds, or ``None``: evenly sampled) whose
    median step is ``step`` seconds: a step of ``m`` median steps (within :data:`STEP_TOL`)
    advances it by ``m``; any other breaks it by more than ``reach`` lags."""
    if t is None:
        ones = np.ones(n - 1, bool)
        return Grid(np.arange(n - 1), ones, ones, n, np.ones(n - 1))
    dt = np.diff(np.asarray(t, np.float64))
    m = np.rint(dt / step)
    on = (m >= 1) & (np.abs(dt / step - m) <= STEP_TOL)
    adv = np.where(on, m, reach + 2).astype(np.int64)
    pos = np.concatenate([[0], np.cumsum(adv)])
    rate = np.where(on, m * step / np.where(dt > 0, dt, step), 1.0)
    return Grid(pos[:-1], on & (m == 1), on, int(pos[-1]) + 1, rate)


def _levels(d: np.ndarray, g: Grid) -> tuple[np.ndarray, np.ndarray]:
    """The poses rebuilt on the grid from all their increments ``d`` ``(N - 1, c)`` (a step
    of several grid steps too; each stretch between breaks from its own origin), ``(size,
    c)``, and the mask of the grid points that hold a sample."""
    x = np.concatenate([np.zeros((1, d.shape[1])), np.cumsum(np.where(g.on[:, None], d, 0), 0)])
    start = np.concatenate([[0], np.flatnonzero(~g.on) + 1])  # first sample of each stretch
    x -= np.repeat(x[start], np.diff(np.concatenate([start, [len(x)]])), axis=0)
    pos = np.concatenate([g.pos, [g.size - 1]])
    X, M = np.zeros((g.size, d.shape[1])), np.zeros(g.size)
    X[pos], M[pos] = x, 1.0
    return X, M


def _on_grid(x: np.ndarray, g: Grid) -> tuple[np.ndarray, np.ndarray]:
    """``x`` ``(N - 1, c)`` placed on the grid (zeros where missing) and its mask."""
    ok = g.ok
    X = np.zeros((g.size, x.shape[1]))
    M = np.zeros(g.size)
    X[g.pos[ok]] = x[ok]
    M[g.pos[ok]] = 1.0
    return X, M


def _acov(X: np.ndarray, M: np.ndarray, lags: int, parts: int) -> tuple[np.ndarray, np.ndarray]:
    """The sums of lagged products (summed over components) of a gridded series at lags
    ``0 .. lags`` and the number of pairs behind each, ``(parts, lags + 1)`` each: one row
    per contiguous part of the grid (a pair belongs to the part of its first element)."""
    n = len(M)
    S, C = np.zeros((parts, lags + 1)), np.zeros((parts, lags + 1))
    part = np.minimum(np.arange(n) * parts // max(n, 1), parts - 1)
    for j in range(min(lags, n - 1) + 1):
        S[:, j] = np.bincount(part[: n - j], np.einsum("ik,ik->i", X[: n - j], X[j:]), parts)
        C[:, j] = np.bincount(part[: n - j], M[: n - j] * M[j:], parts)
    return S, C


def _taps(h: float) -> tuple[np.ndarray, np.ndarray]:
    """The offsets ``j`` ``(2J + 1,)`` (samples) and tricube weights of half-width ``h``
    samples (the weight is zero from ``h`` on, so ``J = ceil(h) - 1``, at least 1)."""
    J = max(1, int(math.ceil(h)) - 1)
    j = np.arange(-J, J + 1, dtype=np.float64)
    return j, np.clip(1 - np.abs(j / h) ** 3, 0, None) ** 3


def kernel(h: float, degree: int, lag: int | None = None) -> np.ndarray | None:
    """The equivalent kernel ``(2J + 1,)`` of a local polynomial of ``degree`` with the
    tricube weight of half-width ``h`` samples, at an interior sample of an even grid;
    ``lag``: the fit of a fixed-lag stream, which sees only ``lag`` samples after the centre
    (zero taps beyond; ``None`` if it holds too few samples for the degree)."""
    j, w = _taps(h)
    if lag is not None:
        w = np.where(j <= lag, w, 0.0)
        if np.count_nonzero(w) <= degree:
            return None
    X = np.stack([j**p for p in range(degree + 1)], 1)
    return np.linalg.solve(X.T @ (w[:, None] * X), (X * w[:, None]).T)[0]


def _terms(k: np.ndarray, lags: int) -> tuple[np.ndarray, np.ndarray]:
    """The coefficients of ``R(k)`` (module doc) as two dot products: ``a`` ``(lags + 1,)``
    with ``Gamma_d`` (``E |k * d - d|^2 = sum_l a_l Gamma_d(l)``, ``a`` the autocorrelation
    of ``k - delta``) and ``b`` ``(lags + 1,)`` with ``gamma`` (``2 sum_j k_j gamma(j) -
    gamma(0)`` over both signs of ``j``)."""
    J = len(k) // 2
    c = k.copy()
    c[J] -= 1.0
    full = np.correlate(c, c, "full")[2 * J :]  # lags 0 .. 2J
    a = np.zeros(lags + 1)
    a[: len(full)] = full * np.where(np.arange(len(full)) > 0, 2.0, 1.0)
    b = np.zeros(lags + 1)
    b[0] = 2 * k[J] - 1.0
    b[1 : J + 1] = 2 * (k[J + 1 :] + k[:J][::-1])  # both signs of j (one-sided: a stream)
    return a, b


class Evidence(NamedTuple):
    """One block's evidence: ``candidates`` ``[(degree, half-width in steps), ...]``, their
    predicted one-frame RPE ratio to the raw ``ratios`` (``nan`` where the sampling cannot
    score it) and its standard error ``se``; ``white`` where the poses' noise is nearer
    white than a random walk, and then ``level`` each candidate's leave-one-out prediction
    error of the poses (trimmed mean square; else ``nan``); ``noise`` the RMS noise of the
    increments (the least of the noise models; radians or length units a step); ``lag1``
    the lag-one correlation of the increments' noise (the models' weighted mean: ``-1/2``
    for white pose noise, ``0`` for noise that neighbouring poses share or a random walk,
    above ``0`` for what moves smoothly from one step to the next, as true motion does;
    ``nan`` where nothing could be scored); ``reason`` where nothing could be scored
    (else ``""``); ``gamma`` ``(max(NOISE_ORDERS) + 1,)`` the increments' noise
    autocovariance at lags ``0 ..`` (summed over the three components; the models' mean
    weighted by their Akaike criterion; squared radians or length units a step; ``nan``
    where no model was fitted), what :mod:`dqjax.filters.covariance` propagates."""

    candidates: list[tuple[int, float]]
    ratios: np.ndarray
    se: np.ndarray
    white: bool
    level: np.ndarray
    noise: float
    reason: str
    lag1: float = float("nan")
    gamma: np.ndarray = np.full(max(NOISE_ORDERS) + 1, np.nan)


def _local_fit(
    X: np.ndarray, M: np.ndarray, h: float, degree: int
) -> tuple[np.ndarray, np.ndarray]:
    """The leave-one-out local polynomial fit ``(size, c)`` of the gridded poses ``X`` (mask
    ``M``) at every grid point: degree ``degree``, the tricube weight of half-width ``h``
    grid steps, the point itself left out and missing points given no weight; and where it
    is defined (more points than coefficients, a well-posed design)."""
    j, w = _taps(h)
    J = len(j) // 2
    w[J] = 0.0
    conv = lambda a, p: np.convolve(a, (w * j**p)[::-1], "same")  # sum_j w_j j^p a_{i+j}
    P = degree + 1
    S = np.stack([conv(M, p) for p in range(2 * degree + 1)], -1)  # (size, 2 degree + 1)
    A = np.stack([np.stack([S[:, p + q] for q in range(P)], -1) for p in range(P)], -2)
    T = np.stack([np.stack([conv(M * X[:, c], p) for c in range(X.shape[1])], -1)
                  for p in range(P)], -2)  # fmt: skip
    count = np.convolve(M, (w > 0).astype(np.float64), "same")
    det = np.linalg.det(A)
    scale = np.prod(np.stack([A[:, p, p] for p in range(P)], -1), -1)
    good = (count > P) & (np.abs(det) > 1e-9 * np.maximum(scale, 1e-300))
    A[~good] = np.eye(P)
    beta = np.linalg.solve(A, T)  # (size, P, c)
    return beta[:, 0], good


def _despiked(X: np.ndarray, M: np.ndarray) -> np.ndarray:
    """The gridded poses ``X`` (mask ``M``) with each outlying pose replaced by a pilot's
    leave-one-out prediction (degree 2, 8 steps): a pose whose residual is past the robust
    fit's cut-off (:data:`BISQUARE_C` median residuals), which that fit gives no weight."""
    fit, good = _local_fit(X, M, 8.0, 2)
    have = (M > 0) & good
    if not have.any():
        return X
    e = np.linalg.norm(fit - X, axis=1)
    far = have & (e > BISQUARE_C * np.median(e[have]))
    return np.where(far[:, None], fit, X)


def _level_cv(X: np.ndarray, M: np.ndarray, cands: list[tuple[int, float]]) -> np.ndarray:
    """Each candidate's leave-one-out prediction error of the poses ``(K,)``: the mean
    squared residual of :func:`_local_fit` at each sample, its largest :data:`TRIM` fraction
    left out (``nan`` where fewer than :data:`MIN_PAIRS` samples are predicted). Outlying
    poses are first replaced (:func:`_despiked`)."""
    X = _despiked(X, M)
    out = np.full(len(cands), np.nan)
    for i, (deg, h) in enumerate(cands):
        fit, good = _local_fit(X, M, h, deg)
        have = (M > 0) & good
        if have.sum() >= MIN_PAIRS:
            e2 = np.sort(np.sum((fit - X)[have] ** 2, axis=1))
            out[i] = float(e2[: max(2, int(math.ceil((1 - TRIM) * len(e2))))].mean())
    return out


def _ratios(
    Gd: np.ndarray,
    Gu: np.ndarray,
    terms: tuple[np.ndarray, np.ndarray],
    ok: np.ndarray,
    weights: np.ndarray,
) -> tuple[np.ndarray, float]:
    """Each candidate's predicted ratio (``nan`` where not ``ok``): the root of the mean,
    over the :data:`MODELS` with ``weights``, of ``R / gamma(0)`` (``terms``: :func:`_terms`
    of every candidate, ``(K, lags + 1)`` each); and the least ``gamma(0)`` of the
    models."""
    A, B = terms
    gams = [fit_noise(Gu, L, motion=m)[0] for L, m in MODELS]
    g0 = min(float(x[0]) for x in gams)
    if not g0 > 0:
        return np.full(len(A), np.nan), g0
    a = A @ Gd
    r = np.stack([(a + B[:, : len(x)] @ x) / x[0] for x in gams])  # (models, K)
    return np.where(ok, np.sqrt(weights @ np.maximum(r, 0.0)), np.nan), g0


def evidence(
    d: np.ndarray,
    g: Grid,
    halfwidths: tuple[float, ...],
    degrees: tuple[int, ...],
    eps: float,
    noise_from: np.ndarray | None = None,
    lag: int | None = None,
) -> Evidence:
    """The evidence for one block from its increments ``d`` ``(N - 1, 3)`` on the grid
    ``g``; ``eps`` is the input's rounding (a noise below it is none); ``noise_from``: the
    increments ``(N - 1, 3)`` whose second differences give the noise (default ``d``; the
    translation's in the body frame, where a screw motion's are constant); ``lag``: the
    candidates as a fixed-lag stream runs them (:func:`kernel`; the risk of a one-sided
    linear smoother is written the same way), each scored on its increments alone (no
    leave-one-out pose error: that is of the symmetric fit)."""
    cands = [(deg, float(h)) for deg in degrees for h in halfwidths]
    ks = [kernel(h, deg, lag) for deg, h in cands]
    usable = np.asarray([k is not None for k in ks])
    ks = [k if k is not None else kernel(h, 0) for k, (_, h) in zip(ks, cands, strict=True)]
    lags = max(2 * (len(k) // 2) for k in ks)
    rate = g.rate[:, None]  # each increment at the median step (a jittering clock)
    X, M = _on_grid(d * rate, g)
    Sd, Cd = _acov(X, M, lags, PARTS)
    Xn = X if noise_from is None else _on_grid(noise_from * rate, g)[0]
    U = Xn[1:] - Xn[:-1]
    MU = M[1:] * M[:-1]
    Su, Cu = _acov(U * MU[:, None], MU, max(NOISE_ORDERS) + 1 + _EXTRA, PARTS)
    nan = np.full(len(cands), np.nan)

    def none(noise: float, why: str, gam: np.ndarray | None = None) -> Evidence:
        gamma = np.full(max(NOISE_ORDERS) + 1, np.nan) if gam is None else gam
        return Evidence(cands, nan, nan, False, nan, noise, why, gamma=gamma)

    enough = lambda c: c >= max(MIN_PAIRS, 0.1 * g.ok.sum())
    cd, cu = Cd.sum(0), Cu.sum(0)
    few = "too few evenly spaced samples to tell noise from motion"
    if not enough(cu).all():
        return none(float("nan"), few)
    ok = np.asarray([enough(cd[: len(k)]).all() for k in ks]) & usable
    mean = lambda S, C: S / np.maximum(C, 1.0)
    Gu = mean(Su.sum(0), cu)
    # the jackknife: each part left out in turn (the sums are additive over the parts)
    out = lambda S, C, p: mean(S.sum(0) - S[p], C.sum(0) - C[p])
    jvar = lambda x: (PARTS - 1) / PARTS * np.sum((x - x.mean(0)) ** 2, axis=0)
    Gu_j = [out(Su, Cu, p) for p in range(PARTS)]
    wts, misfit = model_weights(Gu, jvar(np.stack(Gu_j)), MODELS)
    terms = tuple(np.stack(x) for x in zip(*(_terms(k, lags) for k in ks), strict=True))
    ratios, g0 = _ratios(mean(Sd.sum(0), cd), Gu, terms, ok, wts)
    noise = math.sqrt(max(g0, 0.0))
    gm = [fit_noise(Gu, L, motion=m)[0] for L, m in MODELS]
    gamma = mixture(gm, wts)
    if not g0 > (1e3 * eps) ** 2 * max(Sd[:, 0].sum() / max(cd[0], 1.0), 0.0):
        return none(noise, "no noise in the increments", np.zeros_like(gamma))
    if np.isnan(ratios).all():
        return none(noise, few, gamma)
    if misfit > MISFIT[0] and misfit > MISFIT[1] * cu[0]:
        return none(
            noise,
            f"the increments fit no noise beside a smooth motion (misfit "
            f"{misfit:.0f}): motion at the kernels' scale, as a vibration's",
            gamma,
        )
    jack = np.stack([_ratios(out(Sd, Cd, p), Gu_j[p], terms, ok, wts)[0] for p in range(PARTS)])
    se = np.sqrt(jvar(jack))
    # white pose noise: the increments' noise has the lag-one correlation -1/2 (0 where
    # the poses' noise is shared with neighbours, or a random walk) and no power at
    # frequency zero (all of it for a random walk); nearer the first on both counts
    lag1 = float(wts @ np.asarray([x[1] / x[0] for x in gm]))
    zero = float(wts @ np.asarray([(x[0] + 2 * x[1:].sum()) / x[0] for x in gm]))
    white = lag1 < -0.25 and zero < 0.5 and lag is None
    level = _level_cv(*_levels(d * rate, g), cands) if white else nan
    return Evidence(cands, ratios, se, white, level, noise, "", lag1, gamma)
