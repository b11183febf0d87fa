"""Robot recordings: ROS 1 bags, ROS 2 bag folders (SQLite3 or MCAP storage) and standalone
MCAP files, read through ``rosbags`` (an optional extra: ``pip install "dqjax[ros]"``).

:func:`topics` lists what a recording holds; :func:`read_bag` reads one topic's poses as a
:class:`~dqjax.io.PoseFile` (``format="bag"``, its ``stamps`` the integer nanoseconds) with
the frames and covariance beside it (:class:`BagPoses`). The message types read:

| type | the pose | frames | covariance |
|---|---|---|---|
| ``geometry_msgs/PoseStamped`` | ``pose`` | ``header.frame_id`` | |
| ``geometry_msgs/PoseWithCovarianceStamped`` | ``pose.pose`` | ``header.frame_id`` | 6x6 |
| ``geometry_msgs/TransformStamped`` | ``transform`` | and ``child_frame_id`` | |
| ``nav_msgs/Odometry`` | ``pose.pose`` | and ``child_frame_id`` | 6x6 |
| ``nav_msgs/Path`` | its ``poses`` (of one message: the last by default) | ``header.frame_id`` | |

A topic ``"/tf:PARENT.CHILD"`` (evo's spelling) composes the chain of transforms between
the two frames from ``/tf`` and ``/tf_static`` at each stamp of the last dynamic link's
transform (a static link at any time; another dynamic link at its latest stamp at or
before).

:func:`write_bag` writes a new recording (never the input): every connection and message of
the input copied unchanged, and smoothed poses as a new topic of the input topic's type,
each message a copy of its input message (header, covariance, twist) with the pose
replaced. A ``/tf:PARENT.CHILD`` chain is written as ``geometry_msgs/TransformStamped``
messages (frames ``PARENT`` and ``CHILD``) on ``/tf_smoothed/PARENT/CHILD``.
"""

from __future__ import annotations

import os
import shutil
import struct
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .common import (
    FormatError,
    PoseFile,
    matrix_from_quat,
    poses_from,
    quat_from_matrix,
    rt_from_dq,
)

__all__ = [
    "SUPPORTED",
    "Topic",
    "BagPoses",
    "topics",
    "read_bag",
    "write_bag",
    "is_bag",
    "output_kind",
]

SUPPORTED = (
    "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/PoseWithCovarianceStamped",
    "geometry_msgs/msg/TransformStamped",
    "nav_msgs/msg/Odometry",
    "nav_msgs/msg/Path",
)
TF = ("/tf", "/tf_static")


def _rosbags() -> Any:
    try:
        import rosbags.highlevel
        import rosbags.rosbag1
        import rosbags.rosbag2
    except ImportError as e:  # pragma: no cover - the extra is installed in CI
        raise ImportError(
            'reading ROS bags needs the optional extra: pip install "dqjax[ros]" (rosbags)'
        ) from e
    return rosbags


def is_bag(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a recording: a ROS 1 bag (``.bag``), an MCAP file (``.mcap``)
    or a folder (a ROS 2 bag)."""
    return os.path.isdir(path) or os.fspath(path).endswith((".bag", ".mcap"))


class Topic(NamedTuple):
    """One topic of a recording: ``name``, ``msgtype``, message ``count``, the first and
    last recording times ``start``, ``end`` (seconds) and the mean ``rate`` (Hz)."""

    name: str
    msgtype: str
    count: int
    start: float
    end: float
    rate: float


class BagPoses(NamedTuple):
    """A topic's poses: ``poses`` (:class:`~dqjax.io.PoseFile`), the ``msgtype``, the
    ``frame_id`` and ``child_frame_id`` (``""`` where the type has none), and the 6x6
    ``covariance`` ``(N, 6, 6)`` of each pose (``None`` where the type has none), and the
    ``recorded`` time ``(N,)`` (integer ns) of the message that carried each pose."""

    poses: PoseFile
    msgtype: str
    frame_id: str
    child_frame_id: str
    covariance: np.ndarray | None
    recorded: np.ndarray


@contextmanager
def _open(path: str | os.PathLike) -> Iterator[Any]:
    """An open ``rosbags`` reader of ``path``; a file it cannot read is one clear error."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{path}: no such bag")
    try:
        r = _rosbags().highlevel.AnyReader([p])
        r.open()
    except Exception as e:  # rosbags' own errors, for a corrupt, truncated or unknown file
        raise FormatError(f"{path}: not a readable ROS bag or MCAP file ({e})") from None
    try:
        yield r
    finally:
        r.close()


