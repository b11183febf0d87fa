"""``dqjax stream [IN]``: smooth a live stream of TUM lines with a fixed lag
(:class:`dqjax.online.Stream`), each smoothed line written to standard output, and flushed,
as soon as it is final: ``tail -f run.txt | dqjax stream --lag 0.2 > smooth.txt``."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np

from .common import start_jax
from .smooth import FILTERS, add_filter, make_filter

__all__ = ["add", "run"]

FIRST = 8
"""Poses read before the stream starts where its rate must be estimated."""


def add(sub: Any, common: argparse.ArgumentParser) -> None:
    s = sub.add_parser(
        "stream", parents=[common], help="smooth TUM lines as they arrive (a fixed lag)"
    )
    s.add_argument(
        "input",
        metavar="IN",
        nargs="?",
        default="-",
        help="TUM lines: a file, or - for standard input (default -)",
    )
    lag = s.add_mutually_exclusive_group(required=True)
    lag.add_argument("--lag", type=float, metavar="SECONDS", help="how long a pose waits")
    lag.add_argument("--lag-frames", type=int, metavar="K", help="the lag in poses instead")
    what = ("default: the default online, chosen for the lag after a warm-up; kalman: the "
            "forward filter at lag 0, else the fixed-lag RTS smoother")  # fmt: skip
    add_filter(s, FILTERS[1:], what)
    s.add_argument(
        "--rate", type=float, metavar="HZ",
        help="the highest sampling rate, for a lag or window in seconds (default: 1.25 times "
        f"the fastest of the first {FIRST} steps)",
    )  # fmt: skip
    s.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..filters import Kalman

    lag: float | int = args.lag if args.lag is not None else args.lag_frames
    if lag < 0:
        raise ValueError(f"the lag must be at least 0, got {lag}")
    filt = None if args.filter is None and args.params is None else make_filter(args)[0]
    if args.filter == "kalman":  # beyond lag 0, the fixed-lag smoother
        filt = Kalman(rts=lag > 0)
    name = "<stdin>" if args.input == "-" else args.input
    fd = sys.stdin.fileno() if args.input == "-" else os.open(args.input, os.O_RDONLY)
    start_jax(args)
    try:
        _Run(filt, lag, args.rate, name).run(_batches(fd, name))
    finally:
        if args.input != "-":
            os.close(fd)
    return 0


def _batches(fd: int, name: str) -> Iterator[tuple[list[str], np.ndarray, np.ndarray]]:
    """The poses of the lines that are in the pipe at each read (a read waits only while
    there are none), parsed: the stamps as written, the times and the poses."""
    from ..tools.io.tum import parse_lines

    rest, no = b"", 1
    while True:
        data = os.read(fd, 1 << 16)
        lines = (rest + data).split(b"\n")
        rest = lines.pop() if data else b""
        stamps, t, Q = parse_lines([x.decode("utf-8") for x in lines], no, name)
        no += len(lines)
        if stamps:
            yield stamps, t, Q
        if not data:
            return


class _Run:
    """One stream from lines to standard output: the poses moved to the first one's
    position and clock in float64 (float32 then sees local motion only), pushed, and each
    released one moved back and written."""

    def __init__(self, filt: Any, lag: float | int, rate: float | None, name: str) -> None:
        self.filt, self.lag, self.rate, self.name = filt, lag, rate, name
        self.stream: Any = None
        self.waiting: list = []  # batches read before the stream is built
        self.stamps: dict[int, str] = {}
        self.count, self.last = 0, -np.inf
        self.early = 0  # poses released before their lag (the buffer overran)

    def run(self, batches: Iterator[tuple]) -> None:
        sys.stdout.write("# timestamp tx ty tz qx qy qz qw\n")
        sys.stdout.flush()
        for batch in batches:
            self._take(batch)
        if self.stream is None:
            batch = _joined(self.waiting)
            if len(batch[0]) < 2:
                raise ValueError(f"{self.name}: fewer than 2 poses")
            self._start(batch)
            self._push(batch)
        self._write(self.flush(self.state))
        if self.early:
            print(f"dqjax stream: {self.name}: {self.early} of {self.count} poses were released "
                  "before their lag", file=sys.stderr)  # fmt: skip

    def _take(self, batch: tuple) -> None:
        stamps, t, _ = batch
        d = np.diff(np.concatenate([[self.last], t]))
        if np.any(d < 0):
            k = int(np.argmax(d < 0))
            raise ValueError(
                f"{self.name}: timestamp {stamps[k]} is before the previous one "
                "(timestamps must not decrease)"
            )
        self.last = t[-1]
        if self.stream is None:
            self.waiting.append(batch)
            if not self._ready():
                return
            batch, self.waiting = _joined(self.waiting), []
            self._start(batch)
        self._push(batch)

    def _ready(self) -> bool:
        from ..online import Stream

        if self.rate is not None or sum(len(b[0]) for b in self.waiting) >= FIRST:
            return True
        try:
            Stream(self.filt, lag=self.lag)
        except ValueError:
            return False
        return True

    def _start(self, batch: tuple) -> None:
        """The stream, its clock and origin from the first poses."""

        from ..online import Local, Stream

        _, t, Q = batch
        self.frame = Local(t[0], Q[0])
        rate = self.rate
        if rate is None and len(t) > 1:
            d = np.diff(t[:FIRST])
            rate = 1.25 / float(d[d > 0].min()) if np.any(d > 0) else None
        self.stream = Stream(self.filt, lag=self.lag, rate=rate)
        self.state = self.stream.init()
        self.one, self.many = self.stream.push, self.stream.push_many  # compiled programs
        self.flush = self.stream.flush

    def _push(self, batch: tuple) -> None:
        from ..online.replay import CHUNK

        stamps, tt, QQ = batch
        self.state, t, Q = self.frame.to(self.state, tt, QQ)
        self.stamps.update(zip(range(self.count, self.count + len(stamps)), stamps, strict=True))
        self.count += len(stamps)
        for a in range(0, len(t), CHUNK):
            b = min(a + CHUNK, len(t))
            if b - a < 16:
                for j in range(a, b):
                    self.state, out = self.one(self.state, t[j], Q[j])
                    self._write(out)
                continue
            on = np.arange(CHUNK) < b - a
            fill = np.minimum(np.arange(a, a + CHUNK), b - 1)  # the padding repeats the last
            self.state, out = self.many(self.state, t[fill], Q[fill], on)
            self._write(out)

    def _write(self, out: Any) -> None:
        from ..tools.io.common import rt_from_dq
        from ..tools.io.tum import format_line

        ready = np.asarray(out.ready).reshape(-1)
        if not ready.any():
            return
        index = np.asarray(out.index).reshape(-1)[ready]
        early = int(np.asarray(out.early).reshape(-1)[ready].sum())
        if early and not self.early:
            sized = "" if self.stream.rate is None else f" ({self.stream.rate:g} Hz)"
            print(f"dqjax stream: {self.name}: poses arrive faster than the stream's buffer "
                  f"was sized for{sized}, so some are released before their lag; pass a "
                  "higher --rate", file=sys.stderr)  # fmt: skip
        self.early += early
        r, p = rt_from_dq(self.frame.back(np.asarray(out.q).reshape(-1, 8)[ready]))
        lines = [format_line(self.stamps.pop(int(i)), a, b)
                 for i, a, b in zip(index, p, r, strict=True)]  # fmt: skip
        sys.stdout.write("\n".join(lines) + "\n")
        sys.stdout.flush()


def _joined(batches: list[tuple]) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Batches of ``(stamps, t, Q)`` as one."""
    if not batches:
        return [], np.zeros(0), np.zeros((0, 8))
    return (
        [x for b in batches for x in b[0]],
        np.concatenate([b[1] for b in batches]),
        np.concatenate([b[2] for b in batches]),
    )
