from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import dualquat as dq
from tests.oracles import pose_mats, same_pose, slow_kalman, slow_smooth
from tests.trajectories import curved, geodesic, truth_and_noisy

PAPER = ["pca", "wpca", "irls"]
SPACES = ["dual", "split"]


def mats(Q):
    return pose_mats(np.asarray(Q, np.float64))


@pytest.mark.parametrize("method", PAPER)
@pytest.mark.parametrize("space", SPACES)
@pytest.mark.parametrize("causal", [False, True], ids=["centred", "causal"])
def test_matches_slow_per_window_loop(method, space, causal):
    """float64, <= 1e-8, including the truncated windows at both ends."""
    rng = np.random.default_rng(0)
    Q = curved(rng, 24, noise=0.004)
    kw = dict(method=method, space=space, window=7, causal=causal, iters=4)
    out = dqjax.smooth(jnp.asarray(Q), **kw)
    ref = slow_smooth(Q, **kw)
    np.testing.assert_allclose(mats(out), ref, atol=1e-8)


@pytest.mark.parametrize("space", SPACES)
def test_matches_slow_loop_with_metric_scale_and_default_iters(space):
    rng = np.random.default_rng(1)
    Q = curved(rng, 25, noise=0.004)
    A = rng.normal(size=(6, 6))
    D = A @ A.T / 6 + np.eye(6)
    for method in ("wpca", "irls"):
        kw = dict(method=method, space=space, window=9, metric=D, scale=0.7)
        out = dqjax.smooth(jnp.asarray(Q), **kw)
        np.testing.assert_allclose(mats(out), slow_smooth(Q, **kw), atol=1e-8)


@pytest.mark.parametrize("method", PAPER)
def test_geodesic_is_a_fixed_point_of_every_dual_method(dtype, method):
    step = np.array([0.03, -0.02, 0.05, 0.1, 0.02, -0.04])
    start = np.asarray(dq.exp(np.array([0.3, 1.0, -0.2, 2.0, -1.0, 0.5])))
    Q = geodesic(30, step, start).astype(dtype)
    out = np.asarray(dqjax.smooth(Q, method=method, window=9))
    tol = 2e-5 if dtype == np.float32 else 1e-10
    for a, b in zip(out, Q, strict=True):
        assert same_pose(a, b) <= tol


@pytest.mark.parametrize("method", PAPER)
@pytest.mark.parametrize("space", SPACES)
def test_left_invariance(dtype, method, space):
    rng = np.random.default_rng(2)
    Q = curved(rng, 30, noise=0.01)
    G = np.asarray(dq.exp(np.array([0.9, -0.4, 0.3, 5.0, -3.0, 2.0])))
    GQ = np.asarray(dq.mul(G, Q))
    a = np.asarray(dqjax.smooth(GQ.astype(dtype), method=method, space=space, window=7))
    b = np.asarray(
        dq.mul(G.astype(dtype), dqjax.smooth(Q.astype(dtype), method=method, space=space, window=7))
    )
    tol = 2e-4 if dtype == np.float32 else 1e-9
    for x, y in zip(a, b, strict=True):
        assert same_pose(x, y) <= tol


@pytest.mark.parametrize("method", PAPER + ["kalman"])
@pytest.mark.parametrize("space", SPACES)
def test_sign_flips_do_not_change_the_result(dtype, method, space):
    rng = np.random.default_rng(3)
    Q = curved(rng, 30, noise=0.01).astype(dtype)
    flips = rng.choice([-1.0, 1.0], size=(30, 1)).astype(dtype)
    a = np.asarray(dqjax.smooth(Q, method=method, space=space, window=7))
    b = np.asarray(dqjax.smooth(Q * flips, method=method, space=space, window=7))
    tol = 1e-4 if dtype == np.float32 else 1e-9
    for x, y in zip(a, b, strict=True):
        assert same_pose(x, y) <= tol


