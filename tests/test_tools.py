"""The evaluation helpers: the paper's axis-angle error, error statistics, the paper's noise
model on a given trajectory, and the figures (matplotlib, Agg)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dqjax import metrics, plot, synthetic
from tests.jitted import jdq
from tests.trajectories import curved


def dq_from_rotvec(rv, t):
    xyzw = Rotation.from_rotvec(rv).as_quat()
    return np.asarray(jdq.from_rt(np.asarray(xyzw[:, [3, 0, 1, 2]], np.float64), t))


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
    ang_step, dist_step = (np.median(np.asarray(e)) for e in jdq.distance(Q[1:], Q[:-1]))
    ang, dist = (np.asarray(e) for e in jdq.distance(d.noisy, Q))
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


def test_plots_refuse_empty_or_mismatched_input():
    pytest.importorskip("matplotlib")
    d = synthetic.paper_trajectory(1, n=40)
    none = slice(0, 0)
    with pytest.raises(ValueError, match="no poses"):
        plot.trajectory(d.t[none], {"a": d.truth[none]}, truth=d.truth[none], noisy=d.noisy[none])
    with pytest.raises(ValueError, match="nothing to draw"):
        plot.trajectory(d.t, {})
    with pytest.raises(ValueError, match="40 poses but times of shape"):
        plot.trajectory(d.t[:3], {"a": d.truth})
    with pytest.raises(ValueError, match="no poses"):
        plot.errors_over_time(d.t[none], {"a": d.truth[none]}, d.truth[none])
    with pytest.raises(ValueError, match="no estimates"):
        plot.errors_over_time(d.t, {}, d.truth)
    with pytest.raises(ValueError, match="no finite"):
        plot.boxplots({"a": {"rotation": np.array([np.nan])}})


def test_metrics_give_numpy_for_numpy_and_jax_for_jax(dtype):
    import jax.numpy as jnp

    d = synthetic.paper_trajectory(2, n=60)
    est, ref = np.asarray(d.noisy, dtype), np.asarray(d.truth, dtype)
    ang, dist = metrics.pose_errors(est, ref)
    assert isinstance(ang, np.ndarray) and ang.dtype == dtype

    # oracle: scipy's rotation angle and the plain translation distance
    def rt(Q):
        r, s = Q[:, :4].astype(np.float64), Q[:, 4:].astype(np.float64)
        R = Rotation.from_quat(r[:, [1, 2, 3, 0]])
        t = 2 * (s[:, :1] * -r[:, 1:] + r[:, :1] * s[:, 1:] + np.cross(s[:, 1:], -r[:, 1:]))
        return R, t

    (Re, te), (Rr, tr) = rt(est), rt(ref)
    tol = 1e-4 if dtype == np.float32 else 1e-9
    np.testing.assert_allclose(ang, (Rr.inv() * Re).magnitude(), atol=tol)
    np.testing.assert_allclose(dist, np.linalg.norm(te - tr, axis=1), atol=tol)
    ja, jd = metrics.pose_errors(jnp.asarray(est), jnp.asarray(ref))
    assert not isinstance(ja, np.ndarray)
    np.testing.assert_allclose(np.asarray(ja), ang, atol=tol)
    np.testing.assert_allclose(np.asarray(jd), dist, atol=tol)
    with pytest.raises(ValueError, match=r"shape \(\.\.\., 8\)"):
        metrics.pose_errors(est[:, :7], ref[:, :7])


def test_the_top_view_takes_the_plane_of_the_motion_and_far_coordinates_from_an_origin():
    """A car in KITTI's camera frame moves in x-z: the top view shows x-z (or the plane
    asked for); UTM-sized coordinates are drawn from a round origin the label names, so
    their ticks are short; the data drawn is the poses less that origin."""
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    n = 60
    s = np.linspace(0, 1, n)
    t = np.stack([200 * s, 0.3 * np.sin(9 * s), 150 * s**2], axis=1)  # ground in x-z
    r = np.tile([1.0, 0, 0, 0], (n, 1))
    Q = np.asarray(jdq.from_rt(r, t))
    fig = plot.trajectory(np.arange(n) * 0.1, {"car": Q})
    top = fig.axes[0]
    assert (top.get_xlabel(), top.get_ylabel()) == ("x [m]", "z [m]")
    assert top.get_title() == "top view (x-z)"
    plt.close(fig)
    fig = plot.trajectory(np.arange(n) * 0.1, {"car": Q}, plane="xy")
    assert fig.axes[0].get_ylabel() == "y [m]"
    plt.close(fig)
    far = t + np.array([465_123.4, 5_432_876.5, 0.0])
    fig = plot.trajectory(np.arange(n) * 0.1, {"car": np.asarray(jdq.from_rt(r, far))})
    top = fig.axes[0]
    assert top.get_xlabel() == "x - 465,000 [m]", top.get_xlabel()
    x = top.lines[0].get_xdata()
    np.testing.assert_allclose(x, far[:, 0] - 465_000, atol=1e-6)
    assert fig.axes[2].get_ylabel() == "y - 5,432,000 [m]", fig.axes[2].get_ylabel()
    plt.close(fig)
    with pytest.raises(ValueError, match="plane must be one of"):
        plot.trajectory(np.arange(n) * 0.1, {"car": Q}, plane="xx")


def test_orientation_unwraps_about_the_axis_the_motion_turns_about():
    """Three full turns about y (a car in KITTI's camera frame) with a small wobble about x:
    the angle about y unwraps to the turns (1,080 degrees), the others stay within the
    wobble (roll-pitch-yaw about x-y-z would cross the pitch's limit every quarter turn);
    about z the panels are roll, pitch and yaw as before."""
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    n = 600
    s = np.linspace(0, 1, n)
    R = Rotation.from_rotvec(np.stack([0.05 * np.sin(40 * s), 6 * np.pi * s, 0 * s], 1))
    xyzw = R.as_quat()
    Q = np.asarray(jdq.from_rt(xyzw[:, [3, 0, 1, 2]], np.zeros((n, 3))))
    fig = plot.trajectory(np.arange(n) * 0.1, {"car": Q})
    about = {a.get_ylabel(): a.lines[0].get_ydata() for a in fig.axes[4:7]}
    assert set(about) == {"about x [deg]", "about y [deg]", "about z [deg]"}
    y = about["about y [deg]"]
    assert abs(abs(y[-1] - y[0]) - 1080) < 1 and np.all(np.abs(np.diff(y)) < 5)
    for k in ("about x [deg]", "about z [deg]"):
        assert np.ptp(about[k]) < 10, (k, np.ptp(about[k]))
    plt.close(fig)
    R = Rotation.from_rotvec(np.stack([0 * s, 0 * s, 6 * np.pi * s], 1))
    Q = np.asarray(jdq.from_rt(R.as_quat()[:, [3, 0, 1, 2]], np.zeros((n, 3))))
    fig = plot.trajectory(np.arange(n) * 0.1, {"car": Q})
    assert [a.get_ylabel() for a in fig.axes[4:7]] == ["roll [deg]", "pitch [deg]", "yaw [deg]"]
    plt.close(fig)
