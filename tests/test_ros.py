"""Robot recordings: bags the tests write themselves with ``rosbags``' writers (ROS 1, ROS 2
SQLite3, ROS 2 MCAP) from known poses, read back exactly; the ``/tf`` chain against the
transforms composed by hand; smoothed topics written to new bags and read back, every input
message copied byte for byte; the command line on bags (``smooth``, ``eval``, ``plot``,
``topics``); the errors; the real recordings in ``../shared/data/ros`` when they are
there."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import dqjax
from dqjax import filters, io
from dqjax.cli import main
from dqjax.tools.io import ros
from tests.data import data_file, needs_data

pytest.importorskip("rosbags")
from rosbags.rosbag1 import Writer as Writer1  # noqa: E402
from rosbags.rosbag2 import StoragePlugin  # noqa: E402
from rosbags.rosbag2 import Writer as Writer2  # noqa: E402
from rosbags.typesys import Stores, get_types_from_msg, get_typestore  # noqa: E402

N = 40
STORAGES = ["ros1", "sqlite3", "mcap"]


def _poses(rng, n=N):
    """Known poses: stamps (integer ns, one not on a whole microsecond), rotations (wxyz),
    translations, covariances."""
    ns = 1_700_000_000_000_000_000 + np.cumsum(rng.integers(30_000_000, 40_000_000, n))
    ns[3] += 7  # nanoseconds survive
    r = Rotation.random(n, random_state=rng.integers(1 << 30)).as_quat()[:, [3, 0, 1, 2]]
    t = rng.normal(size=(n, 3)) * 10
    cov = rng.normal(size=(n, 6, 6))
    return ns.astype(np.int64), r, t, cov


class _Msgs:
    """Messages of one type store."""

    def __init__(self, store: str):
        self.ts = get_typestore(Stores.ROS1_NOETIC if store == "ros1" else Stores.ROS2_HUMBLE)
        if store == "ros1":  # (rosbags' Noetic store has no tf2_msgs)
            tf = get_types_from_msg("geometry_msgs/TransformStamped[] transforms",
                                    "tf2_msgs/msg/TFMessage")  # fmt: skip
            self.ts.register(tf)
        self.T = self.ts.types
        self.ros1 = store == "ros1"

    def header(self, ns, frame):
        stamp = self.T["builtin_interfaces/msg/Time"](sec=int(ns // 10**9), nanosec=int(ns % 10**9))
        if self.ros1:
            return self.T["std_msgs/msg/Header"](seq=0, stamp=stamp, frame_id=frame)
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame)

    def pose(self, r, t):
        P, Q = self.T["geometry_msgs/msg/Point"], self.T["geometry_msgs/msg/Quaternion"]
        return self.T["geometry_msgs/msg/Pose"](
            position=P(x=t[0], y=t[1], z=t[2]), orientation=Q(w=r[0], x=r[1], y=r[2], z=r[3])
        )

    def transform(self, r, t):
        V, Q = self.T["geometry_msgs/msg/Vector3"], self.T["geometry_msgs/msg/Quaternion"]
        return self.T["geometry_msgs/msg/Transform"](
            translation=V(x=t[0], y=t[1], z=t[2]), rotation=Q(w=r[0], x=r[1], y=r[2], z=r[3])
        )

    def make(self, kind, ns, r, t, cov):
        T, h = self.T, self.header(ns, "map")
        if kind == "PoseStamped":
            return T["geometry_msgs/msg/PoseStamped"](header=h, pose=self.pose(r, t))
        if kind == "PoseWithCovarianceStamped":
            pc = T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(r, t),
                                                           covariance=cov.ravel())  # fmt: skip
            return T["geometry_msgs/msg/PoseWithCovarianceStamped"](header=h, pose=pc)
        if kind == "TransformStamped":
            return T["geometry_msgs/msg/TransformStamped"](
                header=h, child_frame_id="base", transform=self.transform(r, t)
            )
        if kind == "Odometry":
            pc = T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(r, t),
                                                           covariance=cov.ravel())  # fmt: skip
            V = T["geometry_msgs/msg/Vector3"]
            tw = T["geometry_msgs/msg/Twist"](linear=V(x=0.0, y=0.0, z=0.0),
                                              angular=V(x=0.0, y=0.0, z=0.0))  # fmt: skip
            twc = T["geometry_msgs/msg/TwistWithCovariance"](twist=tw, covariance=np.zeros(36))
            return T["nav_msgs/msg/Odometry"](header=h, child_frame_id="base", pose=pc, twist=twc)
        raise AssertionError(kind)

    def serialize(self, msg, msgtype):
        if self.ros1:
            return self.ts.serialize_ros1(msg, msgtype)
        return self.ts.serialize_cdr(msg, msgtype)


def _write(path: Path, store: str, topics: dict):
    """A bag at ``path`` with ``topics``: ``{name: (msgtype, [(record_ns, msg), ...])}``."""
    m = _Msgs(store)
    if store == "ros1":
        w = Writer1(path)
    else:
        plugin = StoragePlugin.MCAP if store == "mcap" else StoragePlugin.SQLITE3
        w = Writer2(path, version=9, storage_plugin=plugin)
    with w:
        for name, (msgtype, msgs) in topics.items():
            c = w.add_connection(name, msgtype, typestore=m.ts)
            for rec, msg in msgs:
                w.write(c, int(rec), m.serialize(msg, msgtype))
    return path


KINDS = {
    "PoseStamped": "geometry_msgs/msg/PoseStamped",
    "PoseWithCovarianceStamped": "geometry_msgs/msg/PoseWithCovarianceStamped",
    "TransformStamped": "geometry_msgs/msg/TransformStamped",
    "Odometry": "nav_msgs/msg/Odometry",
}


@pytest.mark.parametrize("store", STORAGES)
def test_every_pose_type_reads_back_exactly(tmp_path, store):
    """Each message type written to each storage and read back: stamps exact in
    nanoseconds (header stamps, or the recording times), poses within float64 rounding of
    the same poses from rotations and translations, frames and covariance kept."""
    rng = np.random.default_rng(1)
    ns, r, t, cov = _poses(rng)
    m = _Msgs(store)
    rec = ns + 5_000  # recording times: after the stamps
    topics = {f"/{k.lower()}": (mt, [(rec[i], m.make(k, ns[i], r[i], t[i], cov[i]))
                                    for i in range(N)]) for k, mt in KINDS.items()}  # fmt: skip
    path = _write(tmp_path / ("run.bag" if store == "ros1" else "run"), store, topics)
    want = io.common.dq_from_rt(r, t)
    for k, mt in KINDS.items():
        b = ros.read_bag(path, f"/{k.lower()}")
        assert b.msgtype == mt and b.frame_id == "map"
        assert b.child_frame_id == ("base" if k in ("TransformStamped", "Odometry") else "")
        assert b.poses.stamps == tuple(str(x) for x in ns)
        np.testing.assert_array_equal(b.poses.t, ns.astype(np.float64) / 1e9)
        np.testing.assert_allclose(b.poses.Q, want, atol=1e-12)
        if k in ("PoseWithCovarianceStamped", "Odometry"):
            np.testing.assert_array_equal(b.covariance, cov)
        else:
            assert b.covariance is None
        again = ros.read_bag(path, f"/{k.lower()}", stamps="recorded")
        assert again.poses.stamps == tuple(str(x) for x in rec)
    names = [x.name for x in ros.topics(path)[0]]
    assert names == sorted(f"/{k.lower()}" for k in KINDS)
    if store == "mcap":  # the storage file itself, as a standalone MCAP file
        (mcap,) = path.glob("*.mcap")
        np.testing.assert_array_equal(ros.read_bag(mcap, "/posestamped").poses.Q,
                                      ros.read_bag(path, "/posestamped").poses.Q)  # fmt: skip


@pytest.mark.parametrize("store", STORAGES)
def test_topics_come_from_a_ros1_bags_index(tmp_path, store, monkeypatch):
    """``topics`` gives each topic's count, first and last recording time and rate (the
    oracle: the times written); on a ROS 1 bag from its index alone, with reading a message
    made to fail (issue 56: 4.9 s on a 3.7 MB bag when it read every message)."""
    m, rng = _Msgs(store), np.random.default_rng(5)
    rec = {}
    for name, n in (("/a", 30), ("/b", 7)):
        rec[name] = 1_700_000_000_000_000_000 + np.cumsum(rng.integers(10**7, 5 * 10**7, n))
    topics = {name: ("geometry_msgs/msg/PoseStamped",
                     [(int(x), m.make("PoseStamped", int(x), np.array([1.0, 0, 0, 0]),
                                      np.zeros(3), None)) for x in ns])
              for name, ns in rec.items()}  # fmt: skip
    path = _write(tmp_path / ("r.bag" if store == "ros1" else "r"), store, topics)
    if store == "ros1":
        import rosbags.rosbag1

        def unread(*a, **k):
            raise AssertionError("a message was read")

        monkeypatch.setattr(rosbags.rosbag1.Reader, "messages", unread)
    got, links = ros.topics(path)
    assert links == []
    for x, (name, ns) in zip(got, rec.items(), strict=True):
        assert (x.name, x.msgtype, x.count) == (name, "geometry_msgs/msg/PoseStamped", len(ns))
        assert (x.start, x.end) == (ns[0] / 1e9, ns[-1] / 1e9)
        assert x.rate == pytest.approx((len(ns) - 1) / ((ns[-1] - ns[0]) / 1e9), rel=1e-12)


@pytest.mark.parametrize("store", ["ros1", "mcap"])
def test_frames_that_change_between_messages(tmp_path, store):
    """Messages of one topic whose frame names change length from one to the next (so that
    the pose lies elsewhere in each): read back exactly, and written back exactly."""
    rng = np.random.default_rng(6)
    ns, r, t, cov = _poses(rng, 12)
    m = _Msgs(store)
    names = ["map", "a_much_longer_frame_name", "", "map", "map", "x"] * 2
    msgs = []
    for i in range(12):
        msg = m.make("Odometry", ns[i], r[i], t[i], cov[i])
        msg.header.frame_id, msg.child_frame_id = names[i], names[-1 - i]
        msgs.append((ns[i], msg))
    path = _write(tmp_path / ("run.bag" if store == "ros1" else "run"), store,
                  {"/odom": ("nav_msgs/msg/Odometry", msgs)})  # fmt: skip
    b = ros.read_bag(path, "/odom")
    np.testing.assert_allclose(b.poses.Q, io.common.dq_from_rt(r, t), atol=1e-12, rtol=0)
    assert b.poses.stamps == tuple(str(x) for x in ns)
    np.testing.assert_array_equal(b.covariance, cov)
    Q2 = io.common.dq_from_rt(r[::-1], t[::-1])
    dst = tmp_path / ("o.bag" if store == "ros1" else "o")
    ros.write_bag(path, dst, "/odom", Q2)
    back = ros.read_bag(dst, "/odom/smoothed")
    np.testing.assert_allclose(_signed(back.poses.Q, Q2), Q2, atol=1e-12, rtol=0)
    np.testing.assert_array_equal(back.covariance, cov)
    from rosbags.highlevel import AnyReader

    with AnyReader([dst]) as rd:
        got = [(rd.deserialize(raw, c.msgtype).header.frame_id,
                rd.deserialize(raw, c.msgtype).child_frame_id)
               for c, _, raw in rd.messages() if c.topic == "/odom/smoothed"]  # fmt: skip
    assert got == [(names[i], names[-1 - i]) for i in range(12)]


@pytest.mark.parametrize("store", ["sqlite3", "mcap"])
def test_path_message_and_tf_chain(tmp_path, store):
    """``nav_msgs/Path``: the poses of the last message (or a chosen one). ``/tf:A.C``: the
    chain ``A -> B`` (dynamic, on ``/tf``) then ``B -> C`` (``/tf_static``), and its reverse,
    against the 4x4 matrices composed by hand."""
    rng = np.random.default_rng(2)
    ns, r, t, cov = _poses(rng)
    m = _Msgs(store)
    T = m.T

    def path_msg(k, sl):
        ps = [T["geometry_msgs/msg/PoseStamped"](header=m.header(ns[i], "map"),
                                                 pose=m.pose(r[i], t[i])) for i in sl]  # fmt: skip
        return T["nav_msgs/msg/Path"](header=m.header(ns[k], "map"), poses=ps)

    def tf(i, parent, child, rr, tt):
        tr = T["geometry_msgs/msg/TransformStamped"](header=m.header(ns[i], parent),
                                                     child_frame_id=child,
                                                     transform=m.transform(rr, tt))  # fmt: skip
        return T["tf2_msgs/msg/TFMessage"](transforms=[tr])

    rs, ts_ = np.array([0.9, 0.1, -0.3, 0.2]), np.array([0.1, 0.0, 0.25])
    rs = rs / np.linalg.norm(rs)
    topics = {
        "/path": (
            "nav_msgs/msg/Path",
            [(ns[5], path_msg(5, range(5))), (ns[9], path_msg(9, range(3, 10)))],
        ),  # fmt: skip
        "/tf": (
            "tf2_msgs/msg/TFMessage",
            [(ns[i], tf(i, "odom", "foot", r[i], t[i])) for i in range(N)],
        ),  # fmt: skip
        "/tf_static": ("tf2_msgs/msg/TFMessage", [(ns[0], tf(0, "foot", "base", rs, ts_))]),
    }
    path = _write(tmp_path / ("run.bag" if store == "ros1" else "run"), store, topics)
    last = ros.read_bag(path, "/path")
    np.testing.assert_allclose(last.poses.Q, io.common.dq_from_rt(r[3:10], t[3:10]), atol=1e-12)
    first = ros.read_bag(path, "/path", message=0)
    np.testing.assert_allclose(first.poses.Q, io.common.dq_from_rt(r[:5], t[:5]), atol=1e-12)

    def mat(rr, tt):
        M = np.eye(4)
        M[:3, :3] = Rotation.from_quat(np.asarray(rr)[[1, 2, 3, 0]]).as_matrix()
        M[:3, 3] = tt
        return M

    chain = ros.read_bag(path, "/tf:odom.base")
    assert chain.poses.stamps == tuple(str(x) for x in ns)
    want = np.stack([mat(r[i], t[i]) @ mat(rs, ts_) for i in range(N)])
    got = np.stack([_mat(q) for q in chain.poses.Q])
    np.testing.assert_allclose(got, want, atol=1e-12)
    back = ros.read_bag(path, "/tf:base.odom")
    got = np.stack([_mat(q) for q in back.poses.Q])
    np.testing.assert_allclose(got, np.linalg.inv(want), atol=1e-12)
    assert [x for x in ros.topics(path)[1] if x[0] == "foot"] == [("foot", "base", True)]


def _mat(Q):
    """4x4 of one pose ``(8,)`` (scipy)."""
    r, tr = io.common.rt_from_dq(Q[None])
    M = np.eye(4)
    M[:3, :3] = Rotation.from_quat(r[0][[1, 2, 3, 0]]).as_matrix()
    M[:3, 3] = tr[0]
    return M


def test_bad_input_names_the_problem(tmp_path):
    """Unknown topic: the topics there are; an unsupported type: the supported ones; a
    broken chain: the frames found; decreasing stamps: the message; a corrupt or missing
    bag: one clear error."""
    rng = np.random.default_rng(3)
    ns, r, t, cov = _poses(rng, 10)
    m = _Msgs("sqlite3")
    S = m.T["std_msgs/msg/String"]
    order = [0, 1, 2, 4, 3, 5, 6, 7, 8, 9]
    topics = {
        "/pose": ("geometry_msgs/msg/PoseStamped",
                  [(ns[k], m.make("PoseStamped", ns[i], r[i], t[i], cov[i]))
                   for k, i in enumerate(order)]),
        "/chat": ("std_msgs/msg/String", [(ns[0], S(data="hi"))]),
    }  # fmt: skip
    path = _write(tmp_path / "run", "sqlite3", topics)
    with pytest.raises(ValueError, match=r"no topic '/odom'; the topics are: /chat, /pose"):
        ros.read_bag(path, "/odom")
    with pytest.raises(ValueError, match=r"std_msgs/msg/String.*supported: geometry_msgs"):
        ros.read_bag(path, "/chat")
    with pytest.raises(ValueError, match=r"no /tf chain from 'a' to 'b'; the frames are: $"):
        ros.read_bag(path, "/tf:a.b")
    with pytest.raises(io.FormatError, match=r"/pose message 4: timestamp .* before"):
        ros.read_bag(path, "/pose")
    with pytest.raises(ValueError, match="stamps must be"):
        ros.read_bag(path, "/pose", stamps="wall")
    bad = tmp_path / "broken.bag"
    bad.write_bytes(b"#ROSBAG V2.0\n" + b"\x00" * 50)
    with pytest.raises(io.FormatError, match="not a readable ROS bag"):
        ros.read_bag(bad, "/pose")
    with pytest.raises(FileNotFoundError, match=r"no such file or folder \(a recording"):
        ros.read_bag(tmp_path / "none.bag", "/pose")


@needs_data
def test_real_recordings():
    """The recordings in ``../shared/data/ros``: ``/odom`` and ``/amcl_pose`` of the
    TurtleBot's MCAP file with their counts, frames and header stamps (decoded here by hand
    from the raw messages); ``/tf:odom.base_link`` of the SQLite3 bag against ``odom ->
    base_footprint`` and ``base_footprint -> base_link`` composed by hand."""
    from rosbags.highlevel import AnyReader

    mcap = data_file("ros/nav2_turtlebot.mcap")
    odom = ros.read_bag(mcap, "/odom")
    amcl = ros.read_bag(mcap, "/amcl_pose")
    assert len(odom.poses.Q) == 2639 and len(amcl.poses.Q) == 135
    assert (odom.frame_id, odom.child_frame_id) == ("odom", "base_link")
    with AnyReader([mcap]) as rd:
        (c,) = [c for c in rd.connections if c.topic == "/odom"]
        first = [rd.deserialize(raw, c.msgtype) for _, _, raw in rd.messages(connections=[c])][0]
    s = first.header.stamp
    assert odom.poses.stamps[0] == str(s.sec * 10**9 + s.nanosec)
    p = first.pose.pose.position
    np.testing.assert_allclose(io.common.rt_from_dq(odom.poses.Q[:1])[1][0], [p.x, p.y, p.z],
                               atol=1e-12)  # fmt: skip
    bag = data_file("ros/tf_example")
    chain = ros.read_bag(bag, "/tf:odom.base_link")
    links: dict = {}
    with AnyReader([bag]) as rd:
        for c, _, raw in rd.messages():
            for tr in rd.deserialize(raw, c.msgtype).transforms:
                st = tr.header.stamp.sec * 10**9 + tr.header.stamp.nanosec
                q, v = tr.transform.rotation, tr.transform.translation
                links.setdefault((tr.header.frame_id, tr.child_frame_id), []).append(
                    (st, [q.x, q.y, q.z, q.w], [v.x, v.y, v.z])
                )
    assert set(links) == {("odom", "base_footprint"), ("base_footprint", "base_link")}
    ((_, qs, vs),) = links[("base_footprint", "base_link")]
    S = np.eye(4)
    S[:3, :3], S[:3, 3] = Rotation.from_quat(qs).as_matrix(), vs
    dyn = links[("odom", "base_footprint")]
    assert len(chain.poses.Q) == len({x[0] for x in dyn}) == 517
    for k, (st, q, v) in enumerate(sorted(dyn)[:50]):
        D = np.eye(4)
        D[:3, :3], D[:3, 3] = Rotation.from_quat(q).as_matrix(), v
        np.testing.assert_allclose(_mat(chain.poses.Q[k]), D @ S, atol=1e-9)
        assert chain.poses.stamps[k] == str(st)


def _odom_bag(tmp_path, store, n=N):
    """A bag with ``/odom`` (``Odometry``), a chain ``odom -> foot`` on ``/tf`` and
    ``foot -> base`` on ``/tf_static``, ``/chat`` (a ``String``) and a two-message
    ``/path``: known poses, recording times after the stamps."""
    rng = np.random.default_rng(5)
    ns, r, t, cov = _poses(rng, n)
    t = np.cumsum(rng.normal(size=(n, 3)) * 0.05, axis=0)  # a walk, worth smoothing
    m = _Msgs(store)
    T = m.T
    rec = ns + 1_000

    def tf(i, parent, child, rr, tt):
        tr = T["geometry_msgs/msg/TransformStamped"](header=m.header(ns[i], parent),
                                                     child_frame_id=child,
                                                     transform=m.transform(rr, tt))  # fmt: skip
        return T["tf2_msgs/msg/TFMessage"](transforms=[tr])

    def path_msg(k, sl):
        ps = [T["geometry_msgs/msg/PoseStamped"](header=m.header(ns[i], "map"),
                                                 pose=m.pose(r[i], t[i])) for i in sl]  # fmt: skip
        return T["nav_msgs/msg/Path"](header=m.header(ns[k], "map"), poses=ps)

    topics = {
        "/odom": ("nav_msgs/msg/Odometry",
                  [(rec[i], m.make("Odometry", ns[i], r[i], t[i], cov[i])) for i in range(n)]),
        "/tf": ("tf2_msgs/msg/TFMessage",
                [(rec[i], tf(i, "odom", "foot", r[i], t[i])) for i in range(n)]),
        "/tf_static": ("tf2_msgs/msg/TFMessage",
                       [(rec[0], tf(0, "foot", "base", r[0], t[0] * 0 + 0.1))]),
        "/chat": ("std_msgs/msg/String", [(rec[2], T["std_msgs/msg/String"](data="hi"))]),
        "/path": ("nav_msgs/msg/Path",
                  [(rec[9], path_msg(9, range(10))), (rec[-1], path_msg(n - 1, range(n)))]),
    }  # fmt: skip
    return _write(tmp_path / ("run.bag" if store == "ros1" else "run"), store, topics)


def _signed(Q, like):
    """``Q`` with each pose's sign that of ``like`` (a pose and its negative are one)."""
    return Q * np.where(np.sum(Q * like, axis=-1, keepdims=True) < 0, -1.0, 1.0)


