from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import filters
from dqjax.engine.call import Call
from dqjax.filters import Loess
from dqjax.tune import make_loss
from tests.conftest import tol
from tests.jitted import jdq
from tests.oracles import pose_mats, same_pose, slow_loess
from tests.trajectories import curved


def test_matches_slow_loop_with_irregular_timestamps():
    rng = np.random.default_rng(0)
    Q = curved(rng, 30, noise=0.01)
    t = np.cumsum(rng.uniform(0.5, 1.5, 30))
    for space in ("dual", "split"):
        for degree in (1, 2):
            out = dqjax.smooth(Q, Loess(9, degree=degree, space=space), timestamps=t)
            ref = slow_loess(Q, t, 9, degree=degree, space=space)
            np.testing.assert_allclose(pose_mats(np.asarray(out)), ref, atol=1e-8)


@pytest.mark.parametrize("space", ["dual", "split"])
def test_geodesic_at_irregular_times_is_a_fixed_point(dtype, space):
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.2, 1.8, 40))
    xi = np.array([0.01, -0.02, 0.015, 0.05, 0.02, -0.01])
    if space == "split":  # a geodesic of H1 x R3 too: a screw along its axis through 0
        xi = np.array([0.01, -0.02, 0.015, 0.01, -0.02, 0.015]) * 2
    Q = np.asarray(jdq.exp(t[:, None] * xi[None])).astype(dtype)
    out = np.asarray(dqjax.smooth(Q, Loess(9, space=space), timestamps=t))
    tol = 5e-5 if dtype == np.float32 else 1e-10
    for a, b in zip(out, Q, strict=True):
        assert same_pose(a, b) <= tol


def test_quadratic_motion_is_recovered_exactly_with_degree_2(dtype):
    t = np.linspace(0, 4, 41)
    f = 0.3 * t + 0.05 * t**2
    xi = np.array([0.05, 0.1, -0.05, 0.3, -0.2, 0.4])
    Q = np.asarray(jdq.exp(f[:, None] * xi[None])).astype(dtype)
    tol = 5e-5 if dtype == np.float32 else 1e-10
    out2 = np.asarray(dqjax.smooth(Q, Loess(9, degree=2), timestamps=t))
    err2 = max(same_pose(a, b) for a, b in zip(out2, Q, strict=True))
    assert err2 <= tol
    out1 = np.asarray(dqjax.smooth(Q, Loess(9, degree=1), timestamps=t))
    err1 = max(same_pose(a, b) for a, b in zip(out1, Q, strict=True))
    assert err1 > 10 * tol  # degree 1 cannot follow the curvature


def test_outlier_at_the_centre_is_removed_where_irls_keeps_part_of_it():
    rng = np.random.default_rng(2)
    truth = curved(rng, 41, noise=0.0, speed=0.02)
    noisy = np.array(jdq.mul(truth, jdq.exp(0.002 * rng.normal(size=(41, 6)))))
    noisy[20] = np.asarray(jdq.mul(noisy[20], jdq.exp(np.array([0.15, -0.1, 0.1, 0.3, 0.2, -0.3]))))
    lo = dqjax.smooth(noisy, Loess(19))
    ir = dqjax.smooth(noisy, filters.IRLS(19))
    a_lo, d_lo = (float(x[20]) for x in jdq.distance(lo, truth))
    a_ir, d_ir = (float(x[20]) for x in jdq.distance(ir, truth))
    a_in, d_in = (float(x[20]) for x in jdq.distance(noisy, truth))
    assert a_lo < 0.05 * a_in and d_lo < 0.05 * d_in, (a_lo, d_lo, a_in, d_in)
    assert a_ir > 5 * a_lo or d_ir > 5 * d_lo, (a_ir, d_ir, a_lo, d_lo)


