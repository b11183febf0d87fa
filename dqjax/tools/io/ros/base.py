"""What the readers and the writer of robot recordings share: ``rosbags`` imported on
first use (the ``ros`` extra), opening any recording, the message types read
(:data:`SUPPORTED`), a topic's connections, the pose slots of a message, and the records
:class:`Topic` and :class:`BagPoses`."""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from ..common import (
    FormatError,
    PoseFile,
)

__all__ = ["SUPPORTED", "TF", "is_bag", "Topic", "BagPoses"]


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
    ``frame_id`` and ``child_frame_id`` (``""`` where the type has none), the 6x6
    ``covariance`` ``(N, 6, 6)`` of each pose as the messages hold it (ROS's convention;
    ``None`` where the type has none), and the
    ``recorded`` time ``(N,)`` (integer ns) of the message that carried each pose. Where
    every message carries a covariance, ``poses.cov`` holds them in dqjax's convention
    (:func:`~dqjax.tools.io.from_ros`)."""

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
        raise FileNotFoundError(
            f"{path}: no such file or folder (a recording: a ROS 1 .bag, an .mcap, or the folder "
            "of a ROS 2 bag)"
        )
    if p.is_dir() and not (p / "metadata.yaml").is_file():
        raise FormatError(
            f"{path}: a folder without metadata.yaml, so not a ROS 2 bag: name the bag's folder "
            "(it holds metadata.yaml), a .bag or an .mcap file"
        )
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


def _slots(m: Any, msgtype: str) -> tuple[Any, Any]:
    """The rotation and the translation of a message's pose (objects with ``w x y z`` and
    ``x y z``), read or written in place."""
    if msgtype == "geometry_msgs/msg/TransformStamped":
        return m.transform.rotation, m.transform.translation
    pose = m.pose if msgtype == "geometry_msgs/msg/PoseStamped" else m.pose.pose
    return pose.orientation, pose.position


def _rt(rot: Any, pos: Any) -> tuple[list[float], list[float]]:
    return [rot.w, rot.x, rot.y, rot.z], [pos.x, pos.y, pos.z]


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
