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
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from .common import FormatError, PoseFile, matrix_from_quat, poses_from, quat_from_matrix

__all__ = ["SUPPORTED", "Topic", "BagPoses", "topics", "read_bag"]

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
        from rosbags import highlevel
    except ImportError as e:  # pragma: no cover - the extra is installed in CI
        raise ImportError(
            'reading ROS bags needs the optional extra: pip install "dqjax[ros]" (rosbags)'
        ) from e
    return highlevel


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
    ``covariance`` ``(N, 6, 6)`` of each pose (``None`` where the type has none)."""

    poses: PoseFile
    msgtype: str
    frame_id: str
    child_frame_id: str
    covariance: np.ndarray | None


@contextmanager
def _open(path: str | os.PathLike) -> Iterator[Any]:
    """An open ``rosbags`` reader of ``path``; a file it cannot read is one clear error."""
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{path}: no such bag")
    try:
        r = _rosbags().AnyReader([p])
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


def _links(r: Any) -> Iterable[tuple[str, str, bool, int, Any]]:
    """Every transform on ``/tf`` and ``/tf_static``: ``(parent, child, static, stamp_ns,
    transform)``."""
    conns = [c for c in r.connections if c.topic in TF]
    if not conns:  # (no connections would read them all)
        return
    for c, _, raw in r.messages(connections=conns):
        for tr in r.deserialize(raw, c.msgtype).transforms:
            st = tr.header.stamp.sec * 1_000_000_000 + tr.header.stamp.nanosec
            yield tr.header.frame_id, tr.child_frame_id, c.topic == "/tf_static", st, tr.transform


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
            return _chain(path, r, topic)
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
        msgs = [(t, r.deserialize(raw, c.msgtype)) for c, t, raw in r.messages(connections=conns)]
    if not msgs:
        raise FormatError(f"{path}: topic {topic!r} has no messages")
    if msgtype == "nav_msgs/msg/Path":
        t_rec, m = msgs[message]
        items = [(t_rec, p) for p in m.poses]
        frame = m.header.frame_id
    else:
        items = msgs
        frame = msgs[0][1].header.frame_id
    ns, r_, t_, cov, child = [], [], [], [], ""
    for t_rec, m in items:
        h = m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        ns.append(h if stamps == "header" else t_rec)
        if msgtype == "geometry_msgs/msg/TransformStamped":
            rot, pos = m.transform.rotation, m.transform.translation
            child = m.child_frame_id
        else:
            plain = msgtype in ("geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Path")
            pose = m.pose if plain else m.pose.pose
            rot, pos = pose.orientation, pose.position
            if msgtype in ("geometry_msgs/msg/PoseWithCovarianceStamped", "nav_msgs/msg/Odometry"):
                cov.append(np.asarray(m.pose.covariance, np.float64).reshape(6, 6))
            if msgtype == "nav_msgs/msg/Odometry":
                child = m.child_frame_id
        a, b = _rt(rot, pos)
        r_.append(a)
        t_.append(b)
    return BagPoses(_file(path, topic, ns, r_, t_), msgtype, frame, child,
                    np.stack(cov) if cov else None)  # fmt: skip


def _file(path: Any, topic: str, ns: list[int], r: list, t: list) -> PoseFile:
    """The :class:`PoseFile` of poses at nanosecond stamps ``ns`` (checked as any file's)."""
    ns_a = np.asarray(ns, np.int64)
    secs = ns_a.astype(np.float64) / 1e9
    lines = np.asarray([f"{topic} message {k}" for k in range(len(ns))])
    Q = poses_from(path, lines, secs, np.asarray(r, np.float64), np.asarray(t, np.float64))
    return PoseFile(secs, Q, "bag", tuple(str(x) for x in ns_a))


def _chain(path: Any, r: Any, topic: str) -> BagPoses:
    """``/tf:PARENT.CHILD``: the composed transform of the chain at each stamp of its last
    dynamic link (module doc)."""
    spec = topic[len("/tf:") :]
    if spec.count(".") != 1:
        raise ValueError(f"{path}: {topic!r}: write the frames as /tf:PARENT.CHILD")
    parent, child = spec.split(".")
    edges: dict[tuple[str, str], list[tuple[int, list, list]]] = {}
    static: set[tuple[str, str]] = set()
    for p, c, s, st, tr in _links(r):
        edges.setdefault((p, c), []).append((st, *_rt(tr.rotation, tr.translation)))
        if s:
            static.add((p, c))
    path_ = _find(edges, parent, child)
    if path_ is None:
        frames = sorted({f for e in edges for f in e})
        raise ValueError(f"{path}: no /tf chain from {parent!r} to {child!r}; the frames are: "
                         f"{', '.join(frames)}")  # fmt: skip
    dyn = [k for k, (e, _) in enumerate(path_) if e not in static]
    last = dyn[-1] if dyn else len(path_) - 1
    stamps = sorted({st for st, *_ in edges[path_[last][0]]})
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
    poses = _file(path, topic, stamps, _quat(M), M[:, :3, 3])
    return BagPoses(poses, "tf2_msgs/msg/TFMessage", parent, child, None)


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