def _norm(msgtype: str) -> str:
    """``pkg/Type`` and ``pkg/msg/Type`` alike, as ``pkg/msg/Type``."""
    parts = msgtype.split("/")
    return msgtype if len(parts) == 3 else f"{parts[0]}/msg/{parts[-1]}"


def topics(path: str | os.PathLike) -> tuple[list[Topic], list[tuple[str, str, bool]]]:
    """Every topic of a recording (:class:`Topic`), and the frames of its transform tree:
    ``(parent, child, static)`` for each link on ``/tf`` and ``/tf_static``."""
    with _open(path) as r:
        times: dict[int, list[int]] = {c.id: [] for c in r.connections}
        for c, t, _ in r.messages():  # one pass over the recording
            times[c.id].append(t)
        out = []
        for c in sorted(r.connections, key=lambda c: c.topic):
            ts = times[c.id]
            a, b = (ts[0] / 1e9, ts[-1] / 1e9) if ts else (float("nan"), float("nan"))
            rate = (len(ts) - 1) / (b - a) if len(ts) > 1 and b > a else float("nan")
            out.append(Topic(c.topic, _norm(c.msgtype), len(ts), a, b, rate))
        links = sorted({(p, ch, s) for p, ch, s, *_ in _links(r)})
    return out, links


def _links(r: Any) -> Iterable[tuple[str, str, bool, int, Any, int]]:
    """Every transform on ``/tf`` and ``/tf_static``: ``(parent, child, static, stamp_ns,
    transform, recorded_ns)``."""
    conns = [c for c in r.connections if c.topic in TF]
    if not conns:  # (no connections would read them all)
        return
    for c, rec, raw in r.messages(connections=conns):
        for tr in r.deserialize(raw, c.msgtype).transforms:
            st = tr.header.stamp.sec * 1_000_000_000 + tr.header.stamp.nanosec
            static = c.topic == "/tf_static"
            yield tr.header.frame_id, tr.child_frame_id, static, st, tr.transform, rec


def _slots(m: Any, msgtype: str) -> tuple[Any, Any]:
    """The rotation and the translation of a message's pose (objects with ``w x y z`` and
    ``x y z``), read or written in place."""
    if msgtype == "geometry_msgs/msg/TransformStamped":
        return m.transform.rotation, m.transform.translation
    pose = m.pose if msgtype == "geometry_msgs/msg/PoseStamped" else m.pose.pose
    return pose.orientation, pose.position


def _rt(rot: Any, pos: Any) -> tuple[list[float], list[float]]:
    return [rot.w, rot.x, rot.y, rot.z], [pos.x, pos.y, pos.z]


