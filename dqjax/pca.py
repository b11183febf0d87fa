"""Weighted principal-line fits of many small point sets at once (the filters' kernel).

Layout: the point sets are stored *structure of arrays*, ``Z`` of shape ``(W, d, n)``: ``W``
points (the window's neighbours, a static, small number), ``d`` coordinates (3 or 6) and
``n`` independent sets (all windows of all trajectories). Every sum over the small axes is
written out as plain adds of ``(n,)`` slices, which XLA fuses into vectorised loops over
``n``; on CPU this is many times faster than reductions or batched tiny matmuls, which
materialise ``(W, d, d, n)`` intermediates.

The top eigenvector uses power iteration on a repeatedly squared, trace-normalised covariance
(fast, and warm-started across IRLS iterations) and a custom JVP: the exact first-order
perturbation of the top eigenvector, ``dv = sum_j u_j u_j^T dC v / (lambda_1 - lambda_j + eps)``,
computed by one linear solve. ``eps`` (``1e-6`` of the trace, with an absolute floor) keeps
it finite when eigenvalues repeat (constant poses, truncated windows); where the top
eigenvalue is simple and the gap exceeds ``eps`` the gradient is the exact one.
"""

from __future__ import annotations

import functools
import operator
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

__all__ = ["LineFit", "fit_line", "irls_line", "top_eigvec", "ksum", "masked_mean"]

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


def _sum(xs) -> Array:
    return functools.reduce(operator.add, xs)


def ksum(a: Array) -> Array:
    """Sum over the leading (small, static) axis as unrolled adds."""
    return _sum([a[k] for k in range(a.shape[0])])


def masked_mean(x: Float[Array, "W n"], m: Float[Array, "W n"]) -> Float[Array, " n"]:
    """Weighted mean over the leading axis: ``sum m x / sum m`` (``0`` where ``sum m == 0``)."""
    sm = ksum(m)
    return ksum(m * x) / jnp.where(sm > 0, sm, 1)


def _mat(C: Array) -> Mat:
    d = C.shape[0]
    return [[C[i, j] for j in range(d)] for i in range(d)]


def _matvec(C: Mat, v: Vec) -> Vec:
    return [_sum([C[i][j] * v[j] for j in range(len(v))]) for i in range(len(v))]


def _matmul(A: Mat, B: Mat) -> Mat:
    d = len(A)
    return [[_sum([A[i][j] * B[j][l] for j in range(d)]) for l in range(d)] for i in range(d)]


def _trace(C: Mat) -> Array:
    return _sum([C[i][i] for i in range(len(C))])


def _dot(u: Vec, v: Vec) -> Array:
    return _sum([a * b for a, b in zip(u, v, strict=True)])


def _power(C: Array, v0: Array, squarings: int, steps: int) -> Array:
    tiny = jnp.finfo(C.dtype).tiny
    A = _mat(C)
    for _ in range(squarings + 1):
        tr = 1 / (_trace(A) + tiny)
        A = [[a * tr for a in row] for row in A]
        if _ < squarings:
            A = jax.lax.optimization_barrier(_matmul(A, A))
    v = [v0[i] for i in range(v0.shape[0])]
    for _ in range(steps):
        v = _matvec(A, v)
        nrm = jax.lax.rsqrt(_dot(v, v) + tiny)
        v = [x * nrm for x in v]
    return jnp.stack(v)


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
    vl = [v[i] for i in range(d)]
    lam = _dot(vl, _matvec(_mat(C), vl))
    rhs = _matvec(_mat(dC), vl)
    proj = _dot(vl, rhs)
    rhs = jnp.stack([r - a * proj for r, a in zip(rhs, vl, strict=True)])  # remove v component
    eye = jnp.eye(d, dtype=C.dtype)[:, :, None]
    eps = 1e-6 * _trace(_mat(C)) + jnp.sqrt(jnp.finfo(C.dtype).tiny)
    M = (lam + eps)[None, None] * eye - C + lam[None, None] * (v[:, None] * v[None, :])
    # (d, d, n) -> (n, d, d) for the batched solve
    dv = jnp.linalg.solve(jnp.moveaxis(M, -1, 0), jnp.moveaxis(rhs, -1, 0)[..., None])[..., 0]
    return v, jnp.moveaxis(dv, 0, -1)


