"""Writing robot recordings: :func:`write_bag`, a copy of the input recording with the
smoothed poses as a new topic, and :func:`output_kind`, the kind of recording an output
path makes."""

from __future__ import annotations

import heapq
import os
import shutil
import struct
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from ..common import (
    rt_from_dq,
)
from ..cov import to_ros
from .base import BagPoses, _norm, _open, _rosbags, _slots, _topic
from .layout import _fits, _layout
from .read import read_bag

__all__ = ["write_bag", "output_kind"]


def write_bag(
    src: str | os.PathLike,
    dst: str | os.PathLike,
    topic: str,
    Q: np.ndarray,
    *,
    out_topic: str | None = None,
    message: int = -1,
    overwrite: bool = False,
    recorded: np.ndarray | None = None,
    covariance: np.ndarray | None = None,
) -> str:
    """A copy of the recording ``src`` at ``dst`` with the poses ``Q`` ``(N, 8)`` (those of
    :func:`read_bag` of ``topic``, in its order, e.g. smoothed) as the new topic
    ``out_topic`` (default ``TOPIC/smoothed``; ``/tf_smoothed/PARENT/CHILD`` for a chain).
    The kind follows the input: a ROS 1 bag to ``*.bag``; a ROS 2 bag or MCAP file to a
    standalone ``*.mcap`` file or a ROS 2 bag folder (the input's storage). Written in a
    temporary folder beside ``dst`` and renamed into place: a failed write leaves nothing,
    and an existing ``dst`` is replaced only with ``overwrite``. ``recorded`` ``(N,)``
    integer ns: the recording time of each new message (default: its input message's; a
    replay's: when its pose became available, :func:`dqjax.online.replay`), for a topic of
    one pose a message. ``covariance`` ``(N, 6, 6)``: each pose's, in dqjax's convention
    (:mod:`dqjax.tools.io.cov`), written in ROS's (:func:`~dqjax.tools.io.to_ros`): the new
    topic is then ``nav_msgs/Odometry`` where the input is one, else
    ``geometry_msgs/PoseWithCovarianceStamped`` (frame: the input's header frame, the chain's
    parent). Returns the new topic."""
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
    if covariance is not None and (np.shape(covariance) != (len(Q), 6, 6)
                                   or not np.isfinite(covariance).all()):  # fmt: skip
        raise ValueError(f"write_bag: covariance must be finite, ({len(Q)}, 6, 6) like the "
                         f"poses, got shape {np.shape(covariance)}")  # fmt: skip
    ros_cov = None if covariance is None else to_ros(Q, covariance)
    chain = topic.startswith("/tf:")
    if ros_cov is not None and recorded is not None:
        raise ValueError("write_bag: covariance= is written at the input's recording times "
                         "(not with recorded=)")  # fmt: skip
    if recorded is not None:
        recorded = np.asarray(recorded, np.int64)
        if chain or recorded.shape != (len(Q),):
            raise ValueError(f"write_bag: recorded must be ({len(Q)},) times of a topic of "
                             f"one pose a message, got {recorded.shape} for {topic!r}")  # fmt: skip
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
                if ros_cov is None:
                    _copy(rd, w, b, topic, new, r, t, message, recorded)
                else:
                    _copy_with_cov(rd, w, b, topic, new, r, t, ros_cov)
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


def _copy(rd: Any, w: Any, b: BagPoses, topic: str, new: str, r: Any, t: Any, which: int,
          recorded: Any = None) -> None:  # fmt: skip
    """Every connection and message of ``rd`` into the open writer ``w``, and the new topic
    beside each message of ``topic`` (for a ``Path``, message ``which`` only): a copy with
    its pose(s) replaced by ``r``, ``t``, at its recording time or at ``recorded``'s (each
    written in time order among the others); for a chain, new ``TransformStamped`` messages
    at the recording times of ``b``."""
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
    if recorded is not None and mt == "nav_msgs/msg/Path":
        raise ValueError("write_bag: recorded= is for a topic of one pose a message, not a Path")
    k = n = 0
    lay = None
    later: list[tuple[int, int, bytes]] = []  # (time, order, data) of the new messages
    for c, rec, raw in rd.messages():
        while later and later[0][0] <= rec:
            w.write(out, later[0][0], heapq.heappop(later)[2])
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
                    data = ser(m, c.msgtype)
                else:
                    pose = struct.pack(f"{lay.order}7d", *t[k], *r[k][1:], r[k][0])
                    data = data[: lay.at] + pose + data[lay.at + 56 :]
                if recorded is None:
                    w.write(out, rec, data)
                else:
                    heapq.heappush(later, (max(int(recorded[k]), rec), k, data))
            k += 1
            continue
        n += 1
        if n - 1 == which:
            m = rd.deserialize(raw, c.msgtype)
            k = len(m.poses)
            for j, p in enumerate(m.poses[: len(r)]):
                _put(p, "geometry_msgs/msg/PoseStamped", r[j], t[j])
            w.write(out, rec, ser(m, c.msgtype))
    while later:
        when, _, data = heapq.heappop(later)
        w.write(out, when, data)
    if k != len(r):
        raise ValueError(f"write_bag: Q must be ({k}, 8) like {topic!r}'s poses, got "
                         f"shape {(len(r), 8)}")  # fmt: skip