@pytest.mark.slow
def test_dropping_samples_changes_little_and_gaps_do_not_bleed():
    rng = np.random.default_rng(3)
    N = 200
    t = np.arange(N) * 0.05
    truth = curved(rng, N, noise=0.0, speed=0.02)
    noisy = np.array(jdq.mul(truth, jdq.exp(0.005 * rng.normal(size=(N, 6)))))
    full = np.asarray(dqjax.smooth(noisy, Loess(11), timestamps=t))
    keep = np.sort(rng.choice(N, int(0.7 * N), replace=False))
    part = np.asarray(dqjax.smooth(noisy[keep], Loess(11), timestamps=t[keep]))
    ang, dist = jdq.distance(part, full[keep])
    a0, d0 = jdq.distance(noisy[keep], truth[keep])
    assert float(jnp.sqrt(jnp.mean(ang**2))) < 0.5 * float(jnp.sqrt(jnp.mean(a0**2)))
    assert float(jnp.sqrt(jnp.mean(dist**2))) < 0.5 * float(jnp.sqrt(jnp.mean(d0**2)))
    # a long gap: the two halves are different motions; nothing crosses the gap
    t2 = np.concatenate([t[:100], t[100:] + 100.0])
    jump = noisy.copy()
    jump[100:] = np.asarray(jdq.mul(jdq.exp(np.array([0.5, 0, 0, 3.0, 0, 0])), jump[100:]))
    for f in (Loess(11), filters.PCA(11), filters.IRLS(11)):  # the paper's filters too
        a = np.asarray(dqjax.smooth(jump, f, timestamps=t2))
        b = np.asarray(dqjax.smooth(jump[:100], f, timestamps=t2[:100]))
        np.testing.assert_allclose(a[:100], b, atol=1e-10)


def test_bandwidth_in_seconds_sets_the_window():
    rng = np.random.default_rng(4)
    Q = curved(rng, 60, noise=0.01)
    t = np.arange(60) * 0.1
    a = dqjax.smooth(Q, Loess(bandwidth=0.45), timestamps=t)  # 4 samples each side
    b = dqjax.smooth(Q, Loess(9), timestamps=t)  # default half-width: 5 steps
    c = dqjax.smooth(Q, Loess(9, max_window=9, bandwidth=0.45), timestamps=t)
    np.testing.assert_allclose(a, c, atol=1e-12)
    assert np.abs(np.asarray(a) - np.asarray(b)).max() > 1e-6
    # inside a trace the gathered window comes from max_window
    d = jax.jit(lambda q: dqjax.smooth(q, Loess(9, max_window=9, bandwidth=0.45), timestamps=t))
    np.testing.assert_allclose(d(Q), a, atol=1e-12)


def test_timestamps_are_checked():
    Q = curved(np.random.default_rng(5), 20)
    t = np.arange(20.0)
    t[7] = t[6] - 0.5
    with pytest.raises(ValueError, match=r"must not decrease; t\[7\] = 5.5 is before t\[6\]"):
        dqjax.smooth(Q, timestamps=t)
    with pytest.raises(ValueError, match="span no time"):
        dqjax.smooth(Q, timestamps=np.zeros(20))
    with pytest.raises(ValueError, match="timestamps must have shape"):
        dqjax.smooth(Q, timestamps=np.arange(19.0))
    with pytest.raises(ValueError, match="degree"):
        Loess(degree=3)
    with pytest.raises(ValueError, match="robust"):
        Loess(robust="cauchy")


@pytest.mark.parametrize("space", [pytest.param("dual", marks=pytest.mark.slow), "split"])
def test_gradients_finite_and_learnable(dtype, space):
    rng = np.random.default_rng(7)
    truth = curved(rng, 16, noise=0.0)[None].repeat(2, 0)
    noisy = np.stack([curved(rng, 16, noise=0.02) for _ in range(2)])
    const = np.tile(np.eye(8)[0], (2, 16, 1))
    t = np.cumsum(rng.uniform(0.5, 1.5, 16))
    loss = make_loss(timestamps=t)
    f = Loess(5, max_window=7, metric=np.eye(6) * 0.1, space=space, dtype=dtype)
    grad = jax.jit(jax.grad(loss))
    for Q in (noisy, const):
        g = grad(f, jnp.asarray(Q, dtype), jnp.asarray(truth, dtype))
        for leaf in jax.tree_util.tree_leaves(g):
            assert np.all(np.isfinite(leaf))
    g = grad(f, jnp.asarray(noisy, dtype), jnp.asarray(truth, dtype))
    assert float(jnp.abs(g.window.h)) > 0 and float(jnp.abs(g.log_robust).max()) > 0
    assert float(jnp.abs(jnp.tril(g.L)).max()) > 0  # metric


