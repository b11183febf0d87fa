"""Weighted principal-line fits of many small point sets at once (the filters' kernel).

Layout: the point sets are stored *structure of arrays*, ``Z`` of shape ``(W, d, n)``: ``W``
points (the window's neighbours, a static, small number), ``d`` coordinates (3 or 6) and
``n`` independent sets (all windows of all trajectories). A fit's moments over the window
axis are one :func:`~dqjax.fits.sums.fold` (a loop over the neighbours; see that module for
why, with figures); the other small axes (the ``d`` coordinates, the eigen-solver's ``d x d``
products) are written out as adds of ``(n,)`` slices, where a stacked axis would only
multiply the graph; XLA's compile time grows with the graph, nearly in proportion, so the
moments are summed over ``(d - i, n)`` rows and the power iteration's steps run in a
``fori_loop`` (a fourth of the compile time of writing everything out).

The top eigenvector uses power iteration on a repeatedly squared, trace-normalised covariance
(fast, and warm-started across IRLS iterations) and a custom JVP: the exact first-order
perturbation of the top eigenvector, ``dv = sum_j u_j u_j^T dC v / (lambda_1 - lambda_j + eps)``,
computed by one small SPD solve (a Cholesky factorisation written out). ``eps`` (``1e-6`` of
the trace, with an absolute floor) keeps it finite when eigenvalues repeat (constant poses,
truncated windows); where the top eigenvalue is simple, the gap exceeds ``eps`` and the power
iteration has converged, the gradient is the exact one; where it has not converged it stays
finite (see the comments in the JVP).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .sums import add, fold, ksum

__all__ = ["LineFit", "fit_line", "irls_line", "top_eigvec", "masked_mean", "moments"]

# Power iteration budget: (squarings of C, matrix-vector steps). A squaring costs as much as
# six steps, so plain steps are cheaper up to powers of about 40. A cold start (the first fit,
# from the window's chord) takes 24 steps, a warm start (IRLS refits, from the previous
# direction) 6: the error shrinks like (lambda_2 / lambda_1)^steps.
# float64 takes twice the steps, for twice the digits.
COLD = (0, 24)
WARM = (0, 5)
# IRLS refits its line ``iters`` more times, so its first fit can start cheaper.
IRLS_COLD = (0, 10)


def _budget(b: tuple[int, int], dtype) -> tuple[int, int]:
    return (b[0], b[1] * 2) if jnp.dtype(dtype).itemsize >= 8 else b


Vec = list  # list of d arrays of shape (n,)
Mat = list  # list of d lists of d arrays of shape (n,)


def masked_mean(x: Float[Array, "W n"], m: Float[Array, "W n"]) -> Float[Array, " n"]:
    """Weighted mean over the leading axis: ``sum m x / sum m`` (``0`` where ``sum m == 0``)."""
    sm = ksum(m)
    return ksum(m * x) / jnp.where(sm > 0, sm, 1)


def _mat(C: Array) -> Mat:
    d = C.shape[0]
    return [[C[i, j] for j in range(d)] for i in range(d)]


def _matvec(C: Mat, v: Vec) -> Vec:
    return [add([C[i][j] * v[j] for j in range(len(v))]) for i in range(len(v))]


def _matmul(A: Mat, B: Mat) -> Mat:
    d = len(A)
    return [[add([A[i][j] * B[j][l] for j in range(d)]) for l in range(d)] for i in range(d)]


def _trace(C: Mat) -> Array:
    return add([C[i][i] for i in range(len(C))])


def _dot(u: Vec, v: Vec) -> Array:
    return add([a * b for a, b in zip(u, v, strict=True)])


def _power(C: Array, v0: Array, squarings: int, steps: int) -> Array:
    """Power iteration on ``C`` ``(d, d, n)`` from ``v0`` ``(d, n)``: ``squarings`` times
    ``C <- C^2 / tr``, then ``steps`` normalised matrix-vector steps in a ``fori_loop``
    (its body written out over the ``(n,)`` slices; a loop compiles once, unrolled steps
    compile each)."""
    tiny = jnp.finfo(C.dtype).tiny
    A = _mat(C)
    for _ in range(squarings + 1):
        tr = 1 / (_trace(A) + tiny)
        A = [[a * tr for a in row] for row in A]
        if _ < squarings:
            A = jax.lax.optimization_barrier(_matmul(A, A))

    def step(_: int, v: Array) -> Array:
        u = _matvec(A, [v[i] for i in range(v.shape[0])])
        nrm = jax.lax.rsqrt(_dot(u, u) + tiny)
        return jnp.stack([x * nrm for x in u])

    return jax.lax.fori_loop(0, steps, step, v0)


@functools.partial(jax.custom_jvp, nondiff_argnums=(2, 3))
def top_eigvec(
    C: Float[Array, "d d n"], v0: Float[Array, "d n"], squarings: int, steps: int
) -> Float[Array, "d n"]:
    """Top eigenvector ``(d, n)`` of symmetric PSD ``C`` ``(d, d, n)``, started from ``v0``.

    Unit norm (zero where ``C == 0``); the sign is arbitrary. Gradients: see the module doc.
    """
    return _power(C, v0, squarings, steps)


@top_eigvec.defjvp
def _top_eigvec_jvp(squarings, steps, primals, tangents):
    C, v0 = primals
    dC, _ = tangents  # the converged eigenvector does not depend on the start
    v = top_eigvec(C, v0, squarings, steps)
    d = C.shape[0]
    # (d, n) vectors and (d, d, n) matrices, products summed over written-out columns
    Cv = add([C[:, j] * v[j][None] for j in range(d)])
    lam = ksum(v * Cv)
    # dC v: linear in dC, so its transpose is d broadcasts, not d * d zero-padded slices
    rhs = add([dC[:, j] * v[j][None] for j in range(d)])
    rhs = rhs - v * jnp.sum(v * rhs, axis=0)[None]  # remove the v component
    # C is accumulated in one pass, so rounding can leave it slightly indefinite (a window of
    # identical poses gives a trace of -1e-47 in float64): clamp what must be positive
    tr = jnp.maximum(add([C[i, i] for i in range(d)]), 0)
    eps = 1e-6 * tr + jnp.sqrt(jnp.finfo(C.dtype).tiny)
    # M = (lam + eps) I - C + lam v v^T has eigenvalues lam + eps and lam - lam_j + eps >= eps
    # when v is the top eigenvector. v comes from a fixed power-iteration budget, though:
    # where the top eigenvalues nearly repeat, or IRLS reweighting has just changed which
    # direction is on top, v is not converged and lam (its Rayleigh quotient) falls short of
    # lambda_1, so M is indefinite. The shift |C v - lam v| (zero for an exact eigenvector)
    # covers a v that mixes the top eigenvectors; where M is still not positive definite
    # (a pivot below eps / 2) lam + shift is replaced by 2 |C|_F >= 2 |lambda_j| for every j,
    # whose M has every eigenvalue >= |C|_F + eps, whatever the rounding: a damped but finite
    # derivative for an eigenvector that the forward pass did not resolve either. The
    # factorisations use primal values only, so reverse mode differentiates the
    # substitutions alone.
    res = Cv - lam[None] * v
    r2 = ksum(res * res)
    pos = r2 > 0
    shift = jnp.where(pos, jnp.sqrt(jnp.where(pos, r2, 1)), 0)
    f2 = ksum(ksum(C * C))
    pos = f2 > 0
    fro = jnp.where(pos, jnp.sqrt(jnp.where(pos, f2, 1)), 0)
    lam = jnp.maximum(lam, 0)  # (rounding) C is PSD in exact arithmetic
    base = lam[None, None] * (v[:, None] * v[None, :]) - C
    eye = jnp.eye(d, dtype=C.dtype)[:, :, None]
    floor = 0.5 * eps
    system = lambda top: base + eye * (top + eps)[None, None]
    _, ok = _cholesky(system(lam + shift), floor)
    # where the first system is positive definite enough the second is the same one
    L, _ = _cholesky(system(jnp.where(ok, lam + shift, 2 * fro)), floor)
    return v, _cholesky_solve(L, rhs)


def _cholesky(M: Array, floor: Array) -> tuple[list, Array]:
    """Lower Cholesky factor of symmetric ``M`` ``(d, d, n)`` as its columns (column ``j``
    ``(d - j, n)``: rows ``j..d-1``), written out over the columns, and ``ok`` ``(n,)``:
    every pivot at least ``floor``. Where ``ok`` it is the factor of ``M``; elsewhere (``M``
    not positive definite enough) it is meaningless and may overflow, and the caller must
    not use it. (A batched ``jnp.linalg.solve`` of tiny systems is a LAPACK call, slow on
    CPU, and seen to deadlock from two threads of XLA's pool.)"""
    d = M.shape[0]
    cols: list = []
    ok = jnp.ones(floor.shape, bool)
    for j in range(d):
        # column j of M from row j down, less sum_k L[j:, k] L[j, k] over earlier columns
        c = M[j:, j]
        if j:
            c = c - add([cols[k][j - k :] * cols[k][j - k][None] for k in range(j)])
        piv = c[0]
        ok = ok & (piv >= floor)
        diag = jnp.sqrt(jnp.maximum(piv, floor))
        cols.append(jnp.concatenate([diag[None], c[1:] / diag[None]]) if j < d - 1 else diag[None])
    return cols, ok


def _cholesky_solve(cols: list, b: Array) -> Array:
    """``x`` ``(d, n)`` with ``L L^T x = b`` (``L``'s columns from :func:`_cholesky`)."""
    d = b.shape[0]
    y: list = [None] * d  # L y = b, column by column
    r = b
    for j in range(d):
        y[j] = r[0] / cols[j][0]
        if j < d - 1:
            r = r[1:] - cols[j][1:] * y[j][None]
    x: list = [None] * d  # L^T x = y: row j of L^T is column j of L
    for j in reversed(range(d)):
        rest = [cols[j][k - j] * x[k] for k in range(j + 1, d)]
        x[j] = (y[j] - add(rest) if rest else y[j]) / cols[j][0]
    return jnp.stack(x)


class LineFit(NamedTuple):
    """A fitted line per point set: mean ``mu`` ``(d, n)``, unit direction ``v`` ``(d, n)``,
    and the weights ``w`` ``(W, n)`` that :meth:`place` uses (the fit's own weights; after
    IRLS the bounded ones, see :func:`irls_line`)."""

    mu: Float[Array, "d n"]
    v: Float[Array, "d n"]
    w: Float[Array, "W n"]

    def _origin_coord(self) -> Float[Array, " n"]:
        """``c0 = -(v . mu)``: the along-line coordinate of the origin's projection."""
        return -ksum(self.v * self.mu)

    def project_origin(self) -> Float[Array, "d n"]:
        """The origin (the window's centre) projected onto the line: ``mu - v (v . mu)``."""
        return self.mu + self.v * self._origin_coord()[None]

    def place(
        self, Z: Float[Array, "W d n"], tau: Float[Array, "W n"], lam: Array | float
    ) -> Float[Array, "d n"]:
        """The centre's point on the line, ``mu + v c``, ``c = (1 - lam) c0 + lam c1``.

        ``c0 = -(v . mu)`` is the paper's (the origin projected, :meth:`project_origin`);
        ``c1`` is the intercept at ``tau = 0`` of a straight-line fit of the along-line
        coordinates ``s_k = v . (Z_k - mu)`` against the neighbours' times ``tau_k`` with the
        fit's weights: the centre placed where its neighbours say it should be at its time,
        not where its own (possibly outlying) coordinate falls. A geodesic sampled at any
        times (``Z_k = tau_k xi``) gives ``c0 = c1``, so it stays a fixed point for every
        ``lam``. Where the weighted times have no spread (one neighbour) ``c1 = c0``."""
        d = Z.shape[1]
        s = add([(Z[:, i] - self.mu[i][None]) * self.v[i][None] for i in range(d)])  # (W, n)
        w = self.w
        S0, S1, S2 = ksum(w), ksum(w * tau), ksum(w * tau * tau)
        T0, T1 = ksum(w * s), ksum(w * tau * s)
        det = S0 * S2 - S1 * S1
        ok = det > 1e-6 * S0 * S2 + jnp.finfo(Z.dtype).tiny
        c0 = self._origin_coord()
        c1 = jnp.where(ok, (T0 * S2 - S1 * T1) / jnp.where(ok, det, 1), c0)
        c = c0 + lam * (c1 - c0)
        return self.mu + self.v * c[None]

    def residuals(self, Z: Float[Array, "W d n"]) -> Float[Array, "W n"]:
        """Distances ``|(Z_k - mu) - v v^T (Z_k - mu)|`` of each point to the line."""
        d = Z.shape[1]
        Zc = [Z[:, i] - self.mu[i][None] for i in range(d)]  # d x (W, n)
        proj = add([Zc[i] * self.v[i][None] for i in range(d)])
        r2 = add([(Zc[i] - proj * self.v[i][None]) ** 2 for i in range(d)])
        pos = r2 > 0
        return jnp.where(pos, jnp.sqrt(jnp.where(pos, r2, 1)), 0)


def _init_direction(Z: Array, w: Array, tr: Array) -> Array:
    """Cold start: the weighted chord from the earlier to the later half of the window, plus a
    small all-ones component (so that it is never orthogonal to every top eigenvector).
    ``Z`` ``(W, d, n)`` are the points, ``w`` ``(W, n)`` their weights, ``tr`` the trace of C."""
    W = Z.shape[0]
    half = W // 2
    wz = w[:, None] * Z
    chord = ksum(wz[W - half :]) - ksum(wz[:half])  # (d, n)
    # a start only (the converged direction does not depend on it): no derivative, and the
    # trace clamped, since the one-pass C of identical poses can round to a trace of -1e-47,
    # whose square root was a NaN start (and a NaN gradient where later code selected past it)
    chord = jax.lax.stop_gradient(chord)
    size = jnp.sqrt(jnp.maximum(ksum(chord * chord) + jax.lax.stop_gradient(tr), 0))
    tiny = jnp.finfo(tr.dtype).tiny
    return chord + (1e-3 * size + tiny)[None]


def moments(
    Z: Float[Array, "W d n"], w: Float[Array, "W n"]
) -> tuple[Float[Array, " n"], Float[Array, "d n"], Float[Array, "d d n"]]:
    """The weighted moments of each point set: ``sum_k w_k``, ``sum_k w_k Z_k`` and
    ``sum_k w_k Z_k Z_k^T`` (its upper triangle summed, then mirrored), in one
    :func:`~dqjax.fits.sums.fold` over the window."""
    d = Z.shape[1]
    iu, ju = np.triu_indices(d)

    def terms(x: tuple[Array, Array]) -> tuple[Array, Array, Array]:
        wk, zk = x
        wz = wk[None] * zk
        return wk, wz, wz[iu] * zk[ju]

    sw, s1, tri = fold(terms, w, Z)
    pos = np.zeros((d, d), int)
    pos[iu, ju] = pos[ju, iu] = np.arange(len(iu))
    return sw, s1, tri[pos.ravel()].reshape((d, d) + tri.shape[1:])


def fit_line(
    Z: Float[Array, "W d n"],
    w: Float[Array, "W n"],
    v0: Array | None = None,
    cold: tuple[int, int] = COLD,
) -> LineFit:
    """Weighted PCA line of each point set: ``mu = sum w Z / sum w``, covariance
    ``C = sum w (Z - mu)(Z - mu)^T / sum w``, ``v`` its top eigenvector. ``v0`` warm-starts
    the eigen-solver (a previous fit's direction).

    ``C`` is accumulated as ``sum w Z Z^T / sum w - mu mu^T``: one pass over the points (the
    centred form costs several passes on CPU). The window's centre is the origin of ``Z``, so
    the points are of the window's own size and the cancellation is in the small eigenvalues
    only, which do not move the top eigenvector beyond rounding.
    """
    sw, s1, s2 = moments(Z, w)
    inv = 1 / jnp.where(sw > 0, sw, 1)
    mu_a = s1 * inv[None]
    # symmetric exactly: s2 is, and mu_i mu_j == mu_j mu_i in floating point
    Ca = s2 * inv[None, None] - mu_a[:, None] * mu_a[None, :]
    if v0 is None:
        tr = add([Ca[i, i] for i in range(Ca.shape[0])])
        v0 = _init_direction(Z, w, tr * sw)
        v = top_eigvec(Ca, v0, *_budget(cold, Z.dtype))
    else:
        v = top_eigvec(Ca, v0, *_budget(WARM, Z.dtype))
    return LineFit(mu_a, v, w)


def irls_line(
    Z: Float[Array, "W d n"],
    w0: Float[Array, "W n"],
    m: Float[Array, "W n"],
    iters: int,
    delta: float,
) -> LineFit:
    """IRLS of Algorithm 1 as docs/paper.md reads eq. (52).

    Fit with the prior weights ``w0``; then ``iters`` times: ``r_k`` = distance of point k to
    the current line, ``w_k <- w0_k / max(delta, r_k / mean_j r_j)`` (the mean over the
    neighbours that exist, weighted by the window mask ``m``), and refit. Returns
    the last fit (``iters + 1`` fits in all), whose ``w`` are the bounded weights
    ``w0_k / max(1, r_k / mean_j r_j)`` of the last residuals, for :meth:`LineFit.place`.
    ``w0`` must already include the mask.

    The iterations are a ``fori_loop``: its body compiles once.
    """
    fit = fit_line(Z, w0, cold=IRLS_COLD if iters > 0 else COLD)
    sm = ksum(m)
    inv_count = 1 / jnp.where(sm > 0, sm, 1)

    def refit(f: LineFit) -> LineFit:
        r = f.residuals(Z)
        mr = ksum(m * r) * inv_count
        inv_mr = 1 / jnp.where(mr > 0, mr, 1)
        # w0 / max(delta, r / mean r); the normalisation of Algorithm 1 is left out: the fit
        # divides by sum(w), so it cannot change the result.
        ratio = r * inv_mr[None]
        w = w0 / jnp.maximum(delta, ratio)
        # for placing the centre along the line: bounded weights (delta = 1). A point on the
        # line but out of place in time has r ~ 0, so the fit's weight w0 / delta would let
        # it pull the placement; here it counts as much as its prior allows.
        return fit_line(Z, w, f.v)._replace(w=w0 / jnp.maximum(1, ratio))

    return jax.lax.fori_loop(0, iters, lambda _, f: refit(f), fit)
