"""Reading robot recordings: :func:`topics` (what a recording holds) and :func:`read_bag`
(one topic's poses, or a ``/tf:PARENT.CHILD`` chain composed from ``/tf`` and
``/tf_static``)."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from ..common import (
    FormatError,
    PoseFile,
    matrix_from_quat,
    poses_from,
    quat_from_matrix,
)
from ..cov import from_ros
from .base import BagPoses, Topic, _links, _norm, _open, _rt, _topic
from .layout import _decoded, _fits, _layout, _values

__all__ = ["topics", "read_bag"]


def topics(path: str | os.PathLike) -> tuple[list[Topic], list[tuple[str, str, bool]]]:
    """Every topic of a recording (:class:`Topic`), and the frames of its transform tree:
    ``(parent, child, static)`` for each link on ``/tf`` and ``/tf_static``."""
    with _open(path) as r:
        times = _times(r)
        out = []
        for c in sorted(r.connections, key=lambda c: c.topic):
            n, a, b = times[id(c)]
            rate = (n - 1) / ((b - a) / 1e9) if n > 1 and b > a else float("nan")
            first, last = (a / 1e9, b / 1e9) if n else (float("nan"), float("nan"))
            out.append(Topic(c.topic, _norm(c.msgtype), n, first, last, rate))
        links = sorted({(p, ch, s) for p, ch, s, *_ in _links(r)})
    return out, links


def _times(r: Any) -> dict[int, tuple[int, int, int]]:
    """Each connection's message count and first and last recording times (integer ns),
    keyed by ``id(connection)``: from a ROS 1 bag's index (its messages unread), else from
    one pass over the recording's messages (a ROS 2 bag's metadata has no times per topic)."""
    if not r.is2:
        out = {}
        for c in r.connections:
            idx = c.owner.indexes[c.id]  # (sorted by time: rosbags' ROS 1 reader)
            out[id(c)] = (len(idx), idx[0].time, idx[-1].time) if idx else (0, 0, 0)
        return out
    ts: dict[int, list[int]] = {id(c): [] for c in r.connections}
    for c, t, _ in r.messages():
        ts[id(c)].append(t)
    return {k: (len(v), v[0], v[-1]) if v else (0, 0, 0) for k, v in ts.items()}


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
    poses = _file(path, topic, ns, v[:, [6, 3, 4, 5]], v[:, :3])
    if cov is not None and _given(cov):  # in dqjax's convention too
        poses = PoseFile(poses.t, poses.Q, poses.format, poses.stamps, poses.digits,
                         from_ros(poses.Q, cov))  # fmt: skip
    return BagPoses(poses, msgtype, first.header.frame_id, child, cov, rec)


def _given(cov: np.ndarray) -> bool:
    """Whether every message's covariance ``(N, 6, 6)`` is one: finite, symmetric, positive
    semi-definite and not zero (ROS's "unknown"; a first entry of -1 is "none")."""
    if not np.isfinite(cov).all():
        return False
    scale = np.max(np.abs(cov), (1, 2))
    sym = np.max(np.abs(cov - np.swapaxes(cov, 1, 2)), (1, 2)) <= 1e-9 * scale
    return bool(np.all(scale > 0) and sym.all()
                and np.all(np.linalg.eigvalsh(cov)[:, 0] >= -1e-9 * scale))  # fmt: skip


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