class LineFit(NamedTuple):
    """A fitted line per point set: mean ``mu`` ``(d, n)``, unit direction ``v`` ``(d, n)``."""

    mu: Float[Array, "d n"]
    v: Float[Array, "d n"]

    def project_origin(self) -> Float[Array, "d n"]:
        """The origin (the window's centre) projected onto the line: ``mu - v (v . mu)``."""
        return self.mu - self.v * ksum(self.v * self.mu)[None]

    def residuals(self, Z: Float[Array, "W d n"]) -> Float[Array, "W n"]:
        """Distances ``|(Z_k - mu) - v v^T (Z_k - mu)|`` of each point to the line."""
        d = Z.shape[1]
        Zc = [Z[:, i] - self.mu[i][None] for i in range(d)]  # d x (W, n)
        proj = _sum([Zc[i] * self.v[i][None] for i in range(d)])
        r2 = _sum([(Zc[i] - proj * self.v[i][None]) ** 2 for i in range(d)])
        pos = r2 > 0
        return jnp.where(pos, jnp.sqrt(jnp.where(pos, r2, 1)), 0)


def _init_direction(x: list, ws: list, tr: Array) -> Array:
    """Cold start: the weighted chord from the earlier to the later half of the window, plus a
    small all-ones component (so that it is never orthogonal to every top eigenvector).
    ``x[k][i]`` are the points' coordinates, ``ws[k]`` their weights, ``tr`` the trace of C."""
    W, d = len(x), len(x[0])
    half = W // 2
    chord = [
        _sum([ws[k] * x[k][i] for k in range(W - half, W)])
        - _sum([ws[k] * x[k][i] for k in range(half)])
        for i in range(d)
    ]
    size = jnp.sqrt(_dot(chord, chord) + tr)
    tiny = jnp.finfo(tr.dtype).tiny
    return jnp.stack([c + 1e-3 * size + tiny for c in chord])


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
    W, d = Z.shape[0], Z.shape[1]
    x = [[Z[k, i] for i in range(d)] for k in range(W)]
    ws = [w[k] for k in range(W)]
    sw = _sum(ws)
    inv = 1 / jnp.where(sw > 0, sw, 1)
    mu = [_sum([ws[k] * x[k][i] for k in range(W)]) * inv for i in range(d)]
    C = [[None] * d for _ in range(d)]
    for i in range(d):
        for j in range(i, d):
            m2 = _sum([ws[k] * x[k][i] * x[k][j] for k in range(W)]) * inv
            C[i][j] = C[j][i] = m2 - mu[i] * mu[j]
    Ca = jnp.stack([jnp.stack(row) for row in C])
    mu_a = jnp.stack(mu)
    if v0 is None:
        v0 = _init_direction(x, ws, _trace(C) * sw)
        v = top_eigvec(Ca, v0, *_budget(cold, Z.dtype))
    else:
        v = top_eigvec(Ca, v0, *_budget(WARM, Z.dtype))
    return LineFit(mu_a, v)


def irls_line(
    Z: Float[Array, "W d n"],
    w0: Float[Array, "W n"],
    m: Float[Array, "W n"],
    iters: int,
    delta: float,
    unroll: bool = False,
) -> LineFit:
    """IRLS of Algorithm 1 as NOTES.md reads eq. (52).

    Fit with the prior weights ``w0``; then ``iters`` times: ``r_k`` = distance of point k to
    the current line, ``w_k <- w0_k / max(delta, r_k / mean_j r_j)`` (the mean over the
    neighbours that exist, weighted by the window mask ``m``), and refit. Returns
    the last fit (``iters + 1`` fits in all). ``w0`` must already include the mask.

    ``unroll=True`` writes the iterations out (XLA on CPU runs the body of a ``while`` loop
    several times slower than the same fusions at the top level: the streaming forward path
    uses it); the default is a ``fori_loop``, whose graph stays small to compile and to
    differentiate (an unrolled IRLS of a 31-pose window took >17 GB to compile its gradient).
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
        w = w0 / jnp.maximum(delta, r * inv_mr[None])
        return fit_line(Z, w, f.v)

    if unroll:
        for _ in range(iters):
            fit = refit(fit)
        return fit
    return jax.lax.fori_loop(0, iters, lambda _, f: refit(f), fit)
