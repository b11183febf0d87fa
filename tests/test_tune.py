from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import dqjax
from dqjax import SmootherParams
from dqjax import dualquat as dq
from dqjax.tune import fit, make_loss
from tests.trajectories import curved, geodesic, truth_and_noisy


def _problem(seed=0, B=2, N=40, noise=0.02, speed=0.03):
    rng = np.random.default_rng(seed)
    pairs = [truth_and_noisy(rng, N, noise=noise, speed=speed) for _ in range(B)]
    truth = np.stack([p[0] for p in pairs])
    noisy = np.stack([p[1] for p in pairs])
    return noisy, truth


def test_params_is_a_pytree_with_static_aux():
    p = SmootherParams.create(7, max_window=11)
    leaves, tree = jax.tree_util.tree_flatten(p)
    assert len(leaves) == 6  # L, h, log_scale, log_noise, log_robust, placement
    q = jax.tree_util.tree_unflatten(tree, leaves)
    assert q.max_half == 5 and q.relative
    opt = optax.adam(0.1)
    st = opt.init(p)
    up, _ = opt.update(jax.tree_util.tree_map(jnp.ones_like, p), st, p)
    assert isinstance(optax.apply_updates(p, up), SmootherParams)
    assert p.window == 7


@pytest.mark.parametrize("method", ["pca", "wpca", "irls"])
@pytest.mark.parametrize("space", ["dual", "split"])
def test_default_params_with_sharp_mask_equal_the_hard_window(method, space):
    noisy, _ = _problem(1, B=1)
    p = SmootherParams.create(7, max_window=11, tau=1e-3)
    a = dqjax.smooth(noisy, method=method, space=space, params=p, iters=3)
    b = dqjax.smooth(noisy, method=method, space=space, window=7, iters=3)
    np.testing.assert_allclose(a, b, atol=1e-9)
    # an explicit absolute metric, too
    D = np.diag([2.0, 1, 3, 0.5, 1, 2])
    p = SmootherParams.create(7, max_window=9, tau=1e-3, metric=D)
    a = dqjax.smooth(noisy, method=method, space=space, params=p, iters=3)
    b = dqjax.smooth(noisy, method=method, space=space, window=7, metric=D, iters=3)
    np.testing.assert_allclose(a, b, atol=1e-9)


def _directional_fd(f, x, u, eps=1e-6):
    x = np.asarray(x, np.float64)
    return (f(x + eps * u) - f(x - eps * u)) / (2 * eps)


@pytest.mark.parametrize(
    "method,space", [("wpca", "dual"), ("irls", "dual"), ("irls", "split"), ("kalman", "dual")]
)
def test_loss_gradients_match_finite_differences(method, space):
    # well-separated principal directions: the power iteration has converged there, so the
    # forward value is the exact top eigenvector whose derivative the custom JVP gives
    noisy, truth = _problem(2, B=2, N=24, noise=0.01, speed=0.06)
    p = SmootherParams.create(5, max_window=7, tau=0.3)
    A = np.random.default_rng(0).normal(size=(6, 6)) * 0.2
    p = SmootherParams(
        L=jnp.eye(6) + jnp.tril(A), h=p.h + 0.3, log_scale=jnp.asarray(0.2),
        log_noise=p.log_noise + 0.1, log_robust=p.log_robust, placement=jnp.asarray(0.4),
        max_half=p.max_half,
        tau=p.tau, relative=True,
    )  # fmt: skip
    loss = jax.jit(make_loss(method, space, iters=1))
    g = jax.grad(loss)(p, noisy, truth)

    def with_leaf(name):
        def f(x):
            q = SmootherParams(**{**p.__dict__, name: jnp.asarray(x)})
            return float(loss(q, noisy, truth))

        return f

    names = {"kalman": ["log_noise"]}.get(method, ["L", "h", "log_scale", "placement"])
    if space == "split" and method != "kalman":
        names = ["L", "h", "placement"]  # the scale couples the dual coordinates only
        assert np.all(np.asarray(g.log_scale) == 0)
    rng = np.random.default_rng(1)
    for name in names:
        x = np.asarray(getattr(p, name))
        for _ in range(2):  # random directions (lower triangle for L)
            u = rng.normal(size=x.shape)
            if name == "L":
                u = np.tril(u)
            fd = _directional_fd(with_leaf(name), x, u)
            got = float(np.sum(np.asarray(getattr(g, name)) * u))
            np.testing.assert_allclose(got, fd, rtol=1e-5, atol=1e-10, err_msg=name)
            assert abs(fd) > 1e-8, name  # the parameter does move the loss