def _raw(path):
    """Every message of a recording: ``{topic: [(recording ns, bytes), ...]}``, and each
    topic's type."""
    from rosbags.highlevel import AnyReader

    out: dict = {}
    with AnyReader([Path(path)]) as rd:
        types = {c.topic: c.msgtype for c in rd.connections}
        for c, rec, raw in rd.messages():
            out.setdefault(c.topic, []).append((rec, bytes(raw)))
    return out, types


OUTPUTS = [("ros1", "out.bag"), ("sqlite3", "out"), ("mcap", "out"), ("mcap", "out.mcap"),
           ("sqlite3", "out.mcap")]  # fmt: skip


@pytest.mark.parametrize("store,name", OUTPUTS, ids=["-".join(x) for x in OUTPUTS])
def test_smoothed_topic_written_to_a_new_bag(tmp_path, store, name):
    """``write_bag``: every input message copied byte for byte at its recording time; the
    new topic of the input's type, each message its input's header, frames, covariance and
    twist with the pose replaced; read back equal to ``dqjax.smooth`` of the same poses
    within 1e-12 (float64). The kind follows the input (ROS 1 to ``.bag``; ROS 2 to a
    folder of the input's storage, or a standalone ``.mcap`` file)."""
    src = _odom_bag(tmp_path, store)
    b = ros.read_bag(src, "/odom")
    Qs = np.asarray(dqjax.smooth(b.poses.Q, filters.Loess(9), timestamps=b.poses.t))
    assert Qs.dtype == np.float64
    assert np.abs(Qs - b.poses.Q).max() > 1e-3  # a real change
    dst = tmp_path / name
    assert ros.write_bag(src, dst, "/odom", Qs) == "/odom/smoothed"
    assert dst.is_file() == name.endswith((".bag", ".mcap"))
    if not name.endswith(".mcap") and store != "ros1":  # the input's storage
        assert [p.suffix for p in dst.iterdir() if p.suffix != ".yaml"] == [
            ".db3" if store == "sqlite3" else ".mcap"
        ]
    back = ros.read_bag(dst, "/odom/smoothed")
    np.testing.assert_allclose(_signed(back.poses.Q, Qs), Qs, atol=1e-12, rtol=0)
    assert back.poses.stamps == b.poses.stamps
    assert (back.msgtype, back.frame_id, back.child_frame_id) == (b.msgtype, "map", "base")
    np.testing.assert_array_equal(back.covariance, b.covariance)
    np.testing.assert_array_equal(back.recorded, b.recorded)
    before, types0 = _raw(src)
    after, types1 = _raw(dst)
    assert types1 == {**types0, "/odom/smoothed": types0["/odom"]}
    for topic, msgs in before.items():
        assert after[topic] == msgs, topic
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted({src.name, name})  # no leftovers


