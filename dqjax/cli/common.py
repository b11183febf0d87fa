"""What the commands share: reading a trajectory file or a recording's topic, refusing to
overwrite, writing a figure atomically, names a reader can tell apart, and JAX's set-up for
the commands that compute with it. Nothing here imports JAX: ``dqjax eval`` runs without
it."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..tools.io import FORMATS
from ..tools.io.common import user_mode

__all__ = [
    "add_format",
    "add_times",
    "add_topic",
    "by_index",
    "check_output",
    "labels",
    "read",
    "save_figure",
    "source",
    "start_jax",
]


def add_format(p: argparse.ArgumentParser, what: str = "input", flag: str = "--format") -> None:
    """The ``--format`` option (or ``flag``) of a command that reads ``what``."""
    p.add_argument(flag, choices=FORMATS, help=f"the {what} format (default: guessed)")


def add_topic(p: argparse.ArgumentParser, what: str = "input", flag: str = "--topic") -> None:
    """The ``--topic`` option (or ``flag``) for a recording given as ``what``, and, with the
    first, ``--stamps``."""
    p.add_argument(flag, metavar="T", help=f"the topic, where the {what} is a ROS bag or MCAP "
                   "file (or FILE:T); /tf:PARENT.CHILD composes the transform tree")  # fmt: skip
    if flag == "--topic":
        p.add_argument("--stamps", choices=["header", "recorded"], default="header",
                       help="a recording's times: the header stamps (default) or the "
                       "recording times")  # fmt: skip


def add_times(p: argparse.ArgumentParser, what: str, flag: str = "--times", many: bool = False):
    """A KITTI times file option (``flag``) for ``what``; ``many``: one per file."""
    p.add_argument(flag, metavar="FILE", nargs="+" if many else None,
                   help=f"KITTI: the times file{'s' if many else ''} of {what}"
                   + (", one per file, in the same order" if many else ""))  # fmt: skip


def times_for(paths: Sequence[str], times: Sequence[str] | None, flag: str) -> list:
    """Each of ``paths``'s times file from ``times`` (``None``: none), one per path."""
    if times is None:
        return [None] * len(paths)
    if len(times) != len(paths):
        raise ValueError(f"{flag}: {len(times)} times files for {len(paths)} files; give one "
                         "per file, in the same order")  # fmt: skip
    return list(times)


def by_index(files: Sequence[Any], names: Sequence[str], truths: Sequence[Any],
             truth_names: Sequence[str]) -> tuple[list, list, bool]:  # fmt: skip
    """The estimates and their truths to match by time: as read, where every file has
    timestamps; where none has (KITTI without its times files), each file's pose indices as
    its times (pose ``k`` of an estimate with pose ``k`` of its truth, as evo compares such
    files; lengths must agree), and ``True``. One file with times and its pair without is
    an error that names the option to give."""
    pairs = list(zip(files, names, truths, truth_names, strict=True))
    if all(f.t is not None and g.t is not None for f, _, g, _ in pairs):
        return list(files), list(truths), False
    for f, n, g, gn in pairs:
        if (f.t is None) != (g.t is None):
            missing = n if f.t is None else gn
            raise ValueError(f"{missing} has no timestamps and its pair has: give its times "
                             "file (--times or --truth-times)")  # fmt: skip
        if len(f.Q) != len(g.Q):
            raise ValueError(f"neither file has timestamps, so poses are compared by index, "
                             f"but {n} has {len(f.Q)} poses and {gn} {len(g.Q)}: give the "
                             "times files (--times, --truth-times)")  # fmt: skip
    k = lambda f: f if f.t is not None else type(f)(np.arange(len(f.Q), dtype=np.float64), *f[1:])
    return [k(f) for f in files], [k(g) for g in truths], True


def source(spec: str, topic: str | None = None) -> tuple[str, str | None]:
    """A trajectory given as ``FILE`` or ``FILE:TOPIC`` (a recording's topic; ``topic``
    where the spec names none): the path and the topic (``None`` for a trajectory file)."""
    from ..tools.io import ros

    path = source_path(spec)  # FILE:/topic (the topic itself may hold a colon)
    if path != spec:
        topic = spec[len(path) + 1 :]
    if not ros.is_bag(path):
        if topic is not None:
            raise ValueError(f"{path}: a topic ({topic}) is for ROS bags and MCAP files")
        return path, None
    if topic is None:
        raise ValueError(f"{path} is a recording: name the topic (--topic T or {path}:T); "
                         + _pose_topics(path))  # fmt: skip
    return path, topic


def _pose_topics(path: str) -> str:
    """The topics of a recording that hold poses, in words."""
    from ..tools.io import ros

    found, links = ros.topics(path)
    names = [f"{x.name} ({x.msgtype})" for x in found if x.msgtype in ros.SUPPORTED]
    if links:
        names.append("/tf:PARENT.CHILD (dqjax topics lists the frames)")
    return "its pose topics: " + (", ".join(names) or "none")


