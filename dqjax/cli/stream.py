"""``dqjax stream [IN]``: smooth a live stream of TUM lines with a fixed lag
(:class:`dqjax.online.Stream`), each smoothed line written to standard output, and flushed,
as soon as it is final: ``tail -f run.txt | dqjax stream --lag 0.2 > smooth.txt``.

A live stream survives a bad line: a malformed line (a wrong column count, a number that is
not one, NaN, a quaternion far from unit length) or a pose whose timestamp is before the
previous one is skipped with a warning on standard error that names its line, and the
skipped lines are counted at the end; ``--strict`` stops at the first (exit 2). Input that
is not text stops the stream before it writes anything. The default filter says on
standard error what it does while it warms up (:mod:`dqjax.online.default`)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Iterator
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
    what = ("default: the default online, chosen for the lag after a warm-up (its first 128 "
            "poses or 10 s, whichever ends sooner, pass through unchanged; at --lag 0 every "
            "pose does); kalman: the forward filter at lag 0, else the fixed-lag RTS "
            "smoother")  # fmt: skip
    add_filter(s, FILTERS[1:], what)
    s.add_argument(
        "--strict", action="store_true",
        help="stop at the first bad line (exit 2) instead of skipping it with a warning",
    )  # fmt: skip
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
        run = _Run(filt, lag, args.rate, name, args.strict)
        run.run(_batches(fd, name, None if args.strict else run.skip))
    finally:
        if args.input != "-":
            os.close(fd)
    return 0


def _batches(
    fd: int, name: str, skip: Callable[[str], None] | None
) -> Iterator[tuple[list[str], np.ndarray, np.ndarray, list[int]]]:
    """The poses of the lines that are in the pipe at each read (a read waits only while
    there are none), parsed: the stamps as written, the times, the poses and the line
    numbers. A bad line goes to ``skip`` (its message), or raises where ``skip`` is None."""
    from ..tools.io.tum import parse_lines

    rest, no, seen = b"", 1, False
    while True:
        data = os.read(fd, 1 << 16)
        lines = (rest + data).split(b"\n")
        rest = lines.pop() if data else b""
        texts = [_text(x, name, no + k) for k, x in enumerate(lines)]
        if not seen:  # the first data line tells a file of another format: said once
            seen = _check_format(texts, no, name)
        try:
            stamps, t, Q, nos = parse_lines(texts, no, name)
        except ValueError:
            if skip is None:
                raise
            stamps, t, Q, nos = _one_by_one(texts, no, name, skip)
        no += len(lines)
        if stamps:
            yield stamps, t, Q, nos
        if not data:
            return


def _check_format(texts: list[str], first: int, name: str) -> bool:
    """Whether ``texts`` hold a data line; raise where the first one is of another format
    than TUM's (a KITTI matrix row, a CSV or EuRoC line, a header), naming the format."""
    for no, text in enumerate(texts, start=first):
        s = text.strip()
        if not s or s.startswith("#"):
            continue
        parts = s.replace(",", " ").split()
        kind = None
        if any(c.isalpha() and c.lower() != "e" for c in s.replace("nan", "").replace("inf", "")):
            kind = "a header line (a CSV file?)"
        elif len(parts) == 12:
            kind = "12 numbers, a KITTI row (a 3 x 4 pose matrix)"
        elif "," in s and len(parts) != 8:
            kind = f"{len(parts)} comma-separated numbers (a CSV or EuRoC line)"
        if kind is not None:
            raise ValueError(
                f"{name}:{no}: {kind}; dqjax stream reads TUM lines (t x y z qx qy qz qw): "
                "a file of another format replays as a stream with dqjax smooth IN OUT --lag "
                "SECONDS (what the stream would have given, in IN's format)"
            )
        return True
    return False


def _text(line: bytes, name: str, no: int) -> str:
    try:
        return line.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{name}:{no}: not text (UTF-8): is it a binary file?") from None


def _one_by_one(texts: list[str], first: int, name: str, skip: Callable[[str], None]) -> tuple:
    """The lines parsed one at a time, each bad one reported to ``skip`` and left out."""
    from ..tools.io.tum import parse_lines

    stamps, ts, Qs, nos = [], [], [], []
    for k, text in enumerate(texts):
        try:
            s1, t1, Q1, n1 = parse_lines([text], first + k, name)
        except ValueError as e:
            skip(str(e))
            continue
        stamps += s1
        ts.append(t1)
        Qs.append(Q1)
        nos += n1
    if not stamps:
        return [], np.zeros(0), np.zeros((0, 8)), []
    return stamps, np.concatenate(ts), np.concatenate(Qs), nos


