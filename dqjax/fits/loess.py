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

import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
from jax.ad_checkpoint import checkpoint_name
from jaxtyping import Array, Bool, Float

from .sums import add, fold, ksum, spread, wsum

__all__ = ["tricube", "fit_loess", "masked_median"]

# Classic LOWESS constants: bisquare cut-off at 6 median residuals; Huber at 1.345 sigma with
# sigma = median / 0.6745.
BISQUARE_C = 6.0
HUBER_C = 1.345 / 0.6745

# What a robust step's checkpoint keeps for its backward pass: the median's pick ((W, n)
# int8) and the fit's window sums ((n,) and (d, n) each), the outputs of its loops over the
# window; the rest (the basis polynomials, the fitted values and residuals, (W, d, n)) is
# recomputed elementwise. Recomputing the loops too (the median's W^2 rank compares, the
# sums) made a tuning step (MH_04, 1,349 poses) 1.5x slower than JAX's own derivative.
_PICK, _SUMS = "median_pick", "loess_sums"  # the names they are tagged by
_KEEP = jax.checkpoint_policies.save_only_these_names(_PICK, _SUMS)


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


def _median_ranks(x: Array, valid: Array) -> tuple[Array, Array, Array, Array, Array]:
    """The order keys of ``x`` (the largest key where not ``valid``), each entry's rank
    ``(W, n)``, the ranks of the two middle entries ``(n,)``, their keys ``(2, n)`` and the
    count of valid entries.

    The middle entries are found by rank, not by sorting: each entry's rank (the entries
    below it, ties broken by position) is counted in one loop over the window, ``W^2``
    integer compares per window, and the entries of the two middle ranks are picked: several
    times faster than XLA's sort along the window axis (``benchmarks/README.md``)."""
    k = _order_key(x)
    k = jnp.where(valid, k, jnp.iinfo(k.dtype).max)
    W = x.shape[0]
    c = jnp.sum(valid, axis=0)
    mid = jnp.stack([jnp.clip((c - 1) // 2, 0, W - 1), jnp.clip(c // 2, 0, W - 1)])
    pos = jnp.arange(W)[:, None]

    def count(j: Array, rank: Array) -> Array:  # entry j is below, or equal and before
        kj = k[j][None]
        return rank + ((kj < k) | ((kj == k) & (j < pos))).astype(jnp.int32)

    rank = jax.lax.fori_loop(0, W, count, jnp.zeros_like(k, jnp.int32))
    zero = jnp.zeros((), k.dtype)
    keys = jnp.stack([jnp.sum(jnp.where(rank == r[None], k, zero), 0, dtype=k.dtype) for r in mid])
    return k, rank, mid, keys, c


@jax.custom_jvp
def masked_median(x: Float[Array, "W n"], valid: Bool[Array, "W n"]) -> Float[Array, " n"]:
    """Median over the leading axis of the entries where ``valid`` (0 where none is): the
    mean of the two middle entries of an even count. Its derivative is that of the middle
    entries by rank (equal ones ranked by position)."""
    *_, keys, c = _median_ranks(x, valid)
    value = jax.lax.bitcast_convert_type(_order_key(keys), x.dtype)  # the two middle entries
    return jnp.where(c > 0, 0.5 * (value[0] + value[1]), jnp.zeros((), x.dtype))


@masked_median.defjvp
def _masked_median_jvp(primals: tuple[Array, Array], tangents: tuple[Array, Array]) -> Any:
    """The middle entries picked by a product with their indicator (whose transpose is a
    product: a gather transposes into a scatter, slow on CPU), the value as the tangent (so
    that a second derivative is right)."""
    (x, valid), (dx, _) = primals, tangents
    _, rank, mid, _, c = _median_ranks(x, valid)
    hits = (rank == mid[0][None]).astype(jnp.int8) + (rank == mid[1][None])
    hits = checkpoint_name(hits, _PICK)  # (W, n) int8, kept by _KEEP
    pick = jnp.where(c > 0, 0.5, 0).astype(x.dtype)[None] * hits
    return wsum(pick * x), wsum(pick * dx)


class _Basis(NamedTuple):
    """A window's weighted fit in its orthogonal polynomial basis (:func:`_solve`), one entry
    per basis polynomial ``p_j`` up to the fit's degree: its values at the neighbours ``P``
    ``(W, n)`` (``p0 = 1``), its derivative in ``tau`` with the recurrence's coefficients
    held ``dP`` ``(W, n)`` (``None`` for ``p0``), its value at ``tau = 0`` ``e`` ``(n,)``,
    ``1 / |p_j|^2`` under the weights ``inv`` ``(n,)`` (0 where the coefficient is dropped)
    and its coefficients ``c`` ``(d, n)``; then the fit's value at ``tau = 0`` ``b0``
    ``(d, n)`` and at the neighbours ``fitted`` ``(W, d, n)``."""

    P: tuple[Array, ...]
    dP: tuple[Array | None, ...]
    e: tuple[Array, ...]
    inv: tuple[Array, ...]
    c: tuple[Array, ...]
    b0: Array
    fitted: Array


def _kept(sums: tuple[Array, ...]) -> tuple[Array, ...]:
    """The window sums ``(n,)`` or ``(d, n)``, named for the robust steps' checkpoint
    (:data:`_KEEP`): a step's backward pass reads them, not the loop that made them."""
    return tuple(checkpoint_name(x, _SUMS) for x in sums)


def _solve(Z: Array, tau: Array, w: Array, degree: int) -> _Basis:
    """:func:`_wls`'s fit and its basis (:class:`_Basis`)."""
    eps = float(jnp.finfo(Z.dtype).eps)
    rtol = max(1e-9, (1e3 * eps) ** 2)
    recip = lambda x, ok: jnp.where(ok, 1 / jnp.where(ok, x, 1), 0)
    one = jnp.ones_like(tau)

    extra = (0, 2, 3)[degree]  # the moments S1, S2 (degree 1 and 2) and S4 (degree 2)

    def t1(x: tuple) -> tuple:
        wk, zk, tk = x
        return (wk, wk[None] * zk) + (wk * tk, wk * tk**2, wk * tk**4)[:extra]

    S0, SZ, *St = _kept(fold(t1, w, Z, tau))
    inv0 = recip(S0, S0 > 0)
    c0 = SZ * inv0[None]  # the weighted mean; 0 where no weight
    b0, fitted = c0, jnp.broadcast_to(c0[None], Z.shape)
    basis = [(one, None, jnp.ones_like(S0), inv0, c0)]  # p0 = 1: no derivative
    if degree:
        a1 = St[0] * inv0
        p1 = tau - a1[None]  # (W, n)

        def t2(x: tuple) -> tuple:
            wk, zk, tk, pk = x
            wp = wk * pk
            return wp * pk, wp[None] * zk, wp * pk * tk

        S11, SpZ, S11t = _kept(fold(t2, w, Z, tau, p1))
        ok1 = S11 > rtol * St[1]
        inv1 = recip(S11, ok1)
        c1 = SpZ * inv1[None]
        b0 = b0 - c1 * a1[None]  # p1(0) = -a1
        fitted = fitted + c1[None] * p1[:, None]
        basis.append((p1, one, -a1, inv1, c1))
    if degree == 2:
        a2, beta = S11t * inv1, S11 * inv0
        p2 = (tau - a2[None]) * p1 - beta[None]

        def t3(x: tuple) -> tuple:
            wk, zk, pk = x
            wp = wk * pk
            return wp * pk, wp[None] * zk

        S22, Sp2Z = _kept(fold(t3, w, Z, p2))
        ok2 = ok1 & (S11 * S22 > rtol * St[1] * St[2])
        c2 = jnp.where(ok2[None], Sp2Z / jnp.where(ok2, S22, 1)[None], 0)
        b0 = b0 + c2 * (a1 * a2 - beta)[None]  # p2(0) = a1 a2 - beta
        fitted = fitted + c2[None] * p2[:, None]
        dp2 = 2 * tau - (a1 + a2)[None]  # p1' (tau - a2) + p1, p1' = 1
        basis.append((p2, dp2, a1 * a2 - beta, recip(S22, ok2), c2))
    P, dP, e, inv, c = (tuple(x) for x in zip(*basis, strict=True))
    return _Basis(P, dP, e, inv, c, b0, fitted)


@functools.partial(jax.custom_jvp, nondiff_argnums=(3,))
def _wls(Z: Array, tau: Array, w: Array, degree: int) -> tuple[Array, Array]:
    """Weighted least squares per coordinate in the basis of the window's orthogonal
    polynomials (``p0 = 1``, ``p1 = tau - a1``, ``p2 = (tau - a2) p1 - beta``, orthogonal
    under the weights ``w``; the Stieltjes recurrence), which is the QR factorisation of the
    weighted design written out: unlike the normal equations (whose cofactors lose all of
    float32's digits when the kernel holds few points), each coefficient is a ratio of
    window sums of well-scaled terms. Returns ``b0`` ``(d, n)``, the fit's value at
    ``tau = 0``, and the fitted values at every neighbour ``(W, d, n)``.

    Degenerate designs fall back to the next lower degree, as the normal equations' rule
    says: degree 1 where ``det [[S0 S1] [S1 S2]] > rtol S0 S2`` (``S_p = sum w tau^p``), degree
    2 where also ``det`` of the 3x3 moment matrix ``> rtol S0 S2 S4``; the determinants are
    ``S0 |p1|^2`` and ``S0 |p1|^2 |p2|^2``. ``rtol`` is ``1e-9``, and ``(1e3 eps)^2`` where that
    is larger (float32), below which the last digits would be rounding.

    The window sums are three :func:`~dqjax.fits.sums.fold` loops, one per basis
    polynomial (each needs the sums of the one before). The derivative is the least-squares
    fit's own (:func:`_wls_jvp`), not the recurrence's differentiated step by step."""
    fit = _solve(Z, tau, w, degree)
    return fit.b0, fit.fitted


@_wls.defjvp
def _wls_jvp(degree: int, primals: tuple, tangents: tuple) -> tuple:
    """The derivative of a weighted least-squares fit, written in its basis (held fixed:
    the fit does not depend on the basis, only on the space it spans). With residuals
    ``r = Z - fitted`` and the fit's slope ``f'`` at each neighbour, a change ``(dZ, dtau,
    dw)`` moves coefficient ``j`` by ``inv_j sum_k [p_j(tau_k) (w_k (dZ_k - f'_k dtau_k)
    + dw_k r_k) + p_j'(tau_k) dtau_k w_k r_k]`` and each fitted value also by ``f'_k
    dtau_k``. Its transpose is a few products and one sum over the window per basis
    polynomial, where the recurrence's own derivative transposes every window broadcast
    into a reduction (slow on XLA's CPU, :mod:`dqjax.fits.sums`)."""
    (Z, tau, w), (dZ, dtau, dw) = primals, tangents
    fit = _solve(Z, tau, w, degree)
    W = Z.shape[0]
    r = Z - fit.fitted
    q = w[:, None] * dZ + dw[:, None] * r  # (W, d, n)
    dfit = 0
    if degree:
        pairs = zip(fit.c[1:], fit.dP[1:], strict=True)
        slope = add(c[None] * dp[:, None] for c, dp in pairs) * dtau[:, None]
        q, dfit = q - w[:, None] * slope, slope
    dc = [wsum(q) * fit.inv[0][None]]
    for j in range(1, degree + 1):
        s = wsum(fit.P[j][:, None] * q + (fit.dP[j] * dtau * w)[:, None] * r)
        dc.append(s * fit.inv[j][None])
    db0 = add(e[None] * d for e, d in zip(fit.e, dc, strict=True))
    dfit = dfit + add(spread(d, W) * p[:, None] for d, p in zip(dc, fit.P, strict=True))
    return (fit.b0, fit.fitted), (db0, dfit)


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
    if not iters:
        return _wls(Z, tau, w0, degree)[0]
    # A window that its polynomial fits exactly (no more points in the kernel than
    # coefficients: a leave-one-out fit at a small bandwidth) has residuals of rounding size,
    # whose median is no scale: the robust weights would be noise, and a point weighted out
    # would change the fit's degree. Below this floor the window is not reweighted (LOWESS
    # stops its iterations on the same condition).
    zz = ksum(jnp.moveaxis(Z * Z, 1, 0))  # (W, n)
    zmax = jnp.sqrt(jnp.max(jnp.where(valid, zz, 0), axis=0))
    floor = 1e3 * jnp.finfo(Z.dtype).eps * jax.lax.stop_gradient(zmax)

    def reweight(_: int, w: Array) -> Array:
        """The robust weights ``(W, n)`` of the fit with weights ``w``."""
        R = Z - _wls(Z, tau, w, degree)[1]
        e2 = ksum(jnp.moveaxis(R * R, 1, 0))  # (W, n)
        pos = e2 > 0
        e = jnp.where(pos, jnp.sqrt(jnp.where(pos, e2, 1)), 0)
        s = masked_median(e, valid)
        s_ok = s > floor
        u = jnp.where(s_ok[None], e / (c * jnp.where(s_ok, s, 1))[None], 0)
        if robust == "bisquare":
            rw = jnp.where(u < 1, (1 - jnp.minimum(u, 1) ** 2) ** 2, 0)
        else:
            rw = jnp.where(u > 1, 1 / jnp.maximum(u, 1), 1)
        return w0 * rw

    # A loop, not the steps written out: its body is compiled once, and it runs as fast. Each
    # step is checkpointed: a gradient keeps each step's weights and recomputes one step's
    # fit at a time, whose working set stays in cache (all three steps' residuals at 2,048
    # windows did not, and the backward pass ran two to three times slower). It keeps what
    # its loops made (_KEEP), so that the recompute is elementwise.
    step = jax.checkpoint(reweight, prevent_cse=False, policy=_KEEP)
    w = jax.lax.fori_loop(0, iters, step, w0)
    return _wls(Z, tau, w, degree)[0]
