"""``dqjax topics FILE``: what a recording (ROS 1 bag, ROS 2 bag, MCAP file) holds: each
topic with its type, message count, time span and rate, which of them dqjax reads as poses,
and the frames of the transform tree. NumPy and rosbags only: no JAX."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add", "run"]


def add(sub: Any, common: argparse.ArgumentParser) -> None:
    s = sub.add_parser("topics", parents=[common], help="list a ROS bag's or MCAP file's topics")
    s.add_argument("file", metavar="FILE", help="a ROS 1 bag, a ROS 2 bag folder or an MCAP file")
    s.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..tools.io import ros

    found, links = ros.topics(args.file)
    width = max([len(x.name) for x in found] + [5])
    twidth = max([len(x.msgtype) for x in found] + [4])
    print(f"{args.file}: {len(found)} topics ('*': poses dqjax reads)")
    print(f"  {'topic':<{width}}  {'type':<{twidth}} {'messages':>9} {'start [s]':>16} "
          f"{'span [s]':>9} {'rate [Hz]':>9}")  # fmt: skip
    for x in found:
        mark = "*" if x.msgtype in ros.SUPPORTED else " "
        print(f"{mark} {x.name:<{width}}  {x.msgtype:<{twidth}} {x.count:>9} {x.start:>16.3f} "
              f"{x.end - x.start:>9.3f} {x.rate:>9.2f}")  # fmt: skip
    if links:
        print("transform tree (/tf, /tf_static), read as /tf:PARENT.CHILD:")
        for parent, child, static in links:
            print(f"  {parent} -> {child}" + ("  (static)" if static else ""))
    return 0