class _Run:
    """One stream from lines to standard output: the poses moved to the first one's
    position and clock in float64 (float32 then sees local motion only), pushed, and each
    released one moved back and written."""

    def __init__(
        self, filt: Any, lag: float | int, rate: float | None, name: str, strict: bool = True
    ) -> None:
        """``filt`` None: the default online (:mod:`dqjax.online.default`); ``strict``: a
        timestamp out of order stops the stream (else it is skipped, :meth:`skip`)."""
        self.filt, self.lag, self.rate, self.name = filt, lag, rate, name
        self.stream: Any = None
        self.waiting: list = []  # batches read before the stream is built
        self.stamps: dict[int, str] = {}
        self.count, self.last = 0, -np.inf
        self.early = 0  # poses released before their lag (the buffer overran)
        self.skipped = 0  # bad lines left out (none under --strict: they stop the stream)
        self.strict = strict
        self.header = False
        self.warm: bool | None = None  # the default's warm-up: None before it starts

    def skip(self, message: str) -> None:
        """A bad line left out, with a warning that names it."""
        self.skipped += 1
        print(f"dqjax stream: {message}; line skipped", file=sys.stderr)

    def run(self, batches: Iterator[tuple]) -> None:
        for batch in batches:
            self._take(batch)
        if self.stream is None:
            batch = _joined(self.waiting)
            if len(batch[0]) < 2:
                raise ValueError(f"{self.name}: fewer than 2 poses")
            self._start(batch)
            self._push(batch)
        self._write(self.flush(self.state))
        self._head()
        if self.early:
            print(f"dqjax stream: {self.name}: {self.early} of {self.count} poses were released "
                  "before their lag", file=sys.stderr)  # fmt: skip
        if self.skipped:
            print(f"dqjax stream: {self.name}: {self.skipped} bad line"
                  f"{'s' if self.skipped != 1 else ''} skipped, {self.count} poses written",
                  file=sys.stderr)  # fmt: skip

    def _says(self) -> None:
        """What the default filter does, on standard error: at its start, and where its
        warm-up ends (:mod:`dqjax.online.default`)."""
        from ..online import default

        if self.filt is not None or self.warm is False:
            return
        warming = default.warming(self.state)
        if self.warm is None:
            if self.lag == 0:
                print("dqjax stream: at lag 0 the default filter passes every pose through "
                      "unchanged (its one-sided fits were not reliable on real runs); for a "
                      "causal smoother pass --filter kalman", file=sys.stderr)  # fmt: skip
                self.warm = False
                return
            print(f"dqjax stream: the default filter passes its first {default.WARMUP} poses "
                  f"through unchanged, or its first {default.WARMUP_SECONDS:g} s where that is "
                  f"sooner (at least {default.WARMUP_MIN} poses), then chooses a smoother "
                  "from them and chooses again as more arrive", file=sys.stderr)  # fmt: skip
            self.warm = True
        if not warming:
            st = self.state
            print(f"dqjax stream: warm-up over after {st.first} poses: smoothing with "
                  f"{_short(st.stream.filt)}", file=sys.stderr)  # fmt: skip
            self.warm = False

    def _head(self) -> None:
        if not self.header:
            sys.stdout.write("# timestamp tx ty tz qx qy qz qw\n")
            sys.stdout.flush()
            self.header = True

    def _take(self, batch: tuple) -> None:
        stamps, t, Q, nos = batch
        d = np.diff(np.concatenate([[self.last], t]))
        if np.any(d < 0):
            k = int(np.argmax(d < 0))
            message = (f"{self.name}:{nos[k]}: timestamp {stamps[k]} is before the previous "
                       "one (timestamps must not decrease)")  # fmt: skip
            if self.strict:
                raise ValueError(message)
            keep = t >= np.maximum.accumulate(np.concatenate([[self.last], t]))[1:]
            for k in np.flatnonzero(~keep):
                self.skip(f"{self.name}:{nos[k]}: timestamp {stamps[k]} is before the previous "
                          "one")  # fmt: skip
            stamps = [x for x, ok in zip(stamps, keep, strict=True) if ok]
            t, Q, nos = t[keep], Q[keep], [x for x, ok in zip(nos, keep, strict=True) if ok]
            if not stamps:
                return
            batch = stamps, t, Q, nos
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

        _, t, Q, _ = batch
        self.frame = Local(t[0], Q[0])
        rate = self.rate
        if rate is None and len(t) > 1:
            d = np.diff(t[:FIRST])
            rate = 1.25 / float(d[d > 0].min()) if np.any(d > 0) else None
        self.stream = Stream(self.filt, lag=self.lag, rate=rate)
        self.state = self.stream.init()
        self.one, self.many = self.stream.push, self.stream.push_many  # compiled programs
        self.flush = self.stream.flush
        self._says()

    def _push(self, batch: tuple) -> None:
        from ..online.replay import CHUNK

        stamps, tt, QQ, _ = batch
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

        self._says()
        ready = np.asarray(out.ready).reshape(-1)
        if not ready.any():
            return
        self._head()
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


def _short(filt: Any) -> str:
    """A filter in a few words: its class and its window (bandwidths in seconds)."""
    w = getattr(filt, "window", None)
    bw = getattr(w, "bandwidth", None)
    if bw is None:
        return type(filt).__name__ + (f" ({w})" if w is not None else "")
    b = np.atleast_1d(np.asarray(bw, np.float64))
    what = " / ".join(f"{x:.3g}" for x in b)
    return f"{type(filt).__name__}, bandwidth {what} s" + (
        " (rotation / translation)" if len(b) == 2 else ""
    )


def _joined(batches: list[tuple]) -> tuple[list[str], np.ndarray, np.ndarray, list[int]]:
    """Batches of ``(stamps, t, Q, lines)`` as one."""
    if not batches:
        return [], np.zeros(0), np.zeros((0, 8)), []
    return (
        [x for b in batches for x in b[0]],
        np.concatenate([b[1] for b in batches]),
        np.concatenate([b[2] for b in batches]),
        [x for b in batches for x in b[3]],
    )
