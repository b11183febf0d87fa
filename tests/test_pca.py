"""The filters' eigen-kernel against numpy: the top eigenvector, its custom JVP (against the
first-order perturbation formula evaluated with numpy's eigh, and against finite differences
of eigh), finite gradients where eigenvalues repeat, and the written-out SPD solve."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dqjax.fits import lines as pca
from tests.conftest import tol


def _spd(rng, d, n, gap=True):
    """(d, d, n) random covariances; with ``gap`` a well separated top eigenvalue."""
    A = rng.normal(size=(n, d, d))
    C = A @ np.swapaxes(A, -1, -2) / d
    if gap:
        u = rng.normal(size=(n, d))
        u /= np.linalg.norm(u, axis=-1, keepdims=True)
        C = C + 50.0 * u[:, :, None] * u[:, None, :]
    return np.moveaxis(C, 0, -1)  # (d, d, n)


def _align(v, ref):
    """Flip each column of ``v`` (d, n) to the sign of ``ref``."""
    return v * np.sign(np.sum(v * ref, axis=0))[None]


def _eig_top(C):
    """numpy's top eigenvector of each (d, d) slice of C (d, d, n), shape (d, n)."""
    _, V = np.linalg.eigh(np.moveaxis(C, -1, 0))
    return V[..., -1].T


@pytest.mark.parametrize("d", [3, 6])
def test_top_eigvec_matches_eigh(dtype, d):
    rng = np.random.default_rng(d)
    C = _spd(rng, d, 50)
    v0 = np.ones((d, 50))
    v = np.asarray(
        pca.top_eigvec(jnp.asarray(C, dtype), jnp.asarray(v0, dtype), *pca._budget(pca.COLD, dtype))
    )
    assert v.dtype == dtype
    ref = _eig_top(C)
    np.testing.assert_allclose(_align(v, ref), ref, atol=tol(dtype, 20))


@pytest.mark.parametrize("d", [3, 6])
def test_jvp_matches_eigh_perturbation_and_finite_differences(d):
    """float64: the JVP against ``sum_j u_j u_j^T dC v / (l_1 - l_j)`` from numpy's eigh,
    and against central differences of eigh's top eigenvector."""
    rng = np.random.default_rng(10 + d)
    n = 20
    C = _spd(rng, d, n)
    dC = _spd(rng, d, n, gap=False) - _spd(rng, d, n, gap=False)  # symmetric direction
    v0 = jnp.ones((d, n))
    f = lambda C: pca.top_eigvec(C, v0, 2, 40)
    v, dv = jax.jit(lambda C, dC: jax.jvp(f, (C,), (dC,)))(jnp.asarray(C), jnp.asarray(dC))
    v, dv = np.asarray(v), np.asarray(dv)
    lam, U = np.linalg.eigh(np.moveaxis(C, -1, 0))  # (n, d), (n, d, d)
    ref = np.empty((d, n))
    for k in range(n):
        u1 = U[k, :, -1]
        out = np.zeros(d)
        for j in range(d - 1):
            uj = U[k, :, j]
            out += uj * (uj @ dC[:, :, k] @ u1) / (lam[k, -1] - lam[k, j])
        ref[:, k] = out * np.sign(u1 @ v[:, k])
    # eps = 1e-6 of the trace regularises the gap: agreement to that relative order
    np.testing.assert_allclose(dv, ref, atol=1e-4 * np.abs(ref).max())
    h = 1e-6
    vp = _eig_top(C + h * dC)
    vm = _eig_top(C - h * dC)
    fd = (_align(vp, v) - _align(vm, v)) / (2 * h)
    np.testing.assert_allclose(dv, fd, atol=1e-4 * np.abs(fd).max())


@pytest.mark.parametrize("case", ["zero", "identity", "rank1_repeated_rest", "double_top"])
def test_gradients_finite_where_eigenvalues_repeat(dtype, case):
    d, n = 6, 4
    if case == "zero":
        C = np.zeros((d, d))
    elif case == "identity":
        C = np.eye(d)
    elif case == "rank1_repeated_rest":
        u = np.arange(1.0, d + 1) / np.linalg.norm(np.arange(1.0, d + 1))
        C = np.outer(u, u)
    else:  # the top eigenvalue itself repeated
        C = np.diag([2.0, 2.0, 1.0, 0.0, 0.0, 0.0])
    C = jnp.asarray(np.repeat(C[:, :, None], n, axis=-1), dtype)
    v0 = jnp.ones((d, n), dtype)
    g = _repeat_grad(C, v0)  # one program per dtype for the four cases
    assert g.dtype == dtype
    assert np.all(np.isfinite(np.asarray(g)))


