from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import dqjax
from dqjax import filters
from dqjax.tune import fit, make_loss
from tests.jitted import jdq
from tests.oracles import rpe_oracle
from tests.registry import tier
from tests.trajectories import geodesic, truth_and_noisy


def _problem(seed=0, B=2, N=40, noise=0.02, speed=0.03):
    rng = np.random.default_rng(seed)
    pairs = [truth_and_noisy(rng, N, noise=noise, speed=speed) for _ in range(B)]
    truth = np.stack([p[0] for p in pairs])
    noisy = np.stack([p[1] for p in pairs])
    return noisy, truth


QUICK_SOFT = ((filters.Loess, "split"),)
# a principal line in the dual space and Loess in the split space in the quick tier
LINES = (filters.PCA, filters.WPCA, filters.IRLS, filters.Loess)
SOFT = [tier(c, s, quick=(c, s) in QUICK_SOFT, id=f"{s}-{c.__name__}")
        for s in ("dual", "split") for c in LINES]  # fmt: skip


@pytest.mark.parametrize("cls,space", SOFT)
def test_sharp_soft_window_equals_the_hard_window(cls, space):
    noisy, _ = _problem(1, B=1)
    kw = {"iters": 3} if cls in (filters.IRLS, filters.Loess) else {}
    a = dqjax.smooth(noisy, cls(7, max_window=11, tau=1e-3, space=space, **kw))
    b = dqjax.smooth(noisy, cls(7, space=space, **kw))
    np.testing.assert_allclose(a, b, atol=1e-9)
    if cls is not filters.PCA:  # an explicit absolute metric, too
        D = np.diag([2.0, 1, 3, 0.5, 1, 2])
        a = dqjax.smooth(noisy, cls(7, max_window=9, tau=1e-3, metric=D, space=space, **kw))
        b = dqjax.smooth(noisy, cls(7, metric=D, space=space, **kw))
        np.testing.assert_allclose(a, b, atol=1e-9)


@pytest.mark.slow
@pytest.mark.parametrize(
    "filt",
    [
        filters.PCA(5, max_window=11),
        filters.WPCA(5, max_window=11, space="split"),
        filters.IRLS(5, max_window=11, iters=2),
        filters.Loess(5, max_window=11, space="split"),
        filters.Kalman(),
    ],
    ids=repr,
)
def test_fit_decreases_the_loss_and_reproduces_it(filt):
    noisy, truth = _problem(3, B=2, N=40)
    res = fit(filt, noisy, truth, steps=6, progress=False, optimizer=optax.adam(0.05))
    assert res.history.shape == (7,)
    assert res.seconds.shape == (6,) and np.all(res.seconds > 0)
    assert np.all(np.isfinite(res.history))
    assert res.history[-1] < res.history[0]
    assert type(res.filter) is type(filt)
    out = dqjax.smooth(noisy, res.filter)
    ang, dist = jdq.distance(out, truth)
    reported = float(jnp.mean(ang**2) + jnp.mean(dist**2))
    np.testing.assert_allclose(reported, res.history[-1], rtol=1e-10)
    if hasattr(res.filter, "L") and res.filter.L is not None:  # D stays PSD
        assert np.linalg.eigvalsh(np.asarray(res.filter.metric)).min() >= -1e-12
    if isinstance(filt, filters.Windowed):
        assert 3 <= res.window <= 11 and res.window % 2 == 1


@pytest.mark.slow
def test_wider_window_is_learned_on_a_noisy_geodesic():
    """A geodesic plus white noise: every window is on the true line, so wider is better."""
    rng = np.random.default_rng(4)
    truth = np.stack([geodesic(80, s) for s in rng.normal(size=(3, 6)) * 0.02])
    noisy = np.asarray(jdq.mul(truth, jdq.exp(0.02 * rng.normal(size=truth.shape[:-1] + (6,)))))
    loss = make_loss()
    l5 = float(loss(filters.PCA(5, max_window=21, tau=1e-3), noisy, truth))
    l15 = float(loss(filters.PCA(15, max_window=21, tau=1e-3), noisy, truth))
    assert l15 < 0.7 * l5
    init = filters.PCA(3, max_window=21)
    res = fit(init, noisy, truth, steps=40, progress=False, optimizer=optax.adam(0.2))
    assert float(res.filter.window.h) > float(init.window.h) + 2, float(res.filter.window.h)
    assert res.window >= 7


@pytest.mark.slow
def test_freeze_holds_named_leaves():
    noisy, truth = _problem(5, B=2, N=20, noise=0.02)
    init = filters.WPCA(5, max_window=7, blend=(0.5, 0.5))
    freeze = ("placement", "L", "blend[0]")  # blend[0]: one element, the rotation's blend
    res = fit(init, noisy, truth, steps=3, progress=False, freeze=freeze)
    assert float(res.filter.placement) == 0.0
    np.testing.assert_array_equal(np.asarray(res.filter.L), np.asarray(init.L))
    assert float(res.filter.window.h) != float(init.window.h)
    assert float(res.filter.blend[0]) == 0.5 and float(res.filter.blend[1]) != 0.5
    res = fit(init, noisy, truth, steps=3, progress=False)
    assert float(res.filter.placement) != 0.0
    with pytest.raises(ValueError, match="unknown leaves"):
        fit(init, noisy, truth, steps=1, freeze=("bandwidth",))  # a Soft window has h
    with pytest.raises(ValueError, match=r"blend\[2\].*shape \(2,\)"):
        fit(init, noisy, truth, steps=1, freeze=("blend[2]",))


