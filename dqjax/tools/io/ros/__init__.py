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

from .base import SUPPORTED, BagPoses, Topic, is_bag
from .read import read_bag, topics
from .write import output_kind, write_bag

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
