"""``dqjax.smooth`` as an entry point (data checks, the string form, errors); the Kalman
baseline is in tests/test_kalman.py and the properties every filter shares in
tests/test_filters.py."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import dqjax
from dqjax import filters
from tests.jitted import jdq
from tests.trajectories import curved


class TestBadInput:
    Q = curved(np.random.default_rng(11), 20)

    def test_shape(self):
        with pytest.raises(ValueError, match=r"\(\.\.\., 8\)"):
            dqjax.smooth(np.zeros((20, 7)))
        with pytest.raises(ValueError, match="N = 1"):
            dqjax.smooth(self.Q[:1], method="loess", window=3)

    @pytest.mark.parametrize("window", [4, 1, 2, 3.0, True])
    def test_window(self, window):
        with pytest.raises(ValueError, match="window must be an odd integer"):
            filters.IRLS(window)
        with pytest.raises(ValueError, match="IRLS: window must be an odd integer"):
            dqjax.smooth(self.Q, method="irls", window=window)

    def test_window_longer_than_the_sequence(self):
        with pytest.raises(ValueError, match=r"window 21 is longer than the sequence \(N = 20"):
            dqjax.smooth(self.Q, filters.Loess(21))
        with pytest.raises(ValueError, match="maximum window 41 is longer"):
            dqjax.smooth(self.Q, filters.WPCA(5, max_window=41))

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
        out = dqjax.smooth(Q, filters.Loess(5), normalize=True)
        ref = dqjax.smooth(np.asarray(jdq.normalize(Q)), filters.Loess(5))
        np.testing.assert_allclose(out, ref, atol=1e-12)

    def test_options(self):
        with pytest.raises(ValueError, match="method"):
            dqjax.smooth(self.Q, method="median")
        with pytest.raises(ValueError, match="space"):
            filters.PCA(space="se3")
        with pytest.raises(ValueError, match="positive semi-definite"):
            filters.WPCA(metric=-np.eye(6))
        with pytest.raises(ValueError, match="symmetric"):
            filters.IRLS(metric=np.triu(np.ones((6, 6))))
        with pytest.raises(ValueError, match=r"metric must have shape \(6, 6\)"):
            dqjax.smooth(self.Q, method="wpca", metric=np.eye(3))
        with pytest.raises(ValueError, match="scale must be positive"):
            filters.Loess(scale=0.0)
        with pytest.raises(ValueError, match="bandwidth must be positive"):
            filters.Loess(bandwidth=-1.0)
        with pytest.raises(ValueError, match="iters"):
            filters.IRLS(iters=-1)
        with pytest.raises(ValueError, match="IRLS: max_window 5 is below the window 7"):
            filters.IRLS(7, max_window=5)
        with pytest.raises(ValueError, match="noise must be positive"):
            filters.Kalman((0.5, 2.0, 0.0, 1.0))
        with pytest.raises(ValueError, match="rts= are options of a method"):
            dqjax.smooth(self.Q, rts=True)
        with pytest.raises(ValueError, match="rts applies to method='kalman' only"):
            dqjax.smooth(self.Q, method="loess", rts=True)
        with pytest.raises(ValueError, match="degree applies to method='loess' only"):
            dqjax.smooth(self.Q, method="irls", degree=2)
        with pytest.raises(ValueError, match="causal"):
            dqjax.smooth(self.Q, method="kalman", rts=True, causal=True)
        with pytest.raises(ValueError, match="not both"):
            dqjax.smooth(self.Q, filters.PCA(), method="pca")
        with pytest.raises(TypeError, match="filt must be"):
            dqjax.smooth(self.Q, "irls")
        with pytest.raises(ValueError, match="inside a trace a bandwidth needs max_window"):
            run = lambda q, t: dqjax.smooth(q, filters.Loess(bandwidth=3.0), timestamps=t)
            jax.jit(run)(self.Q, np.arange(20.0))

    def test_inside_jit_only_shapes_are_checked(self):
        Q = self.Q.copy()
        Q[3] = np.nan
        out = jax.jit(lambda q: dqjax.smooth(q, filters.Loess(5)))(Q)  # no value checks there
        assert out.shape == Q.shape
        with pytest.raises(ValueError, match=r"\(\.\.\., 8\)"):
            jax.jit(lambda q: dqjax.smooth(q))(np.zeros((20, 6)))

    def test_input_not_modified(self):
        Q = self.Q.copy()
        dqjax.smooth(Q, filters.Loess(5), normalize=True)
        np.testing.assert_array_equal(Q, self.Q)


@pytest.mark.slow
def test_concrete_timestamps_keep_their_digits_when_the_poses_are_traced():
    """Under ``jit``, ``grad`` or ``vmap`` of the poses or the filter, concrete timestamps
    (float32 poses, epoch seconds) stay float64 offsets: the result is the eager call's,
    and so is a gradient with respect to the filter (float64 off, as by default)."""
    with jax.enable_x64(False):
        _traced_calls_with_epoch_seconds()


def _traced_calls_with_epoch_seconds():
    rng = np.random.default_rng(4)
    Q = curved(rng, 120, noise=0.01).astype(np.float32)
    t = 1.4e9 + np.cumsum(rng.uniform(0.04, 0.06, 120))
    f = filters.Loess(bandwidth=0.3, max_window=31)
    want = np.asarray(dqjax.smooth(Q, f, timestamps=t))
    got = np.asarray(jax.jit(lambda q: dqjax.smooth(q, f, timestamps=t))(Q))
    assert np.abs(got - want).max() <= 5e-6
    loss = lambda g: jax.numpy.sum(dqjax.smooth(Q, g, timestamps=t) ** 2)
    a, b = jax.grad(loss)(f), jax.jit(jax.grad(loss))(f)
    bw = lambda g: float(np.sum(np.asarray(g.window.bandwidth)))
    assert bw(a) != 0
    np.testing.assert_allclose(bw(a), bw(b), rtol=1e-4)
    other = f.replace(window=f.window.replace(bandwidth=0.31 + 0 * f.window.bandwidth))
    assert bw(jax.grad(loss)(other)) != bw(a)  # another filter, the same program


def test_numpy_poses_closed_over_in_the_callers_jit_take_the_traced_path():
    """NumPy poses and times given inside the caller's ``jit`` hold values as given, and
    become traced where ``smooth`` makes them a JAX array: the call takes the traced path
    (its checks of values are skipped, not run on a tracer) and equals the eager call, with
    the filter traced, and with ``at=`` queries and the filter closed over too."""
    Q = curved(np.random.default_rng(8), 60, noise=0.01)
    t = np.arange(60) / 20.0
    f = filters.Loess(9)
    want = np.asarray(dqjax.smooth(Q, f, timestamps=t))
    got = np.asarray(jax.jit(lambda g: dqjax.smooth(Q, g, timestamps=t))(f))
    np.testing.assert_allclose(got, want, atol=1e-5)
    tq = t[3:9] + 0.01
    want = np.asarray(dqjax.smooth(Q, f, timestamps=t, at=tq))
    got = np.asarray(jax.jit(lambda: dqjax.smooth(Q, f, timestamps=t, at=tq))())
    np.testing.assert_allclose(got, want, atol=1e-5)


@pytest.mark.parametrize("case", ["loess", pytest.param("pca", marks=pytest.mark.slow),
                                  pytest.param("at", marks=pytest.mark.slow)])  # fmt: skip
def test_traced_timestamps_their_float_type_cannot_hold_give_nan(case):
    """Timestamps traced under the caller's ``jit`` arrive in their own dtype: float32 Unix
    epoch seconds (held to 128 s) give NaN poses, for a filter that fits in time (Loess)
    and one that does not look at the times but is given them (PCA) alike, and so do
    queries at ``at=``; seconds since the start (float32) give the eager call's poses
    (float64 timestamps), within 1e-5, and so do float64 epoch times (x64)."""
    rng = np.random.default_rng(5)
    Q = curved(rng, 120, noise=0.01).astype(np.float32)
    t = 1.4e9 + np.cumsum(rng.uniform(0.04, 0.06, 120))
    if case != "at":
        f = filters.Loess(9) if case == "loess" else filters.PCA(9)
        want = np.asarray(dqjax.smooth(Q, f, timestamps=t))
        run = jax.jit(lambda q, s: dqjax.smooth(q, f, timestamps=s))
        assert np.isnan(np.asarray(run(Q, t.astype(np.float32)))).all()
        since = (t - t[0]).astype(np.float32)
        assert np.abs(np.asarray(run(Q, since)) - want).max() <= 1e-5
        if case == "pca":
            assert np.abs(np.asarray(run(Q, t)) - want).max() <= 1e-5  # float64 in the trace
        return
    f = filters.Loess(9)
    tq = t[10:20] + 0.01
    want = np.asarray(dqjax.smooth(Q, f, timestamps=t, at=tq))
    at = jax.jit(lambda s, a: dqjax.smooth(Q, f, timestamps=s, at=a))
    assert np.isnan(np.asarray(at(t.astype(np.float32), tq.astype(np.float32)))).all()
    got = np.asarray(at((t - t[0]).astype(np.float32), (tq - t[0]).astype(np.float32)))
    assert np.abs(got - want).max() <= 1e-5


def test_an_absurd_pose_is_named_and_smoothed_as_a_missing_sample():
    """One translation of 1e30 in a trajectory of centimetre steps (a corrupt line): a
    warning names the pose; the result elsewhere is the result without it (within the
    noise, and exactly far from it), there the fit of its neighbours, for the default and
    an explicit filter alike (it wrecked every pose: the local frame's centre and the
    default's noise estimate). A jump of the whole trajectory is no outlier."""
    from dqjax.engine import outliers

    rng = np.random.default_rng(8)
    Q = curved(rng, 300, noise=0.002)
    t = 0.05 * np.arange(300)
    bad = Q.copy()
    bad[150] = np.asarray(jdq.from_rt(Q[150, :4], np.array([1e30, 0.0, 0.0])))
    for f in (None, filters.Loess(9)):
        want = np.asarray(dqjax.smooth(Q, f, timestamps=t))
        with pytest.warns(UserWarning, match=r"pose 150 \(1e\+30 from the origin\)"):
            got = np.asarray(dqjax.smooth(bad, f, timestamps=t))
        assert np.isfinite(got).all()
        got = np.where(np.sum(got * want, -1, keepdims=True) < 0, -got, got)  # Q and -Q alike
        far = np.r_[0:120, 181:300]
        np.testing.assert_allclose(got[far], want[far], atol=1e-9)
        assert np.abs(got - want).max() < 0.02
    jump = Q.copy()
    jump[150:, 4:] += np.asarray(jdq.mul(np.array([1.0, 0, 0, 0, 0, 50.0, 0, 0]), Q[150:]))[:, 4:] \
        - Q[150:, 4:]  # fmt: skip
    assert not outliers.absurd(jump).any() and not outliers.absurd(Q).any()
    assert outliers.absurd(bad).tolist() == [i == 150 for i in range(300)]