def test_batched_equals_loop_and_traced_equals_streamed(monkeypatch):
    rng = np.random.default_rng(4)
    Qs = np.stack([curved(rng, 40, noise=0.01) for _ in range(6)]).reshape(2, 3, 40, 8)
    smooth_module = __import__("dqjax.smooth", fromlist=["CHUNK"])
    for method, space in [("irls", "dual"), ("wpca", "split"), ("kalman", "dual")]:
        kw = dict(method=method, space=space, window=7, iters=2)
        batched = np.asarray(dqjax.smooth(Qs, **kw))
        loop = np.stack([np.asarray(dqjax.smooth(q, **kw)) for q in Qs.reshape(6, 40, 8)])
        np.testing.assert_allclose(batched.reshape(6, 40, 8), loop, atol=1e-10)
        traced = np.asarray(jax.jit(functools.partial(dqjax.smooth, **kw))(Qs))
        np.testing.assert_allclose(traced, batched, atol=1e-10)
        vm = np.asarray(jax.vmap(functools.partial(dqjax.smooth, **kw))(Qs.reshape(6, 40, 8)))
        np.testing.assert_allclose(vm, loop, atol=1e-10)
    # streaming in small blocks (long sequences and many short ones) gives the same result
    for chunk in (16, 128):
        monkeypatch.setattr(smooth_module, "CHUNK", chunk)
        for method, space in [("irls", "dual"), ("pca", "split")]:
            kw = dict(method=method, space=space, window=7, iters=2)
            streamed = np.asarray(dqjax.smooth(Qs, **kw))
            traced = np.asarray(jax.jit(functools.partial(dqjax.smooth, **kw))(Qs))
            np.testing.assert_allclose(streamed, traced, atol=1e-10)


def _fd(f, x, eps=1e-6):
    g = np.zeros_like(x)
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = eps
        g.flat[i] = (f(x + e) - f(x - e)) / (2 * eps)
    return g


def _loss(out, truth):
    ang, dist = dq.distance(out, truth)
    return jnp.mean(ang**2) + jnp.mean(dist**2)


TRAJ = {
    "constant": lambda rng: np.tile(np.asarray(dq.exp(np.array([0.2, 0.1, 0, 1, 2, 3]))), (12, 1)),
    "geodesic": lambda rng: geodesic(12, np.array([0.02, 0.01, -0.03, 0.1, 0.0, 0.05])),
    "noisy": lambda rng: curved(rng, 12, noise=0.02),
    "identity": lambda rng: np.tile(np.eye(8)[0], (12, 1)),
}


@pytest.mark.parametrize("traj", list(TRAJ))
@pytest.mark.parametrize("method", PAPER)
@pytest.mark.parametrize("space", SPACES)
def test_gradients_finite(dtype, traj, method, space):
    rng = np.random.default_rng(5)
    Q = jnp.asarray(TRAJ[traj](rng), dtype)
    truth = jnp.asarray(curved(rng, 12, noise=0.0), dtype)
    D0 = jnp.eye(6, dtype=dtype) * 2.0

    def f(Q, D, scale):
        out = dqjax.smooth(Q, method=method, space=space, window=5, metric=D, scale=scale, iters=3)
        return _loss(out, truth)

    gQ, gD, gs = jax.grad(f, argnums=(0, 1, 2))(Q, D0, jnp.asarray(1.0, dtype))
    assert np.all(np.isfinite(gQ)) and np.all(np.isfinite(gD)) and np.isfinite(gs)
    # the default metric too
    g = jax.grad(
        lambda Q: _loss(dqjax.smooth(Q, method=method, space=space, window=5, iters=3), truth)
    )(Q)
    assert np.all(np.isfinite(g))