_PWCS = "geometry_msgs/msg/PoseWithCovarianceStamped"


def _copy_with_cov(rd: Any, w: Any, b: BagPoses | None, topic: str, new: str, r: Any, t: Any,
                   cov: np.ndarray) -> None:  # fmt: skip
    """:func:`_copy` with each new pose's covariance ``cov`` ``(N, 36)`` (ROS's): the new
    topic an ``Odometry`` where the input is one (its twist kept), else a
    ``PoseWithCovarianceStamped`` of the input's header (a chain's: its parent and stamps),
    each at its input message's recording time."""
    src = [c for c in rd.connections if c.topic == topic]
    mt = _norm(src[0].msgtype) if b is None else "tf2_msgs/msg/TFMessage"
    if mt == "nav_msgs/msg/Path":
        raise ValueError("write_bag: a nav_msgs/Path has no covariance; write the poses to a "
                         "trajectory file (its covariance file beside it) instead")  # fmt: skip
    keep = mt in (_PWCS, "nav_msgs/msg/Odometry")
    ts = rd.typestore if keep else _store(rd.is2)
    out_type = src[0].msgtype if keep else _PWCS
    ser = ts.serialize_cdr if rd.is2 else ts.serialize_ros1
    conns = {c.id: _connection(w, rd.typestore, c, c.topic, c.msgtype, rd.is2)
             for c in rd.connections}  # fmt: skip
    out = _connection(w, ts, src[0] if keep else None, new, out_type, rd.is2)
    k = 0
    # a chain: one new message at each of its link's recording times
    pending = [] if b is None else [(int(rec), j) for j, rec in enumerate(b.recorded)][::-1]

    def chained(until: float) -> None:  # the chain's messages due by ``until``
        while pending and pending[-1][0] <= until:
            at, j = pending.pop()
            head = (int(b.poses.stamps[j]), b.frame_id, j)
            w.write(out, at, ser(_pwcs(ts, head, r[j], t[j], cov[j], rd.is2), out_type))

    for c, rec, raw in rd.messages():
        w.write(conns[c.id], rec, raw)
        chained(rec)
        if b is not None or c.topic != topic:
            continue
        if k < len(r):
            m = rd.deserialize(raw, c.msgtype)
            if keep:
                _put(m, mt, r[k], t[k])
                m.pose.covariance = np.array(cov[k], np.float64)
            else:
                st = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
                m = _pwcs(ts, (st, m.header.frame_id, getattr(m.header, "seq", 0)), r[k], t[k],
                          cov[k], rd.is2)  # fmt: skip
            w.write(out, rec, ser(m, out_type))
        k += 1
    chained(float("inf"))  # (none left: each is due at a message's time)
    if b is None and k != len(r):
        raise ValueError(f"write_bag: Q must be ({k}, 8) like {topic!r}'s poses, got "
                         f"shape {(len(r), 8)}")  # fmt: skip


def _store(ros2: bool) -> Any:
    """A type store with the standard messages (ROS 2 Humble's or ROS 1 Noetic's), for a
    message type the input recording does not define."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE if ros2 else Stores.ROS1_NOETIC)


def _header(ts: Any, head: tuple[int, str, int], ros2: bool) -> Any:
    """A ``std_msgs/Header`` of the type store ``ts``: ``(stamp ns, frame, seq)`` (ROS 1's
    sequence number only there)."""
    T, (ns, frame, seq) = ts.types, head
    stamp = T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    return T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame, **({} if ros2 else {"seq": seq}))


def _pwcs(ts: Any, head: tuple[int, str, int], r: Any, t: Any, cov: Any, ros2: bool) -> Any:
    """A ``PoseWithCovarianceStamped`` of the type store ``ts``: header ``(stamp ns, frame,
    seq)``, rotation ``r`` (wxyz), translation ``t``, covariance ``cov`` ``(36,)``."""
    T = ts.types
    pose = T["geometry_msgs/msg/Pose"](
        position=T["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
        orientation=T["geometry_msgs/msg/Quaternion"](w=1.0, x=0.0, y=0.0, z=0.0),
    )
    pc = T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.asarray(cov, float))
    m = T[_PWCS](header=_header(ts, head, ros2), pose=pc)
    _put(m, _PWCS, r, t)
    return m


def _put(m: Any, msgtype: str, r: Any, t: Any) -> None:
    """Sets a message's pose (:func:`_slots`) to the rotation ``r`` (wxyz) and translation
    ``t``."""
    rot, pos = _slots(m, msgtype)
    rot.w, rot.x, rot.y, rot.z = (float(v) for v in r)
    pos.x, pos.y, pos.z = (float(v) for v in t)


def _transform(ts: Any, b: BagPoses, k: int, r: Any, t: Any, ros2: bool) -> Any:
    """The ``TransformStamped`` of pose ``k`` of a chain ``b``."""
    T = ts.types
    h = _header(ts, (int(b.poses.stamps[k]), b.frame_id, k), ros2)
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