def read_bag(
    path: str | os.PathLike,
    topic: str,
    *,
    stamps: str = "header",
    message: int = -1,
) -> BagPoses:
    """The poses of ``topic`` in the recording ``path`` (module doc): times from the
    messages' header stamps (``stamps="header"``) or the recording times
    (``"recorded"``); ``message``: which ``nav_msgs/Path`` message (default the last).
    Errors name the problem: an unknown topic lists the topics there are, an unsupported
    type the supported ones, a broken ``/tf`` chain the frames found."""
    if stamps not in ("header", "recorded"):
        raise ValueError(f"read_bag: stamps must be 'header' or 'recorded', got {stamps!r}")
    with _open(path) as r:
        if topic.startswith("/tf:"):
            return _chain(path, r, topic, stamps)
        conns, msgtype = _topic(path, r, topic)
        if msgtype == "nav_msgs/msg/Path":
            return _path(path, r, conns, topic, stamps, message)
        rows, first = [], None
        with_cov = msgtype in ("geometry_msgs/msg/PoseWithCovarianceStamped",
                               "nav_msgs/msg/Odometry")  # fmt: skip
        lay = None
        for c, rec, raw in r.messages(connections=conns):
            data = bytes(raw)
            if not _fits(lay, data):  # (a new layout: frames of other lengths)
                m = r.deserialize(raw, c.msgtype)
                first = first or m
                lay = _layout(data, m, msgtype, r.is2)
                if lay is None:  # pragma: no cover - (the pose is always found)
                    rows.append((rec, *_values(m, msgtype, with_cov)))
                    continue
            rows.append((rec, *_decoded(data, lay, with_cov)))
    if not rows:
        raise FormatError(f"{path}: topic {topic!r} has no messages")
    rec = np.asarray([x[0] for x in rows], np.int64)
    ns = [x[1] for x in rows] if stamps == "header" else list(rec)
    v = np.asarray([x[2] for x in rows], np.float64)  # x y z qx qy qz qw
    cov = np.asarray([x[3] for x in rows], np.float64).reshape(-1, 6, 6) if with_cov else None
    child = getattr(first, "child_frame_id", "")
    return BagPoses(_file(path, topic, ns, v[:, [6, 3, 4, 5]], v[:, :3]), msgtype,
                    first.header.frame_id, child, cov, rec)  # fmt: skip


class _Layout(NamedTuple):
    """Where the messages of one layout keep their pose: the byte order, the offset ``at``
    of its seven float64 (position or translation, then the quaternion ``x y z w``, adjacent
    in every supported type), and the bytes between the stamp and the pose (``[12:at]``:
    the frame names) with the CDR encapsulation (``[:2]``) that make a message of this
    layout. Bytes ``[4:12]`` are the header stamp in both serializations (ROS 1 after the
    sequence number, CDR after the encapsulation)."""

    order: str
    at: int
    head: bytes
    prefix: bytes
    ros2: bool


def _layout(data: bytes, m: Any, msgtype: str, ros2: bool) -> _Layout | None:
    """The layout of the serialized message ``data`` (deserialized: ``m``), found by its
    pose's bytes; ``None`` where they are not there."""
    rot, pos = _slots(m, msgtype)
    order = "<" if not ros2 or data[1] == 1 else ">"  # CDR's encapsulation names its order
    at = data.find(struct.pack(f"{order}7d", pos.x, pos.y, pos.z, rot.x, rot.y, rot.z, rot.w))
    return None if at < 12 else _Layout(order, at, data[:2] if ros2 else b"", data[12:at], ros2)


def _fits(lay: _Layout | None, data: bytes) -> bool:
    """Whether ``data`` has the layout ``lay``: the same frame names before the pose."""
    return (
        lay is not None
        and len(data) >= lay.at + 56
        and data[12 : lay.at] == lay.prefix
        and (not lay.ros2 or data[:2] == lay.head)
    )


def _decoded(data: bytes, lay: _Layout, with_cov: bool) -> tuple[int, tuple, tuple]:
    """The header stamp (ns), the pose's seven values and the covariance (or ``()``) of a
    message of layout ``lay``."""
    sec, nsec = struct.unpack_from(lay.order + ("iI" if lay.ros2 else "II"), data, 4)
    vals = struct.unpack_from(lay.order + "7d", data, lay.at)
    cov = struct.unpack_from(lay.order + "36d", data, lay.at + 56) if with_cov else ()
    return sec * 1_000_000_000 + nsec, vals, cov


def _values(m: Any, msgtype: str, with_cov: bool) -> tuple[int, tuple, tuple]:
    """:func:`_decoded` of a deserialized message."""
    rot, pos = _slots(m, msgtype)
    cov = tuple(m.pose.covariance) if with_cov else ()
    st = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
    return st, (pos.x, pos.y, pos.z, rot.x, rot.y, rot.z, rot.w), cov