@pytest.mark.parametrize("method", PAPER)
@pytest.mark.parametrize("space", SPACES)
def test_gradients_match_finite_differences(method, space):
    rng = np.random.default_rng(6)
    truth, Q = truth_and_noisy(rng, 14, noise=0.02)
    A = rng.normal(size=(6, 6)) * 0.3
    D = A @ A.T + np.eye(6)

    def loss(delta, L, scale):
        Qp = dq.mul(jnp.asarray(Q), dq.exp(delta))
        out = dqjax.smooth(
            Qp, method=method, space=space, window=5, metric=L @ L.T, scale=scale, iters=3
        )
        return _loss(out, jnp.asarray(truth))

    L = np.linalg.cholesky(D)
    delta = np.zeros((14, 6))
    loss = jax.jit(loss)
    gd, gL, gs = jax.jit(jax.grad(loss, argnums=(0, 1, 2)))(delta, L, 0.8)
    np.testing.assert_allclose(
        gd, _fd(lambda d: float(loss(d, L, 0.8)), delta), atol=1e-6, rtol=1e-4
    )
    np.testing.assert_allclose(
        gL, _fd(lambda l: float(loss(delta, l, 0.8)), L), atol=1e-6, rtol=1e-4
    )
    fs = (float(loss(delta, L, 0.8 + 1e-6)) - float(loss(delta, L, 0.8 - 1e-6))) / 2e-6
    np.testing.assert_allclose(gs, fs, atol=1e-6, rtol=1e-4)


def test_kalman_reduces_error_and_rts_reduces_it_further(dtype):
    rng = np.random.default_rng(7)
    N = 300
    step = np.array([0.01, 0.005, -0.008, 0.02, 0.01, 0.0])
    truth = geodesic(N, step)  # constant velocity
    noisy = np.asarray(dq.mul(truth, dq.exp(0.03 * rng.normal(size=(N, 6)))))

    def err(Q):
        ang, dist = dq.distance(jnp.asarray(Q, np.float64), truth)
        return float(jnp.sqrt(jnp.mean(ang**2))), float(jnp.sqrt(jnp.mean(dist**2)))

    e0 = err(noisy)
    ekf = err(dqjax.smooth(noisy.astype(dtype), method="kalman"))
    erts = err(dqjax.smooth(noisy.astype(dtype), method="kalman", rts=True))
    assert ekf[0] < 0.8 * e0[0] and ekf[1] < 0.8 * e0[1], (e0, ekf)
    assert erts[0] < 0.8 * ekf[0] and erts[1] < 0.8 * ekf[1], (ekf, erts)
    g = jax.grad(
        lambda Q: _loss(dqjax.smooth(Q, method="kalman", rts=True), jnp.asarray(truth, dtype))
    )(jnp.asarray(noisy, dtype))
    assert np.all(np.isfinite(g))


@pytest.mark.parametrize("rts", [False, True], ids=["filter", "rts"])
def test_kalman_matches_a_plain_per_step_loop(rts):
    """float64, <= 1e-9, with irregular steps (timestamps) and non-default noise."""
    rng = np.random.default_rng(11)
    Q = curved(rng, 40, noise=0.02, speed=0.08)
    t = np.cumsum(rng.uniform(0.5, 1.5, 40))
    noise = dqjax.kalman.KalmanNoise(0.3, 1.5, 0.1, 0.7)
    out = dqjax.smooth(jnp.asarray(Q), method="kalman", rts=rts, noise=noise, timestamps=t)
    d = np.diff(t) / np.median(np.diff(t))
    ref = slow_kalman(Q, tuple(noise), np.concatenate([[1.0], d]), rts=rts)
    np.testing.assert_allclose(mats(out), ref, atol=1e-9)
    out = dqjax.smooth(jnp.asarray(Q), method="kalman", rts=rts)
    np.testing.assert_allclose(mats(out), slow_kalman(Q, rts=rts), atol=1e-9)


def test_kalman_causal_output_does_not_depend_on_the_future():
    rng = np.random.default_rng(8)
    Q = curved(rng, 40, noise=0.01)
    Q2 = Q.copy()
    Q2[30:] = np.asarray(dq.mul(Q2[30:], dq.exp(np.full(6, 0.3))))
    a = np.asarray(dqjax.smooth(Q, method="kalman"))
    b = np.asarray(dqjax.smooth(Q2, method="kalman"))
    np.testing.assert_allclose(a[:30], b[:30], atol=1e-12)
    for method in PAPER:
        a = np.asarray(dqjax.smooth(Q, method=method, window=7, causal=True))
        b = np.asarray(dqjax.smooth(Q2, method=method, window=7, causal=True))
        np.testing.assert_allclose(a[:30], b[:30], atol=1e-12)


