"""The covariance where tools read and check it: the covariance file with the increments,
ROS's convention against a Monte Carlo of its own definition and a conversion written by
hand, recordings written with covariance and read back by ``rosbags`` itself, ``dqjax eval
--nees`` against a NEES computed plainly (the matrix logarithm of 4x4 poses), and the
2-sigma band of ``dqjax plot``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
from scipy.spatial.transform import Rotation

import dqjax
from dqjax import io
from dqjax.cli import main as cli
from tests.jitted import jdq
from tests.test_covariance import _perturbed, _trajectory


def _smoothed(n=120, seed=4):
    G, t = _trajectory(n, seed)
    Q = _perturbed(G, np.random.default_rng(seed).normal(size=(n, 6)) * 0.005)
    S, cov = dqjax.smooth(Q, timestamps=t, covariance=True)
    return G, t, Q, np.asarray(S, np.float64), cov


def _matrix(q):
    """The rotation matrix of a unit quaternion (w, x, y, z), written out."""
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])  # fmt: skip


def test_the_covariance_file_holds_the_increments_too(tmp_path):
    _, t, _, S, cov = _smoothed()
    traj = tmp_path / "out.tum"
    io.write(traj, t, S)
    io.write_covariance(io.covariance_path(traj), t, cov.poses, increments=cov.increments)
    back = io.read(traj)
    np.testing.assert_allclose(back.cov, cov.poses, rtol=1e-8, atol=1e-20)
    np.testing.assert_allclose(back.cov_increments, cov.increments, rtol=1e-8, atol=1e-20)
    assert back.select(slice(3, 7)).cov_increments.shape == (3, 6, 6)
    assert back.select(np.array([1, 5, 6])).cov_increments is None  # not consecutive
    lines = (tmp_path / "out.cov.txt").read_text().splitlines()
    assert len(lines[1].split()) == 43 and lines[-1].split()[22:] == ["nan"] * 21
    f = lines[-1].split()
    cases = ((lines[:-1] + [" ".join(f[:22] + ["0"] * 21)], ":121: the last pose has no inc"),
             (lines[:5] + [" ".join(lines[5].split()[:22])] + lines[6:], ":6: 22 numbers where"),
             (lines[:5] + [" ".join(lines[5].split()[:30] + ["nan"] + lines[5].split()[31:])]
              + lines[6:], ":6: NaN"))  # fmt: skip
    for rows, why in cases:
        (tmp_path / "b.cov.txt").write_text("\n".join(rows) + "\n")
        with pytest.raises(ValueError, match=why):
            io.read_covariance(tmp_path / "b.cov.txt")
    with pytest.raises(ValueError, match=r"increments must be \(119, 6, 6\)"):
        io.write_covariance(tmp_path / "c.cov.txt", t, cov.poses, increments=cov.increments[1:])


def test_ros_convention_is_its_definition_by_monte_carlo():
    """A perturbation drawn with dqjax's covariance ``C`` (``Q_true = Q exp(e / 2)``, body
    frame), measured as ROS defines it (the position's difference in the parent's frame, the
    rotation about the fixed axes: the rotation vector of ``R_true R'``), has the
    covariance :func:`io.to_ros` gives; and that is ``A C A'`` built by hand."""
    rng = np.random.default_rng(0)
    Q = np.asarray(jdq.from_rt(Rotation.random(random_state=1).as_quat()[[3, 0, 1, 2]],
                                    np.array([3.0, -2.0, 0.5])), np.float64)  # fmt: skip
    L = rng.normal(size=(6, 6)) * np.repeat([2e-3, 5e-3], 3)[:, None]
    C = L @ L.T
    R = _matrix(Q[:4])
    A = np.zeros((6, 6))
    A[:3, 3:], A[3:, :3] = R, R
    ros = io.to_ros(Q[None], C[None])
    np.testing.assert_allclose(ros[0], (A @ C @ A.T).reshape(36), rtol=1e-12, atol=1e-20)
    np.testing.assert_allclose(io.from_ros(Q[None], ros)[0], C, rtol=1e-10, atol=1e-20)
    e = rng.multivariate_normal(np.zeros(6), C, size=40_000)
    T = _perturbed(np.broadcast_to(Q, (len(e), 8)), e)
    r, p = (np.asarray(x) for x in jdq.to_rt(T))
    p0 = np.asarray(jdq.translation(Q))
    dth = Rotation.from_quat(r[:, [1, 2, 3, 0]]) * Rotation.from_matrix(R).inv()
    x = np.concatenate([p - p0, dth.as_rotvec()], 1)
    emp = np.cov(x.T)
    scale = np.sqrt(np.outer(np.diag(emp), np.diag(emp)))
    assert np.max(np.abs(emp - ros[0].reshape(6, 6)) / scale) < 0.03


STORES = ["ros1", "sqlite3", "mcap"]


@pytest.mark.parametrize("store", STORES)
def test_a_recording_written_with_covariance_reads_back_in_rosbags(tmp_path, store):
    """``write_bag(..., covariance=)``: an ``Odometry`` topic stays one (its twist kept),
    a ``PoseStamped`` topic and a ``/tf`` chain become ``PoseWithCovarianceStamped``; read
    with ``rosbags``' own reader, every message's covariance is ROS's matrix of the
    smoothed pose, and ``read_bag`` gives dqjax's back in ``poses.cov``."""
    pytest.importorskip("rosbags")
    from rosbags.highlevel import AnyReader

    from tests.test_ros import KINDS, _Msgs, _odom_bag, _poses, _write

    src = _odom_bag(tmp_path, store)
    rng = np.random.default_rng(3)
    ns, r, t, _ = _poses(rng, 30)
    m = _Msgs(store)
    extra = _write(tmp_path / ("ps.bag" if store == "ros1" else "ps"), store, {
        "/pose": (KINDS["PoseStamped"], [(s, m.make("PoseStamped", s, rr, tt, None))
                                         for s, rr, tt in zip(ns, r, np.cumsum(t * 0.01, 0),
                                                              strict=True)])})  # fmt: skip
    ext = ".bag" if store == "ros1" else ".mcap"
    cases = ((src, "/odom", "nav_msgs/msg/Odometry", "map"),
             (src, "/tf:odom.base", "geometry_msgs/msg/PoseWithCovarianceStamped", "odom"),
             (extra, "/pose", "geometry_msgs/msg/PoseWithCovarianceStamped", "map"))  # fmt: skip
    for k, (path, topic, want_type, frame) in enumerate(cases):
        b = io.read_bag(path, topic)
        C = np.diag([1e-4] * 3 + [1e-2] * 3)
        S, cov = dqjax.smooth(b.poses.Q, timestamps=b.poses.t, covariance=C)
        S = np.asarray(S, np.float64)
        dst = tmp_path / f"out{k}{ext}"
        new = io.write_bag(path, dst, topic, S, covariance=cov.poses)
        with AnyReader([Path(dst)]) as rd:
            (c,) = [c for c in rd.connections if c.topic == new]
            msgs = [rd.deserialize(raw, c.msgtype) for c, _, raw in rd.messages(connections=[c])]
        assert c.msgtype == want_type and len(msgs) == len(S)
        got = np.stack([np.asarray(x.pose.covariance) for x in msgs])
        np.testing.assert_allclose(got, io.to_ros(S, cov.poses), rtol=1e-12, atol=1e-30)
        assert {x.header.frame_id for x in msgs} == {frame}
        if want_type == "nav_msgs/msg/Odometry":
            assert {x.child_frame_id for x in msgs} == {"base"}
        back = io.read_bag(dst, new)
        assert back.poses.stamps == b.poses.stamps
        np.testing.assert_allclose(back.poses.cov, cov.poses, rtol=1e-9, atol=1e-15)
    with pytest.raises(ValueError, match=r"covariance must be finite, \(30, 6, 6\)"):
        io.write_bag(extra, tmp_path / f"bad{ext}", "/pose", S, covariance=cov.poses[1:])
    assert not (tmp_path / f"bad{ext}").exists()
    with pytest.raises(ValueError, match="a nav_msgs/Path has no covariance"):
        P = np.asarray(io.read_bag(src, "/path").poses.Q)
        io.write_bag(src, tmp_path / f"p{ext}", "/path", P, covariance=np.broadcast_to(
            np.eye(6), (len(P), 6, 6)))  # fmt: skip
    assert not (tmp_path / f"p{ext}").exists()


def test_ros_placeholder_covariances_are_none(tmp_path):
    """Messages whose covariance is no covariance (ROS's zeros for "unknown", or not
    positive semi-definite) give ``poses.cov`` ``None`` and their matrices as they are."""
    pytest.importorskip("rosbags")
    from tests.test_ros import _odom_bag

    b = io.read_bag(_odom_bag(tmp_path, "mcap"), "/odom")  # random, not semi-definite
    assert b.covariance is not None and b.poses.cov is None


def _nees_oracle(S, G, P):
    """The mean NEES of each block, plainly: the error of ``G = S exp(e / 2)`` from the
    matrix logarithm of the 4x4 ``S^-1 G`` (se(3): rotation vector, then V^-1 R' dp)."""
    out = []
    for s, g, c in zip(S, G, P, strict=True):
        X = np.real(scipy.linalg.logm(np.linalg.inv(np.asarray(jdq.to_matrix(s)))
                                      @ np.asarray(jdq.to_matrix(g))))  # fmt: skip
        e = np.array([X[2, 1], X[0, 2], X[1, 0], *X[:3, 3]])
        out.append([e[:3] @ np.linalg.inv(c[:3, :3]) @ e[:3], e[3:] @ np.linalg.inv(c[3:, 3:])
                    @ e[3:], e @ np.linalg.inv(c) @ e])  # fmt: skip
    return np.mean(out, 0)


def test_dqjax_eval_nees_is_the_plain_nees(tmp_path, capsys):
    G, t, _, S, cov = _smoothed(80, 6)
    io.write(tmp_path / "gt.tum", t, G)
    io.write(tmp_path / "est.tum", t, S)
    io.write_covariance(tmp_path / "est.cov.txt", t, cov.poses, increments=cov.increments)
    capsys.readouterr()
    assert cli(["eval", str(tmp_path / "est.tum"), str(tmp_path / "gt.tum"), "--nees",
                "--json"]) == 0  # fmt: skip
    got = json.loads(capsys.readouterr().out)["nees"]
    back = io.read(tmp_path / "est.tum")  # the poses as written (9 decimals)
    want = _nees_oracle(back.Q, G, back.cov)
    for k, name in enumerate(("rotation", "translation", "pose")):
        assert got["poses"][name]["mean"] == pytest.approx(want[k], rel=1e-5)
    dS = jdq.mul(jdq.conj(back.Q[:-1]), back.Q[1:])
    dG = jdq.mul(jdq.conj(G[:-1]), G[1:])
    want = _nees_oracle(np.asarray(dS), np.asarray(dG), back.cov_increments)
    for k, name in enumerate(("rotation", "translation", "pose")):
        assert got["increments"][name]["mean"] == pytest.approx(want[k], rel=1e-5)
    assert got["poses"]["pose"]["dof"] == 6 and got["increments"]["rotation"]["count"] == 79
    lo, hi = got["poses"]["pose"]["bounds"]
    assert lo < 6 < hi
    assert cli(["eval", str(tmp_path / "est.tum"), str(tmp_path / "gt.tum"), "--nees"]) == 0
    assert "increment translation" in capsys.readouterr().out
    io.write(tmp_path / "bare.tum", t, S)
    assert cli(["eval", str(tmp_path / "bare.tum"), str(tmp_path / "gt.tum"), "--nees"]) == 2
    assert "has no covariances" in capsys.readouterr().err


@pytest.mark.slow
def test_the_error_figure_draws_twice_the_covariances_rms(tmp_path):
    pytest.importorskip("matplotlib")
    from dqjax import plot

    G, t, _, S, cov = _smoothed(60, 7)
    fig = plot.errors_over_time(None, {"s": (t, S, G, cov.poses)}, None)
    (band_t,) = fig.axes[0].collections
    (band_r,) = fig.axes[1].collections
    top_t = band_t.get_paths()[0].vertices[:, 1].max()
    top_r = band_r.get_paths()[0].vertices[:, 1].max()
    two = 2 * np.sqrt(np.array([[np.trace(c[:3, :3]), np.trace(c[3:, 3:])] for c in cov.poses]))
    assert top_t == pytest.approx(two[:, 1].max(), rel=1e-9)
    assert top_r == pytest.approx(np.degrees(two[:, 0].max()), rel=1e-9)
    with pytest.raises(ValueError, match="covariances of shape"):
        plot.errors_over_time(None, {"s": (t, S, G, cov.poses[1:])}, None)
    io.write(tmp_path / "s.tum", t, S)
    io.write_covariance(tmp_path / "s.cov.txt", t, cov.poses)
    io.write(tmp_path / "g.tum", t, G)
    assert cli(["plot", str(tmp_path / "s.tum"), "--truth", str(tmp_path / "g.tum"), "-o",
                str(tmp_path / "f.png")]) == 0  # fmt: skip
    assert (tmp_path / "f_errors.png").stat().st_size > 0


def test_dqjax_smooth_writes_the_covariance_into_a_recording(tmp_path, capsys):
    """``dqjax smooth IN:TOPIC OUT.mcap --covariance``: the new topic holds the covariance
    ``smooth(..., covariance=C)`` gives, here for a window filter with its noise fitted."""
    pytest.importorskip("rosbags")
    from tests.test_ros import _odom_bag

    src = _odom_bag(tmp_path, "mcap", n=120)
    out = tmp_path / "out.mcap"
    assert cli(["smooth", f"{src}:/odom", str(out), "--covariance", "--filter", "loess",
                "--window", "9", "--quiet"]) == 0  # fmt: skip
    assert "with each pose's covariance" in capsys.readouterr().out
    b = io.read_bag(src, "/odom")
    S, cov = dqjax.smooth(b.poses.Q, dqjax.filters.Loess(9), timestamps=b.poses.t,
                          covariance=True)  # fmt: skip
    back = io.read_bag(out, "/odom/smoothed")
    assert back.msgtype == "nav_msgs/msg/Odometry"
    np.testing.assert_allclose(back.poses.cov, cov.poses, rtol=1e-6, atol=1e-15)
    assert cli(["smooth", f"{src}:/path", str(tmp_path / "p.mcap"), "--covariance"]) == 2
    assert "has no covariance" in capsys.readouterr().err


def test_the_nees_table_stays_aligned_and_kitti_matches_by_index(tmp_path, capsys):
    """``dqjax eval --nees`` of covariances a million times too small (NEES in the
    millions): every row of the table has its five columns apart, each right-aligned
    under its heading; KITTI files without times are matched by index, their NEES that of
    the same poses in TUM files with times."""
    G, t, _, S, cov = _smoothed(80, 6)
    io.write(tmp_path / "gt.tum", t, G)
    io.write(tmp_path / "est.tum", t, S)
    io.write_covariance(tmp_path / "est.cov.txt", t, cov.poses * 1e-6,
                        increments=cov.increments * 1e-6)  # fmt: skip
    capsys.readouterr()
    assert cli(["eval", str(tmp_path / "est.tum"), str(tmp_path / "gt.tum"), "--nees"]) == 0
    out = capsys.readouterr().out.splitlines()
    head = next(i for i, line in enumerate(out) if line.strip().startswith("dof"))
    rows = out[head + 1 : head + 7]
    means = []
    for line in rows:
        cells = [c for c in line.split("  ") if c.strip()]
        assert len(cells) == 5, line
        ends = [line.index(c) + len(c) for c in cells[1:]]
        assert ends == [out[head].index(h) + len(h) for h in
                        ("dof", "mean", "bounds of the mean", "inside 95 %")], line  # fmt: skip
        means.append(float(cells[2]))
    assert max(means) > 1e5
    io.write(tmp_path / "gt.txt", None, G, "kitti")
    io.write(tmp_path / "est.txt", None, S, "kitti")
    got = {}
    for est, gt, times in (("est.tum", "gt.tum", t), ("est.txt", "gt.txt", np.arange(len(t)))):
        # est.tum's and est.txt's covariances alike are est.cov.txt: by time, then by index
        io.write_covariance(tmp_path / "est.cov.txt", np.asarray(times, float), cov.poses,
                            increments=cov.increments, overwrite=True)  # fmt: skip
        capsys.readouterr()
        assert cli(["eval", str(tmp_path / est), str(tmp_path / gt), "--nees", "--json"]) == 0
        got[est] = json.loads(capsys.readouterr().out)["nees"]
    for what in ("poses", "increments"):
        for name in ("rotation", "translation", "pose"):
            a, b = got["est.tum"][what][name]["mean"], got["est.txt"][what][name]["mean"]
            assert a == pytest.approx(b, rel=1e-4), (what, name)


def test_the_command_line_takes_the_poses_noise(tmp_path, capsys):
    """``dqjax smooth --covariance --noise RX RY RZ TX TY TZ``: the covariances written are
    those of ``smooth(..., covariance=diag(sigma^2))`` (the Python call, as the library's
    message names it); ``--noise`` alone, or a negative deviation, is refused; the library's
    advice for keyframes reads in the command line's flags."""
    from dqjax.cli import _one_line

    G, t, Q, _, _ = _smoothed(80, 6)
    io.write(tmp_path / "est.tum", t, Q)
    sig = [0.01, 0.01, 0.02, 0.03, 0.03, 0.05]
    capsys.readouterr()
    args = ["smooth", str(tmp_path / "est.tum"), str(tmp_path / "out.tum"), "--quiet"]
    assert cli([*args, "--covariance", "--noise", *map(str, sig)]) == 0
    back = io.read(tmp_path / "out.tum")
    Qin = io.read(tmp_path / "est.tum")
    _, want = dqjax.smooth(Qin.Q, timestamps=Qin.t, covariance=np.diag(np.square(sig)))
    np.testing.assert_allclose(back.cov, want.poses, rtol=1e-6, atol=1e-15)
    for extra, msg in (
        (["--noise", *map(str, sig)], "--noise is the poses' noise of"),
        (["--covariance", "--noise", "-1", *map(str, sig[1:])], "0 or more"),
    ):
        capsys.readouterr()
        assert cli([*args[:2], str(tmp_path / "o2.tum"), *extra]) == 2
        assert msg in capsys.readouterr().err
    e = ValueError("smooth: covariance=True: no noise model of the rotation could be fitted to "
                   "trajectory 0's increments (x); pass the poses' noise covariance instead "
                   "(covariance=<a (6, 6) array>)")  # fmt: skip
    line = _one_line(e)
    assert line.startswith("--covariance: no noise model") and "(--noise RX RY RZ TX TY TZ)" in line


def test_a_block_left_alone_keeps_the_inputs_covariance(tmp_path, capsys):
    """``dqjax smooth --covariance`` of a file with its own covariances beside it: where
    the default leaves the rotation as it is (exact) and smooths the noisy translation, the
    rotation's variances written are the input's, the translation's the smoother's, their
    cross terms 0; where it leaves both (an exact screw motion), the input's covariances
    whole, the increments' too (it wrote its own noise model's over AMCL's, 13x smaller)."""
    n = 150
    rng = np.random.default_rng(3)
    twist = np.array([0.01, 0.0, 0.02, 0.05, 0.0, 0.01])
    exact = np.asarray(jdq.exp(np.arange(n)[:, None] * twist))
    t = 100.0 + 0.05 * np.arange(n)
    C = np.diag([1e-4, 2e-4, 3e-4, 0.1, 0.2, 0.3]) + 1e-5 * (np.ones((6, 6)) - np.eye(6))
    Cs = np.broadcast_to(C, (n, 6, 6))
    Ci = np.broadcast_to(2 * C, (n - 1, 6, 6))
    r, p = io.common.rt_from_dq(exact)
    noisy = io.common.dq_from_rt(r, p + rng.normal(size=(n, 3)) * 0.01)  # the rotation exact
    for name, Q in (("half", noisy), ("both", exact)):
        io.write(tmp_path / f"{name}.tum", t, Q)
        io.write_covariance(tmp_path / f"{name}.cov.txt", t, Cs, increments=Ci)
        capsys.readouterr()
        assert cli(["smooth", str(tmp_path / f"{name}.tum"), str(tmp_path / f"{name}_out.tum"),
                    "--covariance", "--quiet"]) == 0  # fmt: skip
        said = capsys.readouterr().out
        got = io.read_covariance(tmp_path / f"{name}_out.cov.txt", n)
        if name == "both":
            assert "left the" in said
            np.testing.assert_allclose(got[1], Cs, rtol=1e-6)
            np.testing.assert_allclose(got[2], Ci, rtol=1e-6)
            continue
        assert "rotation: left as it is" in said and "translation: smoothed" in said, said
        np.testing.assert_allclose(got[1][:, :3, :3], Cs[:, :3, :3], rtol=1e-6)
        assert np.all(got[1][:, :3, 3:] == 0) and np.all(got[1][:, 3:, :3] == 0)
        _, own = dqjax.smooth(io.read(tmp_path / "half.tum").Q, timestamps=t, covariance=True)
        np.testing.assert_allclose(got[1][:, 3:, 3:], own.poses[:, 3:, 3:], rtol=1e-5)