@pytest.mark.slow
def test_the_gradient_reaches_a_bandwidth_in_seconds(dtype):
    """A ``Loess(bandwidth=)`` (a window in seconds) has a finite, non-zero gradient with
    respect to its bandwidth (the timed poses of the test above)."""
    rng = np.random.default_rng(7)
    truth = curved(rng, 16, noise=0.0)[None].repeat(2, 0)
    noisy = np.stack([curved(rng, 16, noise=0.02) for _ in range(2)])
    grad = jax.jit(jax.grad(make_loss(timestamps=np.cumsum(rng.uniform(0.5, 1.5, 16)))))
    f = Loess(bandwidth=2.0, max_window=7, dtype=dtype)
    gb = grad(f, jnp.asarray(noisy, dtype), jnp.asarray(truth, dtype))
    assert np.isfinite(float(gb.window.bandwidth)) and float(jnp.abs(gb.window.bandwidth)) > 0


@pytest.mark.parametrize(
    "filt",
    [Loess(7), Loess(7, space="split", degree=2), filters.IRLS(7, iters=2), filters.Kalman()],
    ids=repr,
)
def test_equal_timestamps_are_simultaneous_samples(filt):
    """A repeated timestamp (two samples at one time, as in real files) is accepted: the
    output is finite, and a duplicated sample changes little."""
    Q = curved(np.random.default_rng(11), 40, noise=0.005)
    t = np.arange(40.0) * 0.05
    t2 = t.copy()
    t2[21] = t2[20]  # sample 21 now shares sample 20's time
    out = np.asarray(dqjax.smooth(Q, filt, timestamps=t2))
    assert np.all(np.isfinite(out))
    if isinstance(filt, filters.Kalman):
        return  # its smoother pass reaches back along the whole sequence
    ref = np.asarray(dqjax.smooth(Q, filt, timestamps=t))
    assert max(same_pose(a, b) for a, b in zip(out[:18], ref[:18], strict=True)) < 1e-6


def test_degree_2_with_two_points_is_their_line_in_both_dtypes(dtype):
    """A window whose kernel holds two points (a leave-one-out fit at a small bandwidth) has a
    rank-2 quadratic design: the fit falls back to the line through them. In float32 the
    normal equations' determinant of such a design is rounding noise above any fixed
    threshold (the previous cofactor solve returned values 50 off); the orthogonal basis
    does not lose the digits. Oracle: the two-point line, written plainly."""
    from dqjax.fits import loess

    rng = np.random.default_rng(3)
    W, n = 5, 400
    tau = np.sort(rng.uniform(-1, 1, (W, n)), axis=0)
    w = np.zeros((W, n))
    pick = np.stack([rng.choice(W, 2, replace=False) for _ in range(n)], axis=1)
    w[pick, np.arange(n)] = rng.uniform(0.1, 1, (2, n))
    Z = rng.normal(size=(W, 3, n)) * 0.1
    ref = np.zeros((3, n))
    for j in range(n):
        k0, k1 = np.flatnonzero(w[:, j])
        t0, t1 = tau[k0, j], tau[k1, j]
        ref[:, j] = Z[k0, :, j] + (Z[k1, :, j] - Z[k0, :, j]) * (0 - t0) / (t1 - t0)
    # the line's value at 0 amplifies rounding by up to |tau| / |t1 - t0|
    gain = 1 + np.abs(tau).max(0) / np.abs(np.diff(tau[np.sort(pick, 0), np.arange(n)], axis=0))[0]
    out = loess.fit_loess(*(jnp.asarray(x, dtype) for x in (Z, tau, w)), degree=2, iters=0)
    err = np.abs(np.asarray(out, np.float64) - ref).max(0) / gain
    assert err.max() < tol(dtype, 0.2), err.max()


def test_float32_fits_do_not_depend_on_the_batch():
    """Auto's leave-one-out call fits nine bandwidths as one batch; each row equals the same
    fit run alone, to float32 rounding. (Windows that their polynomial fits exactly, which
    leave-one-out fits at small bandwidths are, have residuals of rounding size: taken as
    the robust scale they made the result a function of the summation order, 0.05 off.)"""
    Q = np.asarray(curved(np.random.default_rng(2), 300, noise=0.01), np.float32)
    t = np.cumsum(np.random.default_rng(4).uniform(0.8, 1.2, 300)).astype(np.float32)
    f = Loess(3, degree=2, space="split", bandwidth=1.3, max_window=15)
    tk = np.stack([t * s for s in (1.0, 0.6, 0.3)])
    Qk = np.broadcast_to(Q, (3,) + Q.shape)
    batch = np.asarray(f.run(jnp.asarray(Qk), tk, Call(), centre=0.0))
    for k in range(3):
        one = np.asarray(f.run(jnp.asarray(Qk[k : k + 1]), tk[k : k + 1], Call(), centre=0.0))[0]
        assert np.abs(batch[k] - one).max() < 2e-6 * max(1, np.abs(one).max()), k


