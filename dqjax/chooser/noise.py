"""The noise models behind the default's risk estimate (:mod:`dqjax.chooser.risk`, whose
module doc states them): moving-average noise of the increments of order ``L`` beside the
motion's part, an even polynomial in the lag, fitted to the autocovariance ``Gamma_u`` of
the increments' second differences, and the models' Akaike weights. NumPy, float64."""

from __future__ import annotations

import numpy as np

__all__ = ["NOISE_ORDERS", "MOTION_DEGREES", "MODELS", "design", "fit", "weights", "mixture"]

NOISE_ORDERS = (1, 2, 3, 4)
"""The moving-average orders of the noise models (lags of correlated noise)."""
MOTION_DEGREES = (2, 4)
"""The degrees of the even polynomial in the lag that stands for the motion."""
MODELS = [(L, m) for m in MOTION_DEGREES for L in NOISE_ORDERS]  # (noise order, motion degree)
"""The models ``(noise order, motion degree)`` the prediction averages over."""


def design(L: int, lags: int, motion: int = 2) -> np.ndarray:
    """The map ``(gamma(0 .. L), c_0, c_2[, c_4]) -> Gamma_u(0 .. lags - 1)`` of
    moving-average noise of order ``L`` and the motion's part, an even polynomial of degree
    ``motion`` in ``j / lags`` (:mod:`dqjax.chooser.risk`)."""
    rows = []
    for j in range(lags):
        r = np.zeros(L + 2 + motion // 2)
        for lag, coef in ((j, 2.0), (j - 1, -1.0), (j + 1, -1.0)):
            if abs(lag) <= L:
                r[abs(lag)] += coef
        r[L + 1 :] = [(j / lags) ** p for p in range(0, motion + 1, 2)]
        rows.append(r)
    return np.asarray(rows)


def fit(
    Gu: np.ndarray, L: int, w: np.ndarray | None = None, motion: int = 2
) -> tuple[np.ndarray, float]:
    """``gamma(0 .. L)`` of moving-average noise of order ``L`` fitted to ``Gamma_u`` (lags
    ``0 .. len(Gu) - 1``; weights ``w``) beside the motion's part of degree ``motion``
    (:func:`design`), and the weighted residual sum of squares."""
    A = design(L, len(Gu), motion)
    sw = np.ones(len(Gu)) if w is None else np.sqrt(w)
    x, *_ = np.linalg.lstsq(A * sw[:, None], Gu * sw, rcond=None)
    return x[: L + 1], float(np.sum(((A @ x - Gu) * sw) ** 2))


def weights(
    Gu: np.ndarray, var: np.ndarray, models: list[tuple[int, int]]
) -> tuple[np.ndarray, float]:
    """Akaike weights ``(len(models),)`` of the ``models`` ``(noise order, motion degree)``,
    from their fits to ``Gamma_u`` weighted by the variances ``var`` of its lags (the
    criterion: the weighted residual plus twice the parameters), and the least weighted
    residual (the misfit of the best model)."""
    w = 1.0 / np.maximum(var, np.max(var) * 1e-12 + 1e-300)
    rss = np.asarray([fit(Gu, L, w, m)[1] for L, m in models])
    aic = rss + 2 * np.asarray([L + 2 + m // 2 for L, m in models])
    e = np.exp(-0.5 * (aic - aic.min()))
    return e / e.sum(), float(rss.min())


def mixture(gams: list[np.ndarray], weights: np.ndarray) -> np.ndarray:
    """The models' noise autocovariances ``gamma(0 .. L)`` (of different orders ``L``)
    weighted by ``weights``, at lags ``0 .. max(NOISE_ORDERS)``."""
    out = np.zeros(max(NOISE_ORDERS) + 1)
    for w, g in zip(weights, gams, strict=True):
        out[: len(g)] += w * g
    return out
