"""The window objects (:mod:`dqjax.filters.windowing`): the short forms build them, each
owns its gathered window, weights and kernel reach, and checks itself."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import dqjax
from dqjax import filters
from dqjax.filters import Fixed, Seconds, Soft
from tests.trajectories import curved


def _same(a, b):
    assert type(a) is type(b) and a._aux() == b._aux()
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_the_short_forms_build_the_window_objects_and_smooth_alike():
    Q = curved(np.random.default_rng(3), 40, noise=0.01)
    t = np.cumsum(np.random.default_rng(4).uniform(0.04, 0.06, 40))
    pairs = [
        (filters.Loess(9), filters.Loess(Fixed(9))),
        (filters.Loess((5, 9)), filters.Loess(Fixed((5, 9)))),
        (filters.IRLS(7, max_window=11, tau=0.5), filters.IRLS(Soft(7, 11, tau=0.5))),
        (filters.PCA(5, max_window=9), filters.PCA(5).learnable(9)),
        (
            filters.Loess(bandwidth=(0.1, 0.2), max_window=11),
            filters.Loess(Seconds((0.1, 0.2), 11)),
        ),
    ]
    for short, full in pairs:
        _same(short.window, full.window)
        a = np.asarray(dqjax.smooth(Q, short, timestamps=t))
        np.testing.assert_array_equal(a, np.asarray(dqjax.smooth(Q, full, timestamps=t)))
    assert filters.Loess((5, 9)).window.size == 9 and filters.Loess().window.size == 19
    with pytest.raises(ValueError, match="belong to the window; give them to the window object"):
        filters.Loess(Fixed(9), bandwidth=0.2)


def test_each_window_gives_its_gathered_window_weights_and_reach():
    t = np.arange(30) * 0.1
    assert Fixed(9).gather(30, t, "f") == 9
    np.testing.assert_allclose(Fixed(9).halfwidth(t, np.float64), 0.5)  # (9 // 2 + 1) steps
    np.testing.assert_allclose(Fixed((5, 9)).halfwidth(None, np.float64), [3.0, 5.0])
    s = Soft(7, 13, tau=0.25)
    assert s.gather(30, t, "f") == 13 and s.size == 7
    w = np.asarray(s.weights(tuple(range(-6, 7)), np.float64))
    k = np.abs(np.arange(-6, 7))
    np.testing.assert_allclose(w, 1 / (1 + np.exp(-(3 + 0.5 - k) / 0.25)))
    np.testing.assert_allclose(s.halfwidth(t, np.float64), 0.4)  # (h + 1) steps
    assert s.replace(h=np.asarray(2.6)).size == 7 and s.replace(h=np.asarray(40.0)).size == 13
    assert float(s.replace(h=np.asarray(40.0)).project().h) == 6.0
    # a half-width in seconds gathers every pose within it (0.25 s at 0.1 s: 2 a side)
    assert Seconds(0.25).gather(30, t, "f") == 5 and Seconds(0.25, 9).gather(30, t, "f") == 9
    # longer than the data: up to N - 1 a side, so the first pose reaches the last
    assert Seconds(0.25, 99).gather(30, t, "f") == 59 and Seconds(0.25, 9).gather(3, t, "f") == 5
    # the gathered window of a reach: ceil(reach * widest / step + margin) a side, bounded
    assert Seconds.reaching(0.23, 0.05, 3.0).max_window == 2 * 14 + 1
    assert Seconds.reaching((0.1, 0.23), 0.05, 3.0, (4, 10)).max_window == 21
    assert Seconds.reaching(0.1, 1.0, 1.5, margin=1, widest=4.0).max_window == 2 * 7 + 1


def test_windows_check_themselves():
    for bad, why in [
        (lambda: Fixed(4), "window must be an odd integer >= 3"),
        (lambda: Fixed((5, 7, 9)), "one window or a pair"),
        (lambda: Soft(7, 5), "max_window 5 is below the window 7"),
        (lambda: Soft(7, tau=0.0), "tau must be a positive number"),
        (lambda: Seconds(-1.0), "bandwidth must be positive"),
        (lambda: Seconds(np.ones(3)), "number or a .rotation, translation. pair"),
        (lambda: Fixed((5, 9)).learnable(), "a learnable window is one for both blocks"),
        (lambda: filters.PCA(Fixed((5, 9))), "one window for both blocks"),
        (lambda: filters.IRLS(Seconds((0.1, 0.2))), "one window for both blocks"),
    ]:
        with pytest.raises(ValueError, match=why):
            bad()
    Q = curved(np.random.default_rng(5), 12, noise=0.01)
    with pytest.raises(ValueError, match=r"the window 13 is longer than the sequence \(N = 12"):
        dqjax.smooth(Q, filters.Loess(13))
    with pytest.raises(ValueError, match="inside a trace a bandwidth needs max_window="):
        jax.jit(lambda q, s: dqjax.smooth(q, filters.Loess(bandwidth=0.2), timestamps=s))(
            Q, np.arange(12) / 20.0
        )


def test_the_default_on_a_short_trajectory_gathers_what_there_is():
    """The default's fit gathers its widest candidate (49 poses); on fewer poses it
    gathers them all instead of failing."""
    Q = curved(np.random.default_rng(6), 30, noise=0.005)
    t = np.arange(30) / 20.0
    out = np.asarray(dqjax.smooth(Q, timestamps=t))
    assert out.shape == Q.shape and np.all(np.isfinite(out))
    c = filters.Auto().choose(Q, t)
    if not c.unchanged:  # the same as its filter with a window that fits
        f = c.filter.replace(window=Seconds(c.filter.window.bandwidth, 29))
        np.testing.assert_allclose(out, np.asarray(dqjax.smooth(Q, f, timestamps=t)), atol=1e-6)