_repeat_grad = jax.jit(
    jax.grad(lambda C, v0: jnp.sum(pca.top_eigvec(C, v0, 4, 4) * jnp.arange(C.shape[0])[:, None]))
)


@pytest.mark.parametrize("d", [3, 6])
def test_cholesky_solve_matches_numpy(dtype, d):
    rng = np.random.default_rng(d)
    n = 30
    A = rng.normal(size=(n, d, d))
    M = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(d)
    M[-1] = -M[-1]  # one indefinite system: must be flagged
    b = rng.normal(size=(n, d))
    ref = np.linalg.solve(M, b[..., None])[..., 0]
    Mj = jnp.asarray(np.moveaxis(M, 0, -1), dtype)
    floor = jnp.full((n,), 1e-3, dtype)  # below the smallest eigenvalue (0.1)
    L, ok = jax.jit(pca._cholesky)(Mj, floor)
    x = np.asarray(jax.jit(pca._cholesky_solve)(L, jnp.asarray(b.T, dtype))).T  # (n, d)
    assert x.dtype == dtype
    np.testing.assert_array_equal(np.asarray(ok), np.arange(n) < n - 1)
    assert np.all(np.isfinite(x[:-1]))
    cond = np.linalg.cond(M[:-1]).max()
    np.testing.assert_allclose(
        x[:-1], ref[:-1], atol=tol(dtype, 10) * cond * np.abs(ref[:-1]).max()
    )


def test_gradients_bounded_when_power_iteration_has_not_converged(dtype):
    """A nearly repeated top pair (relative gap <= 1e-4), a random rotation and random starts
    with a short budget (IRLS's warm-start budget): some v are far from the top eigenvector
    and their Rayleigh quotient falls below the second eigenvalue. The JVP must stay finite
    and below the ``1 / eps`` scale (``eps = 1e-6`` of the trace)."""
    rng = np.random.default_rng(0)
    d, n = 6, 2000
    lam = np.array([1.0, 1.0 - 1e-4 * rng.random(), 0.5, 0.2, 0.1, 0.0])
    U = np.linalg.qr(rng.normal(size=(n, d, d)))[0]
    C = jnp.asarray(np.einsum("nij,j,nkj->ikn", U, lam, U), dtype)
    v0 = jnp.asarray(rng.normal(size=(d, n)), dtype)
    weights = jnp.arange(1.0, d + 1, dtype=dtype)[:, None]
    g = jax.jit(jax.grad(lambda C: jnp.sum(pca.top_eigvec(C, v0, *pca.WARM) * weights)))(C)
    g = np.asarray(g)
    assert np.all(np.isfinite(g))
    assert np.abs(g).max() < 6 * 10 / (1e-6 * lam.sum())


def test_the_shortcuts_follow_the_leaves_they_read():
    """The static shortcuts of a filter (WPCA's default prior D = I, PCA's placement 0: the
    work they make needless skipped) are taken where the leaf each reads holds values,
    whatever the other leaves hold (a blend traced, as ``tune`` traces it), and not where
    that leaf is traced; the poses agree with the eager ones either way."""
    from dqjax import filters, smooth
    from tests.trajectories import curved

    f = filters.WPCA(9, placement=0.0)
    offs = tuple(range(-4, 5))
    seen = {}

    def opts_of(g, key):
        o = g._opts(offs, False)
        seen[key] = (o.plain_prior, o.placed)

    opts_of(f, "concrete")
    jax.jit(lambda b: opts_of(f.replace(blend=b), "blend traced"))(jnp.ones(2))
    jax.jit(lambda L: opts_of(f.replace(L=L), "L traced"))(jnp.eye(6))
    jax.jit(lambda p: opts_of(f.replace(placement=p), "placement traced"))(0.0)
    assert seen["concrete"] == (True, False)
    assert seen["blend traced"] == (True, False)
    assert seen["L traced"] == (False, False)
    assert seen["placement traced"] == (True, True)

    Q = curved(np.random.default_rng(4), 40, noise=0.01)
    want = np.asarray(smooth(Q, f))
    for traced in ("blend", "L", "placement"):
        run = jax.jit(lambda v, k=traced: smooth(Q, f.replace(**{k: v})))
        got = np.asarray(run(getattr(f, traced)))
        np.testing.assert_allclose(got, want, atol=tol(got.dtype.type, 2), err_msg=traced)
