"""The byte layout of a serialized pose message: where its seven float64 lie, so that
the messages of one layout are read (and written) without deserializing each one."""

from __future__ import annotations

import struct
from typing import Any, NamedTuple

from .base import _slots

__all__ = []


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
