"""The evaluation helpers: the paper's axis-angle error, error statistics, the paper's noise
model on a given trajectory, and the figures (matplotlib, Agg)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dqjax import dualquat, metrics, plot, synthetic
from tests.trajectories import curved


def dq_from_rotvec(rv, t):
    xyzw = Rotation.from_rotvec(rv).as_quat()
    return np.asarray(dualquat.from_rt(np.asarray(xyzw[:, [3, 0, 1, 2]], np.float64), t))


def test_axis_errors_is_the_angle_between_the_rotation_axes():
    rng = np.random.default_rng(0)
    n = 50
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    a, b = rng.uniform(0.1, 3.0, n), rng.uniform(0.1, 3.0, n)  # angles do not matter
    t = rng.normal(size=(n, 3))
    got = metrics.axis_errors(dq_from_rotvec(u * a[:, None], t), dq_from_rotvec(v * b[:, None], t))
    want = np.arccos(np.clip(np.sum(u * v, axis=1), -1, 1))
    np.testing.assert_allclose(got, want, atol=1e-5)
    ident = dq_from_rotvec(np.zeros((1, 3)), np.zeros((1, 3)))
    assert np.isnan(metrics.axis_errors(ident, dq_from_rotvec(u[:1], t[:1])))[0]


def test_summary_against_numpy():
    x = np.array([3.0, np.nan, 1.0, 2.0, 10.0])
    s = metrics.summary(x)
    v = np.array([3.0, 1.0, 2.0, 10.0])
    assert s.n == 4 and s.median == 2.5 and s.max == 10.0
    np.testing.assert_allclose([s.mean, s.std, s.rmse], [v.mean(), v.std(), np.sqrt((v**2).mean())])
    assert s.scaled(2.0).median == 5.0
    with pytest.raises(ValueError, match="no finite"):
        metrics.summary([np.nan])


def test_perturb_follows_the_papers_noise_model():
    Q = np.asarray(curved(np.random.default_rng(2), 2000, noise=0.0), np.float64)
    d = synthetic.perturb(Q, factor=3.0, outlier_rate=0.1, outlier_factor=10.0, seed=1)
    ang_step, dist_step = (np.median(np.asarray(e)) for e in dualquat.distance(Q[1:], Q[:-1]))
    ang, dist = (np.asarray(e) for e in dualquat.distance(d.noisy, Q))
    inl = ~d.outliers
    assert 0.05 < d.outliers.mean() < 0.15
    assert ang[inl].max() <= 3 * ang_step * (1 + 1e-4)
    assert dist[inl].max() <= 3 * dist_step * np.sqrt(3) * (1 + 1e-6)  # a cube's half-diagonal
    assert ang[d.outliers].max() > 3 * ang_step  # outliers reach beyond
    np.testing.assert_array_equal(d.truth, Q)
    with pytest.raises(ValueError, match=r"\(N >= 2, 8\)"):
        synthetic.perturb(Q[:1])


def test_figures_have_labelled_axes_and_legends(tmp_path):
    pytest.importorskip("matplotlib")
    traj = synthetic.paper_trajectory(0, n=60)
    fig = plot.trajectory(
        traj.t, {"a": traj.truth}, truth=traj.truth, noisy=traj.noisy, path=tmp_path / "t.png"
    )
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert "y [m]" in labels and "yaw [deg]" in labels and "z [m]" in labels
    assert fig.axes[0].get_legend() is not None
    assert (tmp_path / "t.png").stat().st_size > 10_000
    errs = {"m1": {"e": np.abs(np.random.default_rng(0).normal(size=50))}, "m2": {"e": np.ones(5)}}
    fig = plot.boxplots(errs, kinds=[("e", "error [deg]")], path=tmp_path / "b.png")
    assert fig.axes[0].get_ylabel() == "error [deg]"
    assert [t.get_text() for t in fig.axes[0].get_xticklabels()] == ["m1", "m2"]
    fig = plot.errors_over_time(traj.t, {"noisy": traj.noisy}, traj.truth)
    assert fig.axes[1].get_xlabel() == "time [s]"