def _path(path: Any, r: Any, conns: list, topic: str, stamps: str, message: int) -> BagPoses:
    """The poses of one ``nav_msgs/Path`` message (each pose's own header stamp)."""
    msgs = [(t, c, raw) for c, t, raw in r.messages(connections=conns)]
    if not msgs:
        raise FormatError(f"{path}: topic {topic!r} has no messages")
    rec, c, raw = msgs[message]
    m = r.deserialize(raw, c.msgtype)
    rows = [_values(p, "geometry_msgs/msg/PoseStamped", False) for p in m.poses]
    ns = [x[0] for x in rows] if stamps == "header" else [rec] * len(rows)
    v = np.asarray([x[1] for x in rows], np.float64).reshape(-1, 7)
    return BagPoses(_file(path, topic, ns, v[:, [6, 3, 4, 5]], v[:, :3]), "nav_msgs/msg/Path",
                    m.header.frame_id, "", None, np.full(len(rows), rec, np.int64))  # fmt: skip


def _topic(path: Any, r: Any, topic: str) -> tuple[list, str]:
    """The connections of a pose topic and its type; an unknown topic or type an error that
    names the topics there are, or the types read."""
    conns = [c for c in r.connections if c.topic == topic]
    if not conns:
        names = ", ".join(sorted({c.topic for c in r.connections}))
        raise ValueError(f"{path}: no topic {topic!r}; the topics are: {names}")
    msgtype = _norm(conns[0].msgtype)
    if msgtype not in SUPPORTED:
        raise ValueError(
            f"{path}: topic {topic!r} is {msgtype}, which holds no pose dqjax reads; "
            f"supported: {', '.join(SUPPORTED)} (and /tf:PARENT.CHILD)"
        )
    return conns, msgtype


def _file(path: Any, topic: str, ns: list[int], r: list, t: list) -> PoseFile:
    """The :class:`PoseFile` of poses at nanosecond stamps ``ns`` (checked as any file's)."""
    ns_a = np.asarray(ns, np.int64)
    secs = ns_a.astype(np.float64) / 1e9
    lines = np.asarray([f"{topic} message {k}" for k in range(len(ns))])
    Q = poses_from(path, lines, secs, np.asarray(r, np.float64), np.asarray(t, np.float64))
    return PoseFile(secs, Q, "bag", tuple(str(x) for x in ns_a))


def _chain(path: Any, r: Any, topic: str, stamps_from: str) -> BagPoses:
    """``/tf:PARENT.CHILD``: the composed transform of the chain at each stamp of its last
    dynamic link (module doc), timed by that stamp or by its first message's recording."""
    spec = topic[len("/tf:") :]
    if spec.count(".") != 1:
        raise ValueError(f"{path}: {topic!r}: write the frames as /tf:PARENT.CHILD")
    parent, child = spec.split(".")
    edges: dict[tuple[str, str], list[tuple[int, list, list, int]]] = {}
    static: set[tuple[str, str]] = set()
    for p, c, s, st, tr, rec in _links(r):
        edges.setdefault((p, c), []).append((st, *_rt(tr.rotation, tr.translation), rec))
        if s:
            static.add((p, c))
    path_ = _find(edges, parent, child)
    if path_ is None:
        frames = sorted({f for e in edges for f in e})
        raise ValueError(f"{path}: no /tf chain from {parent!r} to {child!r}; the frames are: "
                         f"{', '.join(frames)}")  # fmt: skip
    dyn = [k for k, (e, _) in enumerate(path_) if e not in static]
    last = dyn[-1] if dyn else len(path_) - 1
    first_rec: dict[int, int] = {}  # each stamp's first message
    for st, *_, rec in edges[path_[last][0]]:
        first_rec.setdefault(st, rec)
    stamps = sorted(first_rec)
    M = np.broadcast_to(np.eye(4), (len(stamps), 4, 4))
    for e, forward in path_:
        if e in static:  # its last message, at every stamp
            seq, idx = edges[e][-1:], np.zeros(len(stamps), np.int64)
        else:  # the latest at or before each stamp (the first where there is none)
            seq = sorted(edges[e], key=lambda x: x[0])  # stable: record order among equals
            k = np.searchsorted([x[0] for x in seq], stamps, side="right") - 1
            idx = np.maximum(k, 0)
        T = _matrices([x[1] for x in seq], [x[2] for x in seq])[idx]
        M = M @ (T if forward else np.linalg.inv(T))
    rec = np.asarray([first_rec[st] for st in stamps], np.int64)
    times = stamps if stamps_from == "header" else list(rec)
    poses = _file(path, topic, times, _quat(M), M[:, :3, 3])
    return BagPoses(poses, "tf2_msgs/msg/TFMessage", parent, child, None, rec)


