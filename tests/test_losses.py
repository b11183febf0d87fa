"""The losses on trajectories with their own timestamps: samples matched by time, the RPE
and ATE terms against plain loops, and their gradients against finite differences."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dqjax import filters, metrics, tune
from dqjax.filters import Loess, Seconds
from dqjax.tune import fit, losses
from tests.oracles import rpe_oracle
from tests.trajectories import exp, mul, timed_runs, truth_and_noisy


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
    rpe_terms = jax.jit(tune.losses.rpe_terms)  # one program, not one an op
    got = rpe_terms(jnp.asarray(est[None], dtype), jnp.asarray(ref[None], dtype), pr)
    tol = 1e-4 if dtype == np.float32 else 1e-10
    for name, (i, j) in pr.items():
        a2, t2 = rpe_oracle(est, ref, i, j)
        np.testing.assert_allclose(float(got[f"{name} rotation"]), a2, rtol=tol * 10, atol=tol**2)
        np.testing.assert_allclose(
            float(got[f"{name} translation"]), t2, rtol=tol * 10, atol=tol**2
        )
    # ATE is invariant to a rigid motion of the estimate (its own world frame)
    G = exp(np.array([0.3, -0.2, 0.5, 1.0, -2.0, 0.5]))
    moved = mul(G, est)
    ate_term = jax.jit(tune.losses.ate_term)
    a = float(ate_term(jnp.asarray(est[None], dtype), jnp.asarray(ref[None], dtype)))
    b = float(ate_term(jnp.asarray(moved[None], dtype), jnp.asarray(ref[None], dtype)))
    np.testing.assert_allclose(a, b, rtol=1e-3 if dtype == np.float32 else 1e-9)
    assert a == pytest.approx(metrics.ate(est, ref) ** 2, rel=1e-3 if dtype == np.float32 else 1e-9)


@pytest.mark.slow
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
    for x in jax.tree_util.tree_leaves(g):
        assert np.all(np.isfinite(np.asarray(x)))
    if dtype != np.float64:
        return
    rng = np.random.default_rng(3)
    win = lambda f: f.window
    for name, of in (("bandwidth", win), ("blend", lambda f: f), ("log_robust", lambda f: f)):
        x = np.asarray(getattr(of(f), name))
        u = rng.normal(size=x.shape)

        def moved(s, x=x, u=u, name=name, of=of):
            if of is win:
                return f.replace(window=f.window.replace(**{name: x + s * u}))
            return f.replace(**{name: x + s * u})

        step = lambda s, moved=moved: float(loss(moved(s)))
        fd = (step(1e-6) - step(-1e-6)) / 2e-6
        np.testing.assert_allclose(
            float(np.sum(np.asarray(getattr(of(g), name)) * u)),
            fd,
            rtol=1e-5,
            atol=1e-9,
            err_msg=name,
        )
        assert abs(fd) > 1e-8, name


@pytest.mark.slow
def test_loss_objects_are_the_named_losses_with_their_options():
    """``loss=RPE(frames=(1, 3))`` is ``loss="rpe", rpe_frames=(1, 3)`` step for step, and
    the options matter."""
    est, gt = timed_runs(np.random.default_rng(2), lengths=(30, 26))
    start = Loess(Seconds(0.2, max_window=9), space="split")
    kw = dict(steps=1, progress=False)
    by_object = fit(start, est, gt, loss=tune.RPE(frames=(1, 3), translation_weight=2.0), **kw)
    by_name = fit(start, est, gt, loss="rpe", rpe_frames=(1, 3), translation_weight=2.0, **kw)
    np.testing.assert_array_equal(by_object.history, by_name.history)
    plain = fit(start, est, gt, loss="rpe", **kw)
    assert not np.array_equal(plain.history, by_name.history)


def test_loss_names_are_short_for_the_objects():
    """The options of a name go into its object; beside an object they are an error."""
    assert losses.loss_of("huber", huber_delta=0.1) == tune.Huber(delta=0.1)
    assert losses.loss_of(None, "abs") == tune.Abs() == losses.loss_of("mse")
    assert losses.loss_of("rpe", rpe_frames=[1, 3]) == tune.RPE(frames=(1, 3))
    est, gt = timed_runs(np.random.default_rng(2), lengths=(30, 26))
    start = Loess(Seconds(0.2, max_window=9), space="split")
    with pytest.raises(ValueError, match="translation_weight belong to the loss object"):
        fit(start, est, gt, loss=tune.ATE(), translation_weight=2.0, steps=1)
    with pytest.raises(ValueError, match="loss must be one of"):
        fit(start, est, gt, loss="l2", steps=1)
    with pytest.raises(ValueError, match="translation_weight must be >= 0"):
        tune.RPE(translation_weight=-1.0)