def test_masked_median_is_numpys_median_of_the_valid_entries(dtype):
    """The rank-counting median against numpy's, column by column: ties (values drawn from a
    few levels), negative values and zeros of both signs, odd and even counts, a column with
    one valid entry and one with none (0). Its derivative is that of the middle entries:
    half of each for an even count."""
    from dqjax.fits import loess

    rng = np.random.default_rng(5)
    W, n = 11, 300
    x = rng.choice([-2.0, -0.5, -0.0, 0.0, 0.25, 1.0, 3.0], size=(W, n)) * rng.choice(
        [1.0, 1.0, 1.7], size=(W, n)
    )
    valid = rng.uniform(size=(W, n)) < 0.7
    valid[:, 0] = False
    valid[:, 1] = np.arange(W) == 4
    out = np.asarray(jax.jit(loess.masked_median)(jnp.asarray(x, dtype), jnp.asarray(valid)))
    ref = [np.median(x[valid[:, j], j]) if valid[:, j].any() else 0.0 for j in range(n)]
    np.testing.assert_allclose(out, ref, rtol=0, atol=tol(dtype, 1e-3))
    # derivative: d/dx of the median is 1/2 at each middle entry (1 at an odd count's)
    xs = jnp.asarray(rng.permutation(W * n).reshape(W, n), dtype)  # no ties
    g = np.asarray(jax.jit(jax.grad(lambda v: loess.masked_median(v, valid).sum()))(xs))
    for j in range(2, n):
        vals = np.asarray(xs)[valid[:, j], j]
        mids = np.sort(vals)[[(len(vals) - 1) // 2, len(vals) // 2]]
        want = np.where(valid[:, j], 0.5 * sum(np.asarray(xs)[:, j] == m for m in mids), 0)
        np.testing.assert_allclose(g[:, j], want, atol=0)


def test_float32_keeps_the_time_steps_of_samples_far_from_the_first(monkeypatch):
    """Timestamps are offsets from a sequence's first sample; 20,000 s on (an hour-long
    recording's later samples, here after a gap) a float32 offset resolves only 2e-3 s, a
    third of a 200 Hz step. The eager blocks take their times from their own first centre
    in float64, so that a block of samples far from the first keeps its steps: the float32
    result equals the float64 one to float32 rounding (2.8e-6, with the gap or without;
    with float32 offsets 0.097). CHUNK = 128 puts the gap at a block boundary, as a block
    of a long recording spans 41 s, not the recording."""
    from dqjax.engine import blocks

    monkeypatch.setattr(blocks, "CHUNK", 128)
    n = 400
    Q = curved(np.random.default_rng(9), n, noise=0.01)
    t = np.arange(n) / 200.0
    t[128:] += 20_000.0
    # no robust steps: their discrete decisions differ between the dtypes on noisy data
    f = filters.Loess(3, bandwidth=0.03, max_window=15, iters=0)
    ref = np.asarray(dqjax.smooth(Q, f, timestamps=t))
    out = np.asarray(dqjax.smooth(Q.astype(np.float32), f, timestamps=t))
    err = max(same_pose(a, b) for a, b in zip(out, ref, strict=True))
    assert err < 3e-5, err


@pytest.mark.parametrize("degree", [0, 1, 2])
def test_the_fits_derivative_is_that_of_the_normal_equations(dtype, degree):
    """The weighted least-squares fit's hand-written derivative (a tangent in its own
    basis) against JAX's derivative of the plain normal equations, ``b = (X^T W X)^-1 X^T W
    z`` solved per window by ``jnp.linalg.solve`` on the monomials: forward (a JVP in all of
    ``Z``, ``tau``, ``w``), reverse (the gradient of a loss of both outputs, the fit's value
    at 0 and at every neighbour) and, at degree 2, a second derivative in ``tau``. Every
    window holds more points than coefficients (the normal equations are not singular)."""
    from dqjax.fits import loess

    rng = np.random.default_rng(11)
    W, d, n = 9, 3, 40
    Z = jnp.asarray(rng.normal(size=(W, d, n)) * 0.1, dtype)
    tau = jnp.asarray((np.arange(W) - 4)[:, None] / 5 + rng.normal(size=(W, n)) * 0.05, dtype)
    w = jnp.asarray(np.asarray(loess.tricube(tau * 0.8)) * rng.uniform(0.5, 1.5, (W, n)), dtype)
    G, H = (jnp.asarray(rng.normal(size=s), dtype) for s in ((d, n), (W, d, n)))

    def plain(Z, tau, w):
        X = jnp.stack([tau**p for p in range(degree + 1)], axis=-1)  # (W, n, p)
        A = jnp.einsum("knp,kn,knq->npq", X, w, X)
        rhs = jnp.einsum("knp,kn,kdn->ndp", X, w, Z)
        b = jnp.linalg.solve(A[:, None], rhs[..., None])[..., 0]  # (n, d, p)
        return jnp.moveaxis(b[..., 0], 0, 1), jnp.einsum("knp,ndp->kdn", X, b)

    ours = lambda Z, tau, w: loess._wls(Z, tau, w, degree)
    scale = lambda x: tol(dtype, 1e3) * max(1.0, float(np.abs(x).max()))
    dirs = (H, jnp.asarray(rng.normal(size=(W, n)), dtype) * 0.1, H[:, 0] * 0.3)
    jvp = jax.jit(lambda fn, *a: jax.jvp(fn, a[:3], a[3:]), static_argnums=0)
    for a, b in zip(jvp(ours, Z, tau, w, *dirs), jvp(plain, Z, tau, w, *dirs), strict=True):
        for x, y in zip(a, b, strict=True):
            np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=scale(y))
    loss = lambda fn: lambda *a: jnp.sum(fn(*a)[0] * G) + jnp.sum(fn(*a)[1] * H)
    ga = jax.jit(jax.grad(loss(ours), argnums=(0, 1, 2)))(Z, tau, w)
    gb = jax.jit(jax.grad(loss(plain), argnums=(0, 1, 2)))(Z, tau, w)
    for x, y in zip(ga, gb, strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), atol=scale(y))
    if degree < 2:
        return
    G, H = G[:, :3], H[..., :3]  # the second derivative on three windows
    of_tau = lambda fn: lambda t: loss(fn)(Z[..., :3], t, w[:, :3])
    h, ho = (jax.jit(jax.hessian(of_tau(fn)))(tau[:, :3]) for fn in (ours, plain))
    np.testing.assert_allclose(np.asarray(h), np.asarray(ho), atol=scale(ho) * 10)