def _find(edges: dict, a: str, b: str) -> list[tuple[tuple[str, str], bool]] | None:
    """The links from frame ``a`` to ``b`` (breadth first over the tree, either direction),
    each with whether it is walked parent to child."""
    nxt: dict[str, list[tuple[str, tuple[str, str], bool]]] = {}
    for p, c in edges:
        nxt.setdefault(p, []).append((c, (p, c), True))
        nxt.setdefault(c, []).append((p, (p, c), False))
    seen, todo = {a: []}, [a]
    while todo:
        f = todo.pop(0)
        if f == b:
            return seen[f]
        for g, e, fwd in nxt.get(f, []):
            if g not in seen:
                seen[g] = seen[f] + [(e, fwd)]
                todo.append(g)
    return None


def _matrices(r: list, t: list) -> np.ndarray:
    """The 4x4 poses ``(K, 4, 4)`` of rotations (wxyz) and translations."""
    M = np.tile(np.eye(4), (len(r), 1, 1))
    M[:, :3, :3] = matrix_from_quat(np.asarray(r, np.float64))
    M[:, :3, 3] = t
    return M


def _quat(P: np.ndarray) -> np.ndarray:
    """The rotations (wxyz) of 4x4 poses ``(N, 4, 4)``."""
    return quat_from_matrix(P[:, :3, :3])


def write_bag(
    src: str | os.PathLike,
    dst: str | os.PathLike,
    topic: str,
    Q: np.ndarray,
    *,
    out_topic: str | None = None,
    message: int = -1,
    overwrite: bool = False,
) -> str:
    """A copy of the recording ``src`` at ``dst`` with the poses ``Q`` ``(N, 8)`` (those of
    :func:`read_bag` of ``topic``, in its order, e.g. smoothed) as the new topic
    ``out_topic`` (default ``TOPIC/smoothed``; ``/tf_smoothed/PARENT/CHILD`` for a chain).
    The kind follows the input: a ROS 1 bag to ``*.bag``; a ROS 2 bag or MCAP file to a
    standalone ``*.mcap`` file or a ROS 2 bag folder (the input's storage). Written in a
    temporary folder beside ``dst`` and renamed into place: a failed write leaves nothing,
    and an existing ``dst`` is replaced only with ``overwrite``. Returns the new topic."""
    src, dst = Path(src), Path(dst)
    if dst.exists() and not overwrite:
        raise FileExistsError(f"{dst} exists; pass overwrite=True (CLI: --force) to replace it")
    if dst.exists() and src.exists() and src.resolve() == dst.resolve():
        raise ValueError(f"the output {dst} is the input {src}; write elsewhere")
    target = output_kind(src, dst)
    Q = np.asarray(Q, np.float64)
    if Q.ndim != 2 or Q.shape[1] != 8 or not np.isfinite(Q).all():
        raise ValueError(f"write_bag: Q must be finite poses (N, 8), got shape {Q.shape}")
    r, t = rt_from_dq(Q)
    chain = topic.startswith("/tf:")
    b = read_bag(src, topic) if chain else None  # its stamps, recording times and frames
    if b is not None and len(Q) != len(b.poses.Q):
        raise ValueError(f"write_bag: Q must be ({len(b.poses.Q)}, 8) like {topic!r}'s "
                         f"poses, got shape {Q.shape}")  # fmt: skip
    new = out_topic or (f"/tf_smoothed/{b.frame_id}/{b.child_frame_id}" if b is not None
                        else f"{topic.rstrip('/')}/smoothed")  # fmt: skip
    rb = _rosbags()
    tmpdir = Path(tempfile.mkdtemp(prefix=f".{dst.name}.", dir=dst.parent))
    try:
        with _open(src) as rd:
            if b is None:
                _topic(src, rd, topic)
            if any(c.topic == new for c in rd.connections):
                raise ValueError(f"{src} has a topic {new!r} already; name another (out_topic)")
            product = tmpdir / ("bag" if target == "file" else dst.name)
            if rd.is2:
                plugin = rb.rosbag2.StoragePlugin
                kind = plugin.SQLITE3 if target == "sqlite3" else plugin.MCAP
                w = rb.rosbag2.Writer(product, version=9, storage_plugin=kind)
            else:
                w = rb.rosbag1.Writer(product)
            with w:
                _copy(rd, w, b, topic, new, r, t, message)
        if target == "file":  # the MCAP storage file, on its own
            (product,) = product.glob("*.mcap")
        if dst.exists():  # overwrite: the old one out of the way first (a folder too)
            os.replace(dst, tmpdir / "old")
        os.replace(product, dst)
    finally:
        shutil.rmtree(tmpdir, ignore_errors=True)
    return new


