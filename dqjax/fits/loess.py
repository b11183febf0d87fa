"""Robust local regression against time in the tangent space (``method="loess"``).

For each window (layout ``(W, d, n)`` as in :mod:`dqjax.fits.lines`), the neighbours' tangent
coordinates are fitted against their time offsets, ``X_k ~ b0 + b1 tau_k (+ b2 tau_k^2)``, by
weighted least squares with a tricube kernel over the window, then reweighted robustly
(bisquare by default, Huber optional) with a scale taken from the window's residuals (their
median over the neighbours in the kernel), a fixed number of times. The smoothed tangent point
is ``b0``, the fit's value at the centre's own time.

Unlike the principal-line methods, the centre's own error along the motion does not survive:
an outlier at the centre gets a large residual and (bisquare) no weight.
"""

from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float

from .lines import ksum

__all__ = ["tricube", "fit_loess", "masked_median"]

# Classic LOWESS constants: bisquare cut-off at 6 median residuals; Huber at 1.345 sigma with
# sigma = median / 0.6745.
BISQUARE_C = 6.0
HUBER_C = 1.345 / 0.6745


def tricube(u: Array) -> Array:
    """``(1 - |u|^3)^3`` for ``|u| < 1``, else 0."""
    a = jnp.clip(jnp.abs(u), 0, 1)
    return (1 - a**3) ** 3


def _order_key(x: Array) -> Array:
    """Integers that sort as the floats ``x`` do (their bits, the negatives' magnitude bits
    flipped): an integer sort is several times faster than XLA's float sort, whose
    comparator orders NaNs and signed zeros. The map is its own inverse."""
    it = jnp.int32 if x.dtype.itemsize == 4 else jnp.int64
    b = x if x.dtype == it else jax.lax.bitcast_convert_type(x, it)
    return b ^ ((b >> (8 * x.dtype.itemsize - 1)) & jnp.iinfo(it).max)