@pytest.mark.parametrize("store", ["ros1", "mcap"])
def test_chain_and_path_written_to_a_new_bag(tmp_path, store):
    """A ``/tf`` chain becomes ``TransformStamped`` messages on ``/tf_smoothed/P/C`` at the
    stamps and recording times of its dynamic link; a ``Path`` message (the first, here)
    gets its poses replaced and the other message stays as it was."""
    src = _odom_bag(tmp_path, store)
    ext = ".bag" if store == "ros1" else ".mcap"
    chain = ros.read_bag(src, "/tf:odom.base")
    Qs = np.asarray(dqjax.smooth(chain.poses.Q, filters.Loess(7)))
    assert ros.write_bag(src, tmp_path / f"c{ext}", "/tf:odom.base", Qs) == "/tf_smoothed/odom/base"
    back = ros.read_bag(tmp_path / f"c{ext}", "/tf_smoothed/odom/base")
    assert back.msgtype == "geometry_msgs/msg/TransformStamped"
    assert (back.frame_id, back.child_frame_id) == ("odom", "base")
    assert back.poses.stamps == chain.poses.stamps
    np.testing.assert_array_equal(back.recorded, chain.recorded)
    np.testing.assert_allclose(_signed(back.poses.Q, Qs), Qs, atol=1e-12, rtol=0)
    first = ros.read_bag(src, "/path", message=0)
    Qp = np.asarray(dqjax.smooth(first.poses.Q, filters.Loess(5)))
    new = ros.write_bag(src, tmp_path / f"p{ext}", "/path", Qp, message=0, out_topic="/p2")
    assert new == "/p2"
    got = ros.read_bag(tmp_path / f"p{ext}", "/p2").poses.Q
    np.testing.assert_allclose(_signed(got, Qp), Qp, atol=1e-12, rtol=0)
    assert len(_raw(tmp_path / f"p{ext}")[0]["/p2"]) == 1