def output_kind(src: str | os.PathLike, dst: str | os.PathLike) -> str:
    """What :func:`write_bag` writes for the input ``src`` at ``dst``: ``"ros1"`` (a ROS 1
    bag, for one), ``"file"`` (a standalone MCAP file, for a ROS 2 input) or a ROS 2 folder's
    storage, ``"sqlite3"`` or ``"mcap"`` (the input's); a kind the input cannot become is an
    error that says what to write."""
    src, name = Path(src), Path(dst).name
    if src.name.endswith(".bag"):  # ROS 1 (ROS 2 bags are folders or .mcap files)
        if not name.endswith(".bag"):
            raise ValueError(f"{src} is a ROS 1 bag: write a ROS 1 bag (a name ending in .bag), "
                             f"not {name}; rosbags-convert converts ROS 1 and ROS 2")  # fmt: skip
        return "ros1"
    if name.endswith(".bag"):
        raise ValueError(f"{src} is a ROS 2 recording: write a ROS 2 bag folder or an .mcap "
                         f"file, not {name}; rosbags-convert converts ROS 2 and ROS 1")  # fmt: skip
    if name.endswith(".mcap"):
        return "file"
    mcap = src.name.endswith(".mcap") or (src.is_dir() and any(src.glob("*.mcap")))
    return "mcap" if mcap else "sqlite3"


