"""The losses on trajectories with their own timestamps: samples matched by time, the RPE
and ATE terms against plain loops, and their gradients against finite differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dqjax import dualquat as dq
from dqjax import filters, metrics, tune
from tests.oracles import rpe_oracle
from tests.trajectories import timed_runs, truth_and_noisy


def test_match_pairs_nearest_samples_within_the_tolerance():
    rng = np.random.default_rng(0)
    t_ref = np.cumsum(rng.uniform(0.004, 0.006, 400))
    t_est = np.sort(rng.uniform(-0.1, 2.2, 60))
    t_est[5] = t_est[4]  # equal timestamps are fine
    ie, ir = tune.match(t_est, t_ref, 0.002)
    for k, te in enumerate(t_est):  # brute force
        j = int(np.argmin(np.abs(t_ref - te)))
        if abs(t_ref[j] - te) <= 0.002:
            assert k in ie and ir[list(ie).index(k)] == j
        else:
            assert k not in ie
    assert 0 < len(ie) < len(t_est)


def test_rpe_and_ate_terms_match_plain_loops(dtype):
    rng = np.random.default_rng(1)
    ref, est = truth_and_noisy(rng, 30, noise=0.02)
    pr = tune.runs.pairs(np.arange(30) * 0.1, 30, (1, 3), (1.0,))
    got = tune.losses.rpe_terms(jnp.asarray(est[None], dtype), jnp.asarray(ref[None], dtype), pr)
    tol = 1e-4 if dtype == np.float32 else 1e-10
    for name, (i, j) in pr.items():
        a2, t2 = rpe_oracle(est, ref, i, j)
        np.testing.assert_allclose(float(got[f"{name} rotation"]), a2, rtol=tol * 10, atol=tol**2)
        np.testing.assert_allclose(
            float(got[f"{name} translation"]), t2, rtol=tol * 10, atol=tol**2
        )
    # ATE is invariant to a rigid motion of the estimate (its own world frame)
    G = np.asarray(dq.exp(np.array([0.3, -0.2, 0.5, 1.0, -2.0, 0.5])))
    moved = np.asarray(dq.mul(G, est))
    a = float(tune.losses.ate_term(jnp.asarray(est[None], dtype), jnp.asarray(ref[None], dtype)))
    b = float(tune.losses.ate_term(jnp.asarray(moved[None], dtype), jnp.asarray(ref[None], dtype)))
    np.testing.assert_allclose(a, b, rtol=1e-3 if dtype == np.float32 else 1e-9)
    assert a == pytest.approx(metrics.ate(est, ref) ** 2, rel=1e-3 if dtype == np.float32 else 1e-9)


@pytest.mark.parametrize("kind", ["rpe", "ate"])
def test_real_data_loss_gradients_are_finite_and_match_finite_differences(dtype, kind):
    """Trajectories of their own lengths and timestamps, matched by time: the gradient of the
    loss with respect to every leaf is finite in both dtypes; in float64 it matches central
    differences."""
    est, gt = timed_runs(np.random.default_rng(2), (16, 13))
    runs = tune.runs.runs_from(est, gt, 0.002, (1,), (0.2,))
    f = filters.Loess(
        3,
        degree=(2, 1),
        space="split",
        bandwidth=(0.12, 0.2),
        max_window=7,
        blend=(0.6, 0.9),
        dtype=dtype,
    )
    raws = [tune.loop._raw_terms(r, kind, dtype) for r in runs]
    runs = [r._replace(Q=r.Q.astype(dtype)) for r in runs]

    def loss(f):
        return sum(tune.run_loss(f, r, kind, 1.0, raw=w) for r, w in zip(runs, raws, strict=True))

    g = jax.jit(jax.grad(loss))(f)
    loss = jax.jit(loss)
    for name in f.leaf_names:
        assert np.all(np.isfinite(np.asarray(getattr(g, name)))), name
    if dtype != np.float64:
        return
    rng = np.random.default_rng(3)
    for name in ("bandwidth", "blend", "log_robust"):
        x = np.asarray(getattr(f, name))
        u = rng.normal(size=x.shape)
        step = lambda s, x=x, u=u, name=name: float(loss(f.replace(**{name: x + s * u})))
        fd = (step(1e-6) - step(-1e-6)) / 2e-6
        np.testing.assert_allclose(
            float(np.sum(np.asarray(getattr(g, name)) * u)), fd, rtol=1e-5, atol=1e-9, err_msg=name
        )
        assert abs(fd) > 1e-8, name