@pytest.mark.slow
def test_freeze_takes_a_mask_pytree_as_the_names_do():
    """A filter-shaped mask (optax's form) holds what the names hold: the same filter after
    the same steps, bit for bit; the window's leaf by the window's path."""
    noisy, truth = _problem(5, B=2, N=20, noise=0.02)
    init = filters.WPCA(filters.Soft(5, max_window=7), blend=(0.5, 0.5))
    mask = jax.tree_util.tree_map(lambda _: False, init)
    mask = mask.replace(L=True, blend=np.array([True, False]),
                        window=mask.window.replace(h=True))  # fmt: skip
    by_mask = fit(init, noisy, truth, steps=3, progress=False, freeze=mask).filter
    by_name = fit(init, noisy, truth, steps=3, progress=False, freeze=("L", "blend[0]", "window"))
    for a, b in zip(jax.tree_util.tree_leaves(by_mask), jax.tree_util.tree_leaves(by_name.filter),
                    strict=True):  # fmt: skip
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert float(by_mask.window.h) == 2.0 and float(by_mask.blend[0]) == 0.5
    assert float(by_mask.blend[1]) != 0.5 and float(by_mask.placement) != 0.0
    with pytest.raises(ValueError, match="mask shaped like the filter"):
        fit(init, noisy, truth, steps=1, freeze=mask.replace(window=True))
    with pytest.raises(ValueError, match="mask of blend has shape"):
        fit(init, noisy, truth, steps=1, freeze=mask.replace(blend=np.ones(3, bool)))


def test_fit_checks_its_input():
    noisy, truth = _problem(6, B=1, N=20)
    with pytest.raises(ValueError, match="differ in shape"):
        fit(filters.Loess(5), noisy, truth[:, :10], progress=False)
    with pytest.raises(ValueError, match="maximum window"):
        fit(filters.Loess(5, max_window=41), noisy, truth, steps=1, progress=False)
    with pytest.raises(TypeError, match="filt must be"):
        fit("loess", noisy, truth, steps=1, progress=False)
    bad = noisy.copy()
    bad[0, 3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fit(filters.Loess(5), bad, truth, steps=1, progress=False)


@pytest.mark.slow
def test_huber_loss_minibatches_and_timestamps_run():
    noisy, truth = _problem(7, B=3, N=30)
    t = np.cumsum(np.random.default_rng(0).uniform(0.5, 1.5, 30))
    res = fit(filters.WPCA(5, max_window=9), noisy, truth, steps=4, loss="huber",
              batch_size=2, key=jax.random.PRNGKey(1), progress=False,
              timestamps=t)  # fmt: skip
    assert np.all(np.isfinite(res.history)) and res.history[-1] < res.history[0]
    out = dqjax.smooth(noisy, res.filter, timestamps=t)
    np.testing.assert_allclose(
        float(make_loss("huber")(res.filter, noisy, truth, t)),
        res.history[-1],
        rtol=1e-10,
    )
    assert out.shape == noisy.shape


@pytest.mark.slow
def test_tuning_against_another_run_needs_no_truth():
    """Two runs of one sequence with independent errors: tuned on the first against the
    second (``E |S(y1) - y2|^2 = E |S(y1) - x|^2 + sigma^2``, the second's error a constant
    that does not move the optimum), the filter applied to a third run comes within a tenth
    of the gain of the same tuning against the truth, and takes most of the error off."""
    rng = np.random.default_rng(21)
    n = 600
    t = np.arange(n) * 0.05
    truth, _ = truth_and_noisy(rng, n, noise=0.0, speed=0.02)
    runs = [np.asarray(jdq.mul(truth, jdq.exp(rng.normal(size=(n, 6)) * np.array([0.002] * 3
                                                                               + [0.01] * 3))))
            for _ in range(3)]  # fmt: skip
    # a start that smooths: at 0.1 s (two steps) the tricube leaves three poses, which a
    # quadratic interpolates, so the gradient there is rounding noise (adam follows its sign)
    start = filters.Loess(3, degree=2, space="split", bandwidth=0.15, max_window=41)
    as_run = lambda Q: (t, Q)
    kw = dict(steps=60, progress=False)
    crossed = fit(start, [as_run(runs[0])], [as_run(runs[1])], **kw).filter
    truthful = fit(start, [as_run(runs[0])], [as_run(truth)], **kw).filter
    i = np.arange(n - 1)

    rpe_t = lambda Q: rpe_oracle(np.asarray(Q, np.float64), truth, i, i + 1)[1]

    raw = rpe_t(runs[2])
    a = rpe_t(dqjax.smooth(runs[2], crossed, timestamps=t)) / raw
    b = rpe_t(dqjax.smooth(runs[2], truthful, timestamps=t)) / raw
    assert a < 0.7 and a <= b + 0.1 * (1 - b), (a, b)


@pytest.mark.slow  # quick tier: a secondary property (issue 55)
def test_the_progress_bar_is_drawn_on_a_terminal_only(monkeypatch):
    """``fit(progress=True)`` (the default) draws its bar where stderr is a terminal and
    writes nothing into a pipe or a log file."""
    import io
    import sys

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    noisy, truth = _problem(3, B=1, N=40)
    for err, drawn in ((io.StringIO(), False), (Terminal(), True)):
        monkeypatch.setattr(sys, "stderr", err)
        fit(filters.Kalman(), noisy, truth, steps=2, optimizer=optax.adam(0.05))
        assert ("tune Kalman" in err.getvalue()) is drawn, err.getvalue()