def start_jax(args: argparse.Namespace) -> None:
    """Before a command's first JAX computation: the persistent compilation cache (unless
    ``--no-cache``), for every kernel, the small ones too (a command's run is short, and
    each small compilation is a noticeable part of it). XLA's faster-compiling CPU emitter
    (:func:`dqjax.tools.compilation.fast_compile`, which the test suite uses) is not: its
    probe of the flag costs a first run more than it saves a command."""
    from ..tools import compilation

    if not args.no_cache:
        compilation.use_cache(min_compile_seconds=0.0)


def read(
    spec: str,
    fmt: str | None = None,
    drop_first: bool = False,
    times: str | None = None,
    topic: str | None = None,
    stamps: str = "header",
):
    """A trajectory file (:func:`dqjax.io.read`) or a recording's topic (``FILE:TOPIC`` or
    ``topic``; :func:`dqjax.io.read_bag`), its first pose dropped if asked."""
    from ..tools import io

    path, topic = source(spec, topic)
    if topic is None and times is None and (fmt or io.guess(path)) == "kitti":
        beside = io.times_path(path)  # KITTI's times file, where it is beside the poses
        if os.path.isfile(beside):
            times = beside
            print(f"{spec}: its times from {beside}", file=sys.stderr)
    if topic is None:
        f = io.read(path, fmt, times=times)
    elif fmt is not None or times is not None:
        raise ValueError(f"{path} is a recording: --format and --times are for trajectory files")
    else:
        f = io.read_bag(path, topic, stamps=stamps).poses
    if f.unit != "s":
        word = {"ms": "milliseconds", "us": "microseconds", "ns": "nanoseconds"}[f.unit]
        print(f"{spec}: its timestamps are {word} (the first {f.stamps[0]}), read as such; "
              f"a file written in its format keeps them in {word}", file=sys.stderr)  # fmt: skip
    if f.t is not None and len(f.t) > 1:
        same = int(np.count_nonzero(np.diff(f.t) == 0))
        if same:
            print(f"{spec}: warning: {same} duplicate timestamps (poses at the same time as "
                  "the one before; taken as simultaneous samples)", file=sys.stderr)  # fmt: skip
    if drop_first:
        if len(f.Q) < 3:
            raise ValueError(f"{path}: too few poses to drop the first")
        f = f.select(np.arange(1, len(f.Q)))
    return f


def check_positive(args: argparse.Namespace, *names: str) -> None:
    """Refuses, before any work, an option among ``names`` (``tol`` for ``--tol``) that is
    given and not a positive number."""
    for name in names:
        v = getattr(args, name, None)
        if v is not None and not v > 0:
            raise ValueError(f"--{name.replace('_', '-')} must be positive, got {v}")


def check_output(out: str, inputs: Sequence[str], force: bool, folder: bool = False) -> None:
    """Refuses, before any work, an output that is one of the inputs (even with
    ``--force``), that exists, that is an existing folder (unless ``folder``: a ROS 2 bag is
    one), or whose folder does not exist."""
    where = os.path.dirname(os.path.abspath(out))
    if not os.path.isdir(where):
        raise ValueError(f"the output {out}: its folder {where} does not exist")
    if os.path.isdir(out) and not folder:
        raise ValueError(f"the output {out} is a folder; name a file")
    for i in (source_path(x) for x in inputs):
        same = os.path.exists(out) and os.path.exists(i) and os.path.samefile(out, i)
        if same or os.path.abspath(out) == os.path.abspath(i):
            raise ValueError(f"the output {out} is the input {i}; write elsewhere")
    if os.path.exists(out) and not force:
        raise FileExistsError(f"{out} exists; pass --force to replace it")


def source_path(spec: str) -> str:
    """The path of ``FILE`` or ``FILE:TOPIC``: the longest prefix before a colon that
    exists (a topic may lack its leading slash, or hold colons itself)."""
    if os.path.exists(spec):
        return spec
    cuts = [k for k in range(len(spec) - 1, 0, -1) if spec[k] == ":"]  # longest first
    return next((spec[:k] for k in cuts if os.path.exists(spec[:k])), spec)


def save_figure(fig: Any, path: str) -> None:
    """Writes a matplotlib figure through a temporary file in the same folder, then renames
    it into place (a failed write leaves nothing)."""
    folder = os.path.dirname(os.path.abspath(path))
    ext = os.path.splitext(path)[1] or ".png"
    fd, tmp = tempfile.mkstemp(prefix=".dqjax-", suffix=ext, dir=folder)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=150, bbox_inches="tight", format=ext[1:])
        user_mode(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def labels(paths: Sequence[str]) -> list[str]:
    """Names for ``paths`` that tell them apart: the file names, or, where two files share
    a name, as many trailing folders as make them differ."""
    parts = [os.path.normpath(p).split(os.sep) for p in paths]
    depth = 1
    while True:
        names = [os.sep.join(q[-depth:]) for q in parts]
        if len(set(names)) == len(names) or depth >= max(map(len, parts)):
            return names
        depth += 1