def test_write_bag_refuses_bad_output(tmp_path):
    """An existing output (without ``overwrite``), the input itself, an output topic that
    exists, a kind the input cannot become, poses of the wrong shape, a corrupt input:
    each a clear error, and no file left behind; ``overwrite`` replaces a folder whole."""
    src = _odom_bag(tmp_path, "sqlite3")
    Q = ros.read_bag(src, "/odom").poses.Q
    with pytest.raises(ValueError, match="is the input"):
        ros.write_bag(src, src, "/odom", Q, overwrite=True)
    with pytest.raises(ValueError, match="has a topic '/chat' already"):
        ros.write_bag(src, tmp_path / "o", "/odom", Q, out_topic="/chat")
    with pytest.raises(ValueError, match="is a ROS 2 recording: write a ROS 2 bag folder"):
        ros.write_bag(src, tmp_path / "o.bag", "/odom", Q)
    with pytest.raises(ValueError, match=r"Q must be \(40, 8\) like '/odom''s poses"):
        ros.write_bag(src, tmp_path / "o", "/odom", Q[:-1])
    with pytest.raises(ValueError, match=r"Q must be finite poses \(N, 8\)"):
        ros.write_bag(src, tmp_path / "o", "/odom", Q * np.nan)
    bad = _odom_bag(tmp_path, "ros1")  # a ROS 1 bag cut off half way
    bad.write_bytes(bad.read_bytes()[: bad.stat().st_size // 2])
    with pytest.raises(io.FormatError, match="not a readable ROS bag"):
        ros.write_bag(bad, tmp_path / "o.bag", "/odom", Q)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "run.bag"]
    ros.write_bag(src, tmp_path / "o", "/odom", Q)
    with pytest.raises(FileExistsError, match="exists"):
        ros.write_bag(src, tmp_path / "o", "/odom", Q)
    ros.write_bag(src, tmp_path / "o", "/odom", Q, out_topic="/again", overwrite=True)
    assert "/odom/smoothed" not in _raw(tmp_path / "o")[0] and "/again" in _raw(tmp_path / "o")[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o", "run", "run.bag"]


def test_command_line_on_bags(tmp_path, capsys):
    """``dqjax smooth BAG --topic T -o OUT`` (a bag, or a TUM file), ``FILE:T`` on ``eval``
    and ``plot`` (two topics of one bag), ``dqjax topics``, and one-line errors."""
    src = _odom_bag(tmp_path, "mcap")
    out = tmp_path / "out.mcap"
    argv = ["smooth", str(src), "--topic", "/odom", "-o", str(out), "--filter", "loess",
            "--window", "9", "--quiet"]  # fmt: skip
    assert main(argv) == 0
    b = ros.read_bag(src, "/odom")
    want = np.asarray(dqjax.smooth(b.poses.Q.astype(np.float32), filters.Loess(9),
                                   timestamps=b.poses.t))  # fmt: skip
    got = ros.read_bag(out, "/odom/smoothed").poses.Q
    np.testing.assert_allclose(_signed(got, want), want, atol=1e-6, rtol=0)
    assert main(["smooth", f"{src}:/odom", str(tmp_path / "o.tum"), "--quiet"]) == 0
    tum = io.read_tum(tmp_path / "o.tum")
    np.testing.assert_allclose(tum.t, b.poses.t, atol=1e-9, rtol=0)
    assert main(["smooth", str(src), "--topic", "/tf:odom.base", str(tmp_path / "c.csv")]) == 0
    assert io.read(tmp_path / "c.csv").format == "csv"
    capsys.readouterr()
    assert main(["eval", f"{out}:/odom/smoothed", str(src), "--truth-topic", "/odom",
                 "--json"]) == 0  # fmt: skip
    r = json.loads(capsys.readouterr().out)
    assert r["matched"] == N and r["ate_t"]["rmse"] > 0
    assert main(["plot", f"{out}:/odom/smoothed", "--truth", f"{src}:/odom", "-o",
                 str(tmp_path / "f.png")]) == 0  # fmt: skip
    assert (tmp_path / "f_errors.png").exists()
    capsys.readouterr()
    assert main(["topics", str(out)]) == 0
    text = capsys.readouterr().out
    assert "* /odom/smoothed  nav_msgs/msg/Odometry" in text and "odom -> foot" in text
    assert "foot -> base  (static)" in text
    for argv, msg in [
        (["smooth", str(src), str(tmp_path / "x.tum")], "name the topic .* /odom \\(nav_msgs"),
        (["smooth", f"{src}:/odom", str(tmp_path / "x.bag")], "write a ROS 2 bag folder"),
        (["smooth", f"{src}:/nope", str(tmp_path / "y")], "no topic '/nope'; the topics"),
        (["eval", str(tmp_path / "o.tum"), str(src)], "name the topic"),
        (["smooth", str(tmp_path / "o.tum"), "--topic", "/odom", str(tmp_path / "z.tum")],
         "a topic .* is for ROS bags"),
        (["smooth", f"{src}:/odom", str(tmp_path / "z"), "--at", str(tmp_path / "o.tum")],
         "--at and --out-format write a trajectory file"),
    ]:  # fmt: skip
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and re.search(msg, err), (argv, err)
    assert not (tmp_path / "x.bag").exists() and not (tmp_path / "y").exists()


def test_a_topic_without_a_leading_slash(tmp_path, capsys):
    """``FILE:T`` for any topic name, as evo's example bag has (``groundtruth``,
    ``ORB-SLAM``): the file is the longest prefix before a colon that exists."""
    rng = np.random.default_rng(8)
    ns, r, t, cov = _poses(rng)
    m = _Msgs("ros1")
    msgs = [(ns[i], m.make("PoseStamped", ns[i], r[i], t[i], cov[i])) for i in range(N)]
    kind = KINDS["PoseStamped"]
    bag = _write(
        tmp_path / "slam.bag", "ros1", {"groundtruth": (kind, msgs), "ORB-SLAM": (kind, msgs)}
    )
    capsys.readouterr()
    assert main(["eval", f"{bag}:ORB-SLAM", f"{bag}:groundtruth", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["matched"] == N and r["ate_t"]["rmse"] < 1e-9


@needs_data
def test_the_default_on_the_real_recordings_runs_and_says_what_it_chose(tmp_path, capsys):
    """``dqjax smooth`` with the default on the real recordings' pose topics runs to the end
    and says what it chose: a localiser's sparse, uneven updates (``/amcl_pose``, 0.3-1.2 s
    apart, whose statistics are degenerate: no standard error) are left as they are, both
    blocks with the reason, and the output is the input's poses; wheel odometry's rotation
    is left alone, its translation's tiny jitter smoothed."""
    mcap = data_file("ros/nav2_turtlebot.mcap")
    out = tmp_path / "amcl.tum"
    assert main(["smooth", f"{mcap}:/amcl_pose", str(out)]) == 0, capsys.readouterr().err
    said = capsys.readouterr().out
    assert said.count("its standard error unknown") == 2, said
    np.testing.assert_allclose(io.read(out).Q, ros.read_bag(mcap, "/amcl_pose").poses.Q,
                               atol=1e-8)  # fmt: skip
    out = tmp_path / "odom.tum"
    assert main(["smooth", f"{mcap}:/odom", str(out)]) == 0, capsys.readouterr().err
    said = capsys.readouterr().out
    assert "rotation: left as it is" in said and "translation: smoothed" in said, said
    assert len(io.read(out).Q) == 2639


def test_a_recording_replayed_as_if_live(tmp_path):
    """``dqjax smooth BAG --topic T --lag-frames 3 -o OUT``: the new topic holds the poses of
    ``dqjax.online.replay`` (the stream's), each message recorded when the pose that
    released it was (``released_by``), in time order among the copied messages, which are
    unchanged."""
    from dqjax import online

    src = _odom_bag(tmp_path, "mcap")
    out = tmp_path / "live.mcap"
    argv = ["smooth", str(src), "--topic", "/odom", "-o", str(out), "--filter", "loess",
            "--window", "9", "--lag-frames", "3", "--quiet"]  # fmt: skip
    assert main(argv) == 0
    b = ros.read_bag(src, "/odom")
    want, by = online.replay(b.poses.Q, b.poses.t, filters.Loess(9), lag=3)
    np.testing.assert_array_equal(by, np.minimum(np.arange(N) + 3, N - 1))
    back = ros.read_bag(out, "/odom/smoothed")
    np.testing.assert_allclose(_signed(back.poses.Q, want), want, atol=1e-6, rtol=0)
    np.testing.assert_array_equal(back.recorded, b.recorded[by])
    assert back.poses.stamps == b.poses.stamps
    before, _ = _raw(src)
    after, _ = _raw(out)
    for topic, msgs in before.items():
        assert after[topic] == msgs, topic
    with pytest.raises(ValueError, match="recorded must be"):
        ros.write_bag(src, tmp_path / "x.mcap", "/odom", b.poses.Q, recorded=b.recorded[:3])