def _copy(rd: Any, w: Any, b: BagPoses, topic: str, new: str, r: Any, t: Any, which: int) -> None:
    """Every connection and message of ``rd`` into the open writer ``w``, and the new topic
    beside each message of ``topic`` (for a ``Path``, message ``which`` only): a copy with
    its pose(s) replaced by ``r``, ``t``; for a chain, new ``TransformStamped`` messages at
    the recording times of ``b``."""
    ts = rd.typestore
    ser = ts.serialize_cdr if rd.is2 else ts.serialize_ros1
    conns = {c.id: _connection(w, ts, c, c.topic, c.msgtype, rd.is2) for c in rd.connections}
    if topic.startswith("/tf:"):
        mt = "geometry_msgs/msg/TransformStamped"
        out = _connection(w, ts, None, new, mt, rd.is2)
        pending = [(int(rec), ser(_transform(ts, b, k, r[k], t[k], rd.is2), mt))
                   for k, rec in enumerate(b.recorded)][::-1]  # fmt: skip
        for c, rec, raw in rd.messages():
            w.write(conns[c.id], rec, raw)
            while pending and pending[-1][0] <= rec:
                w.write(out, *pending.pop())
        for rec, data in reversed(pending):
            w.write(out, rec, data)
        return
    src = [c for c in rd.connections if c.topic == topic]
    out = _connection(w, ts, src[0], new, src[0].msgtype, rd.is2)
    mt = _norm(src[0].msgtype)
    if mt == "nav_msgs/msg/Path":
        which %= sum(1 for _ in rd.messages(connections=src))
    k = n = 0
    lay = None
    for c, rec, raw in rd.messages():
        w.write(conns[c.id], rec, raw)
        if c.topic != topic:
            continue
        if mt != "nav_msgs/msg/Path":
            data = bytes(raw)
            if not _fits(lay, data):
                m = rd.deserialize(raw, c.msgtype)
                lay = _layout(data, m, mt, rd.is2)
            if k < len(r):
                if lay is None:  # pragma: no cover - (the pose is always found)
                    _put(m, mt, r[k], t[k])
                    w.write(out, rec, ser(m, c.msgtype))
                else:
                    pose = struct.pack(f"{lay.order}7d", *t[k], *r[k][1:], r[k][0])
                    w.write(out, rec, data[: lay.at] + pose + data[lay.at + 56 :])
            k += 1
            continue
        n += 1
        if n - 1 == which:
            m = rd.deserialize(raw, c.msgtype)
            k = len(m.poses)
            for j, p in enumerate(m.poses[: len(r)]):
                _put(p, "geometry_msgs/msg/PoseStamped", r[j], t[j])
            w.write(out, rec, ser(m, c.msgtype))
    if k != len(r):
        raise ValueError(f"write_bag: Q must be ({k}, 8) like {topic!r}'s poses, got "
                         f"shape {(len(r), 8)}")  # fmt: skip


def _put(m: Any, msgtype: str, r: Any, t: Any) -> None:
    """Sets a message's pose (:func:`_slots`) to the rotation ``r`` (wxyz) and translation
    ``t``."""
    rot, pos = _slots(m, msgtype)
    rot.w, rot.x, rot.y, rot.z = (float(v) for v in r)
    pos.x, pos.y, pos.z = (float(v) for v in t)


def _transform(ts: Any, b: BagPoses, k: int, r: Any, t: Any, ros2: bool) -> Any:
    """The ``TransformStamped`` of pose ``k`` of a chain ``b``."""
    T, ns = ts.types, int(b.poses.stamps[k])
    stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    h = T["std_msgs/msg/Header"](stamp=stamp, frame_id=b.frame_id, **({} if ros2 else {"seq": k}))
    zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
    one = T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)
    tf = T["geometry_msgs/msg/Transform"](translation=zero, rotation=one)
    m = T["geometry_msgs/msg/TransformStamped"](header=h, child_frame_id=b.child_frame_id,
                                                transform=tf)  # fmt: skip
    _put(m, "geometry_msgs/msg/TransformStamped", r, t)
    return m


def _connection(w: Any, ts: Any, c: Any, topic: str, msgtype: str, ros2: bool) -> Any:
    """A connection of the writer ``w`` for ``topic``: the definition, hash and QoS (ROS 2)
    or caller and latching (ROS 1) of the reader's connection ``c``, or from the type store
    where there is none."""
    msgdef = c.msgdef.data if c is not None else None
    digest = c.digest if c is not None and c.digest else None
    if ros2:
        if msgdef is None:
            msgdef, _ = ts.generate_msgdef(msgtype, ros_version=2)
        qos = c.ext.offered_qos_profiles if c is not None else ()
        fmt = c.ext.serialization_format if c is not None else "cdr"
        return w.add_connection(topic, msgtype, msgdef=msgdef,
                                rihs01=digest or ts.hash_rihs01(msgtype),
                                serialization_format=fmt, offered_qos_profiles=qos)  # fmt: skip
    if msgdef is None or digest is None:
        msgdef, digest = ts.generate_msgdef(msgtype)
    ext = c.ext if c is not None else None
    return w.add_connection(topic, msgtype, msgdef=msgdef, md5sum=digest,
                            callerid=ext.callerid if ext else None,
                            latching=ext.latching if ext else None)  # fmt: skip