def _median_keys(x: Array, valid: Array) -> tuple[Array, Array, Array, Array]:
    """The order keys of ``x`` (the largest key where not ``valid``), the keys of the two
    middle entries ``(n,)`` and the count of valid entries."""
    k = _order_key(x)
    k = jnp.where(valid, k, jnp.iinfo(k.dtype).max)
    s = jnp.sort(k, axis=0)
    c = jnp.sum(valid, axis=0)
    lo = jnp.clip((c - 1) // 2, 0, x.shape[0] - 1)
    hi = jnp.clip(c // 2, 0, x.shape[0] - 1)
    pick = lambda i: jnp.take_along_axis(s, i[None], axis=0)[0]
    return k, pick(lo), pick(hi), c


@jax.custom_jvp
def masked_median(x: Float[Array, "W n"], valid: Bool[Array, "W n"]) -> Float[Array, " n"]:
    """Median over the leading axis of the entries where ``valid`` (0 where none is): the
    mean of the two middle entries of an even count. Its derivative is that of the middle
    entries (the first of equal ones)."""
    _, a, b, c = _median_keys(x, valid)
    value = lambda key: jax.lax.bitcast_convert_type(_order_key(key), x.dtype)
    return jnp.where(c > 0, 0.5 * (value(a) + value(b)), jnp.zeros((), x.dtype))


@masked_median.defjvp
def _masked_median_jvp(primals: tuple[Array, Array], tangents: tuple[Array, Array]) -> Any:
    (x, valid), (dx, _) = primals, tangents
    k, a, b, c = _median_keys(x, valid)
    at = lambda v, key: jnp.take_along_axis(v, jnp.argmax(k == key[None], axis=0)[None], 0)[0]
    ok = c > 0
    zero = jnp.zeros((), x.dtype)
    return (
        jnp.where(ok, 0.5 * (at(x, a) + at(x, b)), zero),
        jnp.where(ok, 0.5 * (at(dx, a) + at(dx, b)), zero),
    )


def _wls(Z: Array, tau: Array, w: Array, degree: int) -> tuple[Array, Array]:
    """Weighted least squares per coordinate; returns the coefficients ``(deg + 1, d, n)``
    and the fitted values at every neighbour ``(W, d, n)``. Degenerate designs fall back to
    the next lower degree (one point: the weighted mean)."""
    S = [ksum(w * tau**p) for p in range(2 * degree + 1)]  # moments (n,)
    R = [ksum((w * tau**p)[:, None] * Z) for p in range(degree + 1)]  # (d, n)
    S0 = jnp.where(S[0] > 0, S[0], 1)
    b_mean = R[0] / S0[None]
    if degree == 0:
        coef = [b_mean]
    else:
        det1 = S[0] * S[2] - S[1] ** 2
        ok1 = det1 > 1e-9 * S0 * jnp.maximum(S[2], 1e-30)
        d1 = jnp.where(ok1, det1, 1)
        b0_1 = (S[2][None] * R[0] - S[1][None] * R[1]) / d1[None]
        b1_1 = (S[0][None] * R[1] - S[1][None] * R[0]) / d1[None]
        coef = [jnp.where(ok1[None], b0_1, b_mean), jnp.where(ok1[None], b1_1, 0)]
        if degree == 2:
            # 3x3 normal equations [[S0 S1 S2] [S1 S2 S3] [S2 S3 S4]] b = R, by cofactors
            a, b_, c, e, f, i = S[0], S[1], S[2], S[2], S[3], S[4]
            C00 = e * i - f * f
            C01 = -(b_ * i - c * f)
            C02 = b_ * f - c * e
            C11 = a * i - c * c
            C12 = -(a * f - b_ * c)
            C22 = a * e - b_ * b_
            det = a * C00 + b_ * C01 + c * C02
            ok2 = ok1 & (jnp.abs(det) > 1e-9 * jnp.abs(S0 * e * i) + 1e-300)
            dd = jnp.where(ok2, det, 1)[None]
            c0 = (C00[None] * R[0] + C01[None] * R[1] + C02[None] * R[2]) / dd
            c1 = (C01[None] * R[0] + C11[None] * R[1] + C12[None] * R[2]) / dd
            c2 = (C02[None] * R[0] + C12[None] * R[1] + C22[None] * R[2]) / dd
            coef = [
                jnp.where(ok2[None], c0, coef[0]),
                jnp.where(ok2[None], c1, coef[1]),
                jnp.where(ok2[None], c2, 0),
            ]
    fitted = sum(coef[p][None] * (tau**p)[:, None] for p in range(len(coef)))
    return jnp.stack(coef), fitted


def fit_loess(
    Z: Float[Array, "W d n"],
    tau: Float[Array, "W n"],
    w0: Float[Array, "W n"],
    degree: int = 1,
    iters: int = 3,
    robust: str = "bisquare",
    c: float | Array | None = None,
) -> Float[Array, "d n"]:
    """Robust local polynomial fit of each window; returns ``b0`` ``(d, n)``.

    ``tau`` are the neighbours' time offsets (already divided by the bandwidth, so within
    ``[-1, 1]``), ``w0`` the kernel (and prior) weights, zero for missing neighbours. ``c``
    is the robust cut-off in units of the median residual (default 6 for bisquare, 1.345 /
    0.6745 for Huber), one number or one per window ``(n,)``.
    """
    if degree not in (0, 1, 2):
        raise ValueError(f"loess: degree must be 0, 1 or 2, got {degree}")
    if robust not in ("bisquare", "huber"):
        raise ValueError(f"loess: robust must be 'bisquare' or 'huber', got {robust!r}")
    if c is None:
        c = BISQUARE_C if robust == "bisquare" else HUBER_C
    valid = w0 > 0
    w = w0
    coef, fitted = _wls(Z, tau, w, degree)
    for _ in range(iters):
        R = Z - fitted
        e2 = ksum(jnp.moveaxis(R * R, 1, 0))  # (W, n)
        pos = e2 > 0
        e = jnp.where(pos, jnp.sqrt(jnp.where(pos, e2, 1)), 0)
        s = masked_median(e, valid)
        s_ok = s > 0
        u = jnp.where(s_ok[None], e / (c * jnp.where(s_ok, s, 1))[None], 0)
        if robust == "bisquare":
            rw = jnp.where(u < 1, (1 - jnp.minimum(u, 1) ** 2) ** 2, 0)
        else:
            rw = jnp.where(u > 1, 1 / jnp.maximum(u, 1), 1)
        w = w0 * rw
        coef, fitted = _wls(Z, tau, w, degree)
    return coef[0]