@pytest.mark.parametrize(
    "method,space",
    [("pca", "dual"), ("wpca", "split"), ("irls", "dual"), ("irls", "split"), ("kalman", "dual")],
)
def test_fit_decreases_the_loss_and_reproduces_it(method, space):
    noisy, truth = _problem(3, B=2, N=40)
    init = SmootherParams.create(5, max_window=11)
    res = fit(noisy, truth, method=method, space=space, init=init, steps=6, progress=False,
              optimizer=optax.adam(0.05), iters=2)  # fmt: skip
    assert res.history.shape == (7,)
    assert res.seconds.shape == (6,) and np.all(res.seconds > 0)
    assert np.all(np.isfinite(res.history))
    assert res.history[-1] < res.history[0]
    out = dqjax.smooth(noisy, method=method, space=space, params=res.params, iters=2)
    ang, dist = dq.distance(out, truth)
    reported = float(jnp.mean(ang**2) + jnp.mean(dist**2))
    np.testing.assert_allclose(reported, res.history[-1], rtol=1e-10)
    # D stays positive semi-definite
    assert np.linalg.eigvalsh(np.asarray(res.params.metric)).min() >= -1e-12
    assert 3 <= res.window <= 11 and res.window % 2 == 1


def test_wider_window_is_learned_on_a_noisy_geodesic():
    """A geodesic plus white noise: every window is on the true line, so wider is better."""
    rng = np.random.default_rng(4)
    truth = np.stack([geodesic(80, s) for s in rng.normal(size=(3, 6)) * 0.02])
    noisy = np.asarray(dq.mul(truth, dq.exp(0.02 * rng.normal(size=truth.shape[:-1] + (6,)))))
    loss = make_loss("pca", "dual")
    l5 = float(loss(SmootherParams.create(5, max_window=21, tau=1e-3), noisy, truth))
    l15 = float(loss(SmootherParams.create(15, max_window=21, tau=1e-3), noisy, truth))
    assert l15 < 0.7 * l5
    init = SmootherParams.create(3, max_window=21)
    res = fit(noisy, truth, method="pca", init=init, steps=40, progress=False,
              optimizer=optax.adam(0.2))  # fmt: skip
    assert float(res.params.h) > float(init.h) + 2, float(res.params.h)
    assert res.window >= 7


def test_gradients_finite_for_degenerate_windows(dtype):
    const = np.tile(np.asarray(dq.exp(np.array([0.3, 0, 0.1, 1.0, 2.0, 0]))), (2, 20, 1))
    ident = np.tile(np.eye(8)[0], (2, 20, 1))
    truth = curved(np.random.default_rng(5), 20, noise=0.0)[None].repeat(2, 0)
    for method, space in [("irls", "dual"), ("pca", "split"), ("wpca", "dual"), ("kalman", "dual")]:
        grad = jax.jit(jax.grad(make_loss(method, space, iters=2)))
        p = SmootherParams.create(3, max_window=7, dtype=dtype)
        for Q in (const, ident):  # one compilation serves both
            g = grad(p, jnp.asarray(Q, dtype), jnp.asarray(truth, dtype))
            for leaf in jax.tree_util.tree_leaves(g):
                assert np.all(np.isfinite(leaf)), (method, space)


def test_fit_checks_its_input():
    noisy, truth = _problem(6, B=1, N=20)
    with pytest.raises(ValueError, match="differ in shape"):
        fit(noisy, truth[:, :10], progress=False)
    with pytest.raises(ValueError, match="maximum window"):
        fit(noisy, truth, init=SmootherParams.create(5, max_window=41), steps=1, progress=False)
    bad = noisy.copy()
    bad[0, 3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fit(bad, truth, steps=1, progress=False)


def test_huber_loss_and_minibatches_run():
    noisy, truth = _problem(7, B=3, N=30)
    res = fit(noisy, truth, method="wpca", init=SmootherParams.create(5, max_window=9),
              steps=4, loss="huber", batch_size=2, key=jax.random.PRNGKey(1),
              progress=False)  # fmt: skip
    assert np.all(np.isfinite(res.history)) and res.history[-1] < res.history[0]