def _rank_loops(jaxpr: Any, shape: tuple[int, ...]) -> int:
    """The loops (``scan``/``while``) in ``jaxpr`` and every jaxpr inside it that return an
    integer array of ``shape``: the median's rank counts."""
    count = 0
    for eqn in jaxpr.eqns:
        if eqn.primitive.name in ("scan", "while"):
            outs = [v.aval for v in eqn.outvars]
            count += any(a.shape == shape and a.dtype == jnp.int32 for a in outs)
        for p in eqn.params.values():
            for sub in p if isinstance(p, tuple) else (p,):
                inner = getattr(sub, "jaxpr", sub)  # a closed jaxpr's own
                if hasattr(inner, "eqns"):
                    count += _rank_loops(inner, shape)
    return count


def test_a_gradient_ranks_each_robust_steps_residuals_once():
    """Each robust step is checkpointed, and keeps its median's pick and its window sums:
    the backward pass recomputes the step's elementwise terms, not its loops. The rank
    count (``W^2`` compares a window) appears in the gradient's program once, in the forward
    pass (without the kept names, the recompute counted the ranks again: a tuning step
    half as slow again)."""
    from dqjax.fits import loess

    rng = np.random.default_rng(2)
    W, d, n = 9, 3, 20
    Z = jnp.asarray(rng.normal(size=(W, d, n)) * 0.1, jnp.float32)
    off = jnp.asarray(np.tile((np.arange(W) - 4)[:, None] / 5, (1, n)), jnp.float32)

    def loss(h: jax.Array) -> jax.Array:
        tau = off * h
        return jnp.sum(loess.fit_loess(Z, tau, loess.tricube(tau), 1, 3) ** 2)

    forward = jax.make_jaxpr(loss)(jnp.float32(1.0)).jaxpr
    grad = jax.make_jaxpr(jax.grad(loss))(jnp.float32(1.0)).jaxpr
    assert _rank_loops(forward, (W, n)) == 1
    assert _rank_loops(grad, (W, n)) == 1