def test_smoothing_reduces_error_on_noisy_motion(dtype):
    rng = np.random.default_rng(9)
    truth, noisy = truth_and_noisy(rng, 200, noise=0.02, speed=0.02)
    ang0, d0 = dq.distance(noisy, truth)
    for method in PAPER:
        for space in SPACES:
            out = dqjax.smooth(noisy.astype(dtype), method=method, space=space, window=9)
            ang, d = dq.distance(jnp.asarray(out, np.float64), truth)
            assert float(jnp.mean(ang**2)) < 0.7 * float(jnp.mean(ang0**2)), (method, space)
            assert float(jnp.mean(d**2)) < 0.7 * float(jnp.mean(d0**2)), (method, space)


def test_float32_in_float32_out():
    Q = curved(np.random.default_rng(10), 20).astype(np.float32)
    for method in PAPER + ["kalman"]:
        assert dqjax.smooth(Q, method=method, window=5).dtype == np.float32


class TestBadInput:
    Q = curved(np.random.default_rng(11), 20)

    def test_shape(self):
        with pytest.raises(ValueError, match=r"\(\.\.\., 8\)"):
            dqjax.smooth(np.zeros((20, 7)))
        with pytest.raises(ValueError, match="N = 1"):
            dqjax.smooth(self.Q[:1], window=3)

    @pytest.mark.parametrize("window", [4, 1, 2, 21, 3.0])
    def test_window(self, window):
        with pytest.raises(ValueError, match="window"):
            dqjax.smooth(self.Q, window=window)

    def test_nan_names_index(self):
        Q = self.Q.copy()
        Q[7, 2] = np.nan
        with pytest.raises(ValueError, match=r"NaN or Inf at pose index \(7,\)"):
            dqjax.smooth(Q)
        Qb = np.stack([self.Q, Q])
        with pytest.raises(ValueError, match=r"\(1, 7\)"):
            dqjax.smooth(Qb)

    def test_non_unit_names_index_and_normalize_projects(self):
        Q = self.Q.copy()
        Q[5] *= 1.1
        with pytest.raises(ValueError, match=r"not a unit dual quaternion at pose index \(5,\)"):
            dqjax.smooth(Q)
        out = dqjax.smooth(Q, normalize=True, window=5)
        ref = dqjax.smooth(np.asarray(dq.normalize(Q)), window=5)
        np.testing.assert_allclose(out, ref, atol=1e-12)

    def test_options(self):
        with pytest.raises(ValueError, match="method"):
            dqjax.smooth(self.Q, method="median")
        with pytest.raises(ValueError, match="space"):
            dqjax.smooth(self.Q, space="se3")
        with pytest.raises(ValueError, match="positive semi-definite"):
            dqjax.smooth(self.Q, metric=-np.eye(6))
        with pytest.raises(ValueError, match=r"metric must have shape \(6, 6\)"):
            dqjax.smooth(self.Q, metric=np.eye(3))
        with pytest.raises(ValueError, match="scale"):
            dqjax.smooth(self.Q, scale=0.0)
        with pytest.raises(ValueError, match="rts"):
            dqjax.smooth(self.Q, rts=True)
        with pytest.raises(ValueError, match="causal"):
            dqjax.smooth(self.Q, method="kalman", rts=True, causal=True)

    def test_inside_jit_only_shapes_are_checked(self):
        Q = self.Q.copy()
        Q[3] = np.nan
        out = jax.jit(lambda q: dqjax.smooth(q, window=5))(Q)  # documented: no value checks
        assert out.shape == Q.shape
        with pytest.raises(ValueError, match=r"\(\.\.\., 8\)"):
            jax.jit(lambda q: dqjax.smooth(q))(np.zeros((20, 6)))

    def test_input_not_modified(self):
        Q = self.Q.copy()
        dqjax.smooth(Q, normalize=True, window=5)
        np.testing.assert_array_equal(Q, self.Q)
