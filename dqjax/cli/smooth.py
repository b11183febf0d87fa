"""``dqjax smooth IN OUT``: a trajectory file smoothed (the default filter, one given by
``--filter``, or one saved by ``dqjax tune``), written in the input's format and precision
(or ``--out-format``), optionally at other times (``--at``). A recording's topic
(``IN --topic T`` or ``IN:T``) is written to a new recording (``OUT`` a ``.bag``, an
``.mcap`` file or a folder): the input's messages copied, the smoothed poses as a new topic
(``--out-topic``); or to a trajectory file (``OUT`` another name, TUM unless
``--out-format`` or ``.csv`` says otherwise)."""

from __future__ import annotations

import argparse
import os
import sys
from typing import Any

import numpy as np

from ..tools.io import FORMATS
from .common import add_format, add_topic, check_output, read, source, start_jax

__all__ = ["add", "run", "add_filter", "make_filter"]

FILTERS = ("auto", "loess", "pca", "wpca", "irls", "kalman")


def add(sub: Any, common: argparse.ArgumentParser) -> None:
    s = sub.add_parser("smooth", parents=[common], help="smooth a trajectory file")
    s.add_argument(
        "input", metavar="IN", help="the trajectory: a file, or FILE:TOPIC of a recording"
    )
    s.add_argument(
        "output", metavar="OUT", nargs="?", help="the smoothed trajectory (a file, or a recording)"
    )
    s.add_argument("-o", dest="output_opt", metavar="OUT", help="the output file (or OUT)")
    add_format(s)
    add_topic(s)
    s.add_argument("--out-topic", metavar="T", help="a recording's new topic (default T/smoothed)")
    s.add_argument(
        "--out-format",
        choices=FORMATS,
        help="the output format (default: the input's; kitti writes the times "
        "beside it: OUT's name with its extension replaced by .times.txt, where every "
        "command finds it)",
    )
    s.add_argument("--times", metavar="FILE",
                   help="KITTI: the times file of IN (default: IN's name with .times.txt, "
                   "where it exists)")  # fmt: skip
    add_filter(s, FILTERS, "default: auto, each block's bandwidth chosen from the data")
    s.add_argument(
        "--at",
        metavar="TIMES",
        help="the smoothed trajectory at these times instead (a file of one time per line, "
        "or a trajectory whose timestamps to use; loess or the default)",
    )
    s.add_argument(
        "--extrapolate", action="store_true", help="with --at: allow times outside IN's span"
    )
    lag = s.add_mutually_exclusive_group()
    lag.add_argument(
        "--lag", type=float, metavar="SECONDS",
        help="as a live stream of this lag would have given it (dqjax.online); to a "
        "recording, each new message at the time its pose was out",
    )  # fmt: skip
    lag.add_argument("--lag-frames", type=int, metavar="K", help="the lag in poses instead")
    s.add_argument("--no-timestamps", action="store_true", help="ignore the file's timestamps")
    s.add_argument("--quiet", action="store_true", help="no progress bar (shown on a terminal)")
    s.add_argument("--force", action="store_true", help="replace OUT if it exists")
    s.add_argument(
        "--covariance", action="store_true",
        help="also write each pose's covariance (the default and the windowed filters): "
             "beside OUT (OUT's name, .cov.txt, with the one-frame increments'), or in a "
             "recording's new topic (PoseWithCovarianceStamped, or Odometry for one, in ROS's "
             "convention)",
    )  # fmt: skip
    s.add_argument(
        "--noise", type=float, nargs=6, metavar=("RX", "RY", "RZ", "TX", "TY", "TZ"),
        help="with --covariance: the poses' noise, six standard deviations (rotation in "
             "radians, then translation in the file's unit, in the body frame), instead of "
             "the noise model read from the data (keyframes, which give none)",
    )  # fmt: skip
    s.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..tools import io

    if args.window is not None and (args.window < 3 or args.window % 2 == 0):
        raise ValueError(f"--window must be an odd number of poses, 3 or more; got {args.window}")
    out_path = args.output_opt or args.output
    if out_path is None:
        raise ValueError("give the output file (OUT or -o OUT)")
    if args.output_opt and args.output:
        raise ValueError("give the output once (OUT or -o OUT, not both)")
    path, topic = source(args.input, args.topic)
    to_bag = _check_outputs(args, out_path, path, topic)
    start_jax(args)
    filt, what = make_filter(args)  # every setting checked before the input is read
    t_at = _query_times(args.at) if args.at else None
    f = read(args.input, args.format, times=args.times, topic=args.topic, stamps=args.stamps)
    t = None if args.no_timestamps else f.t
    _check_input(args, f, t, t_at, filt)
    if args.format is None:  # the guess, reported once the input is known to be usable
        print(f"{args.input}: {f.format} ({len(f.Q)} poses)", file=sys.stderr)
    bar = None if args.quiet else f"smoothing {os.path.basename(args.input)}"
    recorded = cov = None
    if args.lag is not None or args.lag_frames is not None:
        out, released = _live(args, f, t)
        t_out, unchanged = f.t, False
        what = f"{what}, as a stream of lag {_lag_words(args)} gave it"
        if to_bag:  # each new message when its pose was out
            recorded = io.read_bag(path, topic).recorded[released]
    else:
        out, t_out, what, unchanged, cov = _smoothed(args, f, t, t_at, filt, what, bar)
    if to_bag:
        new = io.write_bag(path, out_path, topic, np.asarray(out, np.float64),  # type: ignore[arg-type]
                           out_topic=args.out_topic, overwrite=args.force, recorded=recorded,
                           covariance=None if cov is None else cov.poses)  # fmt: skip
        also = ", with each pose's covariance" if cov is not None else ""
        print(f"smoothed {len(f.Q)} poses ({what}) -> {out_path}, topic {new}{also}")
        return 0
    fmt = args.out_format or _format_for(out_path, None if topic is not None else f.format)
    cov_path = None
    if args.covariance:
        cov_path = io.covariance_path(out_path)
        io.write_covariance(cov_path, f.t if f.t is not None else np.arange(len(f.Q), dtype=float),
                            cov.poses, overwrite=args.force,
                            increments=cov.increments)  # fmt: skip
    if unchanged and topic is None and fmt in (None, f.format):  # the input, byte for byte
        with open(path, encoding="utf-8", newline="") as fh:
            io.common.atomic_write(out_path, fh.read(), overwrite=args.force)
        print(f"left the {len(f.Q)} poses as they are ({what}) -> {out_path}, a copy of the input")
        return 0
    kitti = (fmt or f.format) == "kitti"  # the output's format: given, or the input's
    times = io.times_path(out_path) if kitti and t_out is not None else None
    fmt = io.write(out_path, t_out, np.asarray(out), fmt, like=f, times=times,
                   overwrite=args.force)  # fmt: skip
    also = (f", its times in {times}" if times else "") + (f", covariances in {cov_path}"
                                                           if cov_path else "")  # fmt: skip
    print(f"smoothed {len(f.Q)} poses ({what}) -> {out_path} ({fmt}{also})")
    return 0


def _check_outputs(args: argparse.Namespace, out_path: str, path: str, topic: str | None) -> bool:
    """The outputs and the options that go with them, checked before any work; whether the
    output is a recording."""
    from ..tools import io

    path, topic = source(args.input, args.topic)
    check_output(out_path, [args.input], args.force, folder=topic is not None)
    to_bag = topic is not None and _is_recording(out_path)
    if topic is None and out_path.endswith((".bag", ".mcap")):
        raise ValueError(
            f"{out_path} names a recording, but {args.input} is a trajectory file: a recording "
            "is written from one (IN a .bag, .mcap or folder with --topic); name a trajectory "
            "file as OUT (.tum, .txt, .csv)"
        )
    if args.out_topic and not to_bag:
        raise ValueError("--out-topic is for a recording's output (OUT a .bag, .mcap or folder)")
    if to_bag and (args.at or args.out_format):
        raise ValueError("--at and --out-format write a trajectory file: name one as OUT")
    if to_bag:
        io.ros.output_kind(path, out_path)  # before the work: an output the input cannot be
    if args.noise is not None:
        if not args.covariance:
            raise ValueError("--noise is the poses' noise of --covariance: give both")
        if not all(np.isfinite(v) and v >= 0 for v in args.noise):
            raise ValueError(f"--noise must be six standard deviations of 0 or more; got "
                             f"{' '.join(f'{v:g}' for v in args.noise)}")  # fmt: skip
    if args.covariance:
        if args.at or args.lag is not None or args.lag_frames is not None:
            raise ValueError("--covariance is of the poses at their samples (not with --at or "
                             "a stream's lag)")  # fmt: skip
        if not to_bag:
            check_output(io.covariance_path(out_path), [args.input], args.force)
    if args.out_format == "kitti" or (args.out_format is None and not to_bag
                                      and _kitti_in(args, path, topic)):  # fmt: skip
        check_output(io.times_path(out_path), [args.input], args.force)  # before the work too
    return to_bag


def _kitti_in(args: argparse.Namespace, path: str, topic: str | None) -> bool:
    """Whether the input is a KITTI file (its format given or guessed) with times (given,
    or beside it), so that a KITTI output gets a times file too."""
    from ..tools import io

    if topic is not None or (args.format or io.guess(path)) != "kitti":
        return False
    return args.times is not None or os.path.isfile(io.times_path(path))


def _is_recording(out: str) -> bool:
    """Whether the output names a recording: a ``.bag``, an ``.mcap`` file, a folder (a
    ROS 2 bag: no extension, or an existing folder)."""
    return out.endswith((".bag", ".mcap")) or os.path.isdir(out) or not os.path.splitext(out)[1]


def _format_for(out: str, given: str | None = None) -> str | None:
    """The format of a trajectory file written from poses in format ``given`` (``None``: a
    recording's): CSV for a ``.csv`` name (unless the input is CSV or EuRoC already), else
    the input's (``None``), and TUM for a recording's."""
    if out.endswith(".csv") and given not in ("csv", "euroc"):
        return "csv"
    return None if given is not None else "tum"


def add_filter(s: argparse.ArgumentParser, choices: tuple[str, ...], what: str) -> None:
    """The options that describe a filter (:func:`make_filter`): ``--filter`` of
    ``choices`` (its help ``what``), ``--params``, ``--window``, ``--bandwidth``,
    ``--space``."""
    s.add_argument("--filter", "--method", dest="filter", choices=choices, help=what)
    s.add_argument("--params", metavar="JSON", help="a filter saved by dqjax tune")
    s.add_argument("--window", type=int, help="poses per window (default 19)")
    s.add_argument(
        "--bandwidth", type=float, metavar="SECONDS", help="loess: the kernel half-width"
    )
    s.add_argument("--space", choices=["dual", "split"], help="with --filter (default dual)")


def make_filter(args: argparse.Namespace) -> tuple[Any, str]:
    """The filter that ``--filter``/``--window``/``--bandwidth``/``--space``/``--params``
    describe, and its description in words."""
    from .. import filters

    shaped = args.window is not None or args.space is not None or args.bandwidth is not None
    method = args.filter
    if args.params:
        if method or shaped:
            raise ValueError(
                "--params gives the whole filter: drop --filter/--window/--bandwidth/--space"
            )
        filt = filters.load(args.params)
        return filt, f"{type(filt).__name__} from {args.params}"
    if method in (None, "auto"):
        if shaped:
            raise ValueError(
                "the default filter chooses its own bandwidths: --window, --bandwidth and "
                "--space need --filter"
            )
        return filters.Auto(), "default"
    if method == "kalman":
        if shaped:
            raise ValueError("--filter kalman has no window, bandwidth or space")
        return filters.Kalman(), "kalman"
    kw: dict = dict(space=args.space or "dual", window=19 if args.window is None else args.window)
    words = [f"space {kw['space']}", f"window {kw['window']}"]
    if args.bandwidth is not None:
        if not args.bandwidth > 0:
            raise ValueError(f"--bandwidth must be positive (seconds), got {args.bandwidth}")
        if method != "loess":
            raise ValueError("--bandwidth is the loess kernel's half-width: use --filter loess")
        # the kernel windows; --window, where given, is the number of poses gathered
        kw["window"] = filters.Seconds(args.bandwidth, args.window)
        words[1:] = [f"bandwidth {args.bandwidth} s"] + (
            [] if args.window is None else [f"gathering {args.window} poses"]
        )
    filt = filters.make(method, **kw)
    return filt, f"{method}, " + ", ".join(words)


def _smoothed(
    args: argparse.Namespace, f: Any, t: Any, t_at: Any, filt: Any, what: str, bar: str | None
):
    """The smoothed poses, their times, the words for the summary line, whether the filter
    left every pose as it is (the default, where it smooths neither block), and the
    covariances (``--covariance``, else ``None``); ``t_at``:
    the times of ``--at`` (read before the work) or ``None``; ``bar``: the progress bar's
    description (``None``: none)."""
    from .. import smooth

    if t_at is not None:
        t_out = t_at
        out = smooth(f.Q, filt, timestamps=t, at=t_out, extrapolate=args.extrapolate,
                     progress=bar)  # fmt: skip
        return out, t_out, what + f", at the {len(t_out)} times of {args.at}", False, None
    if args.covariance:
        given = True if args.noise is None else np.diag(np.square(args.noise))
        out, report, cov = smooth(f.Q, filt, timestamps=t, progress=bar, report=True,
                                  covariance=given)  # fmt: skip
    else:
        (out, report), cov = smooth(f.Q, filt, timestamps=t, progress=bar, report=True), None
    if cov is not None and f.cov is not None:
        cov = _kept(cov, f, report)
    if report is None:
        return out, f.t, what, False, cov
    return out, f.t, f"{what}: {report}", report.unchanged, cov  # what the filter chose


def _kept(cov: Any, f: Any, report: Any) -> Any:
    """The covariances written for the input ``f`` that carries its own (a recording's
    messages, or a covariance file beside it): a block the default left as it is keeps the
    input's (its variances, and their cross terms where both blocks are left alone: then
    the input's covariances whole, the increments' too where it has them); a smoothed
    block's are the smoother's, and the cross terms between a kept and a smoothed block are
    not known (0). A filter given by name smooths both blocks: the smoother's."""
    if report is None or not hasattr(report, "rotation"):
        return cov
    kept = [not report.rotation.smoothed, not report.translation.smoothed]
    if not any(kept):
        return cov
    C_in = np.asarray(f.cov, np.float64)
    if all(kept):
        inc = cov.increments if f.cov_increments is None else np.asarray(f.cov_increments)
        return cov._replace(poses=C_in.copy(), increments=inc)
    P = np.array(cov.poses, np.float64)
    b = slice(0, 3) if kept[0] else slice(3, 6)
    other = slice(3, 6) if kept[0] else slice(0, 3)
    P[:, b, :] = 0.0
    P[:, :, b] = 0.0
    P[:, b, b] = C_in[:, b, b]
    P[:, b, other] = P[:, other, b] = 0.0
    return cov._replace(poses=P)


def _check_input(args: argparse.Namespace, f: Any, t: Any, t_at: Any, filt: Any) -> None:
    """What can be checked of the input before any work, each error naming the input."""
    live = args.lag is not None or args.lag_frames is not None
    need = 2 if live else filt.min_poses
    if len(f.Q) < need:
        which = "the default filter chooses from" if need > 2 else "smoothing needs"
        fewer = " (or name a filter: --filter kalman takes 2)" if need > 2 else ""
        raise ValueError(
            f"{args.input}: {len(f.Q)} pose{'s' if len(f.Q) != 1 else ''}; {which} at least "
            f"{need}: give a longer trajectory{fewer}"
        )
    if t is not None and len(t) > 1 and not np.any(np.diff(t) > 0):
        raise ValueError(
            f"{args.input}: its {len(t)} timestamps are all equal ({float(t[0]):.9g} s), so they "
            "span no time: give the poses' own times, or --no-timestamps (the poses by index)"
        )
    if args.bandwidth is not None and t is None:
        raise ValueError(f"--bandwidth is in seconds: {args.input} has no timestamps")
    if t_at is None:
        return
    if t is None:
        raise ValueError(f"--at needs the input's timestamps: {args.input} has none")
    if args.lag is not None or args.lag_frames is not None:
        raise ValueError("--lag replays a stream: it needs the timestamps, and not --at")
    lo, hi = float(np.min(t_at)), float(np.max(t_at))
    if not args.extrapolate and (lo < t[0] or hi > t[-1]):
        raise ValueError(
            f"--at {args.at}: times {lo:.6f} to {hi:.6f} s reach outside {args.input}'s span "
            f"[{t[0]:.6f}, {t[-1]:.6f}] s (pass --extrapolate to allow it)"
        )


def _live(args: argparse.Namespace, f: Any, t: Any) -> tuple[np.ndarray, np.ndarray]:
    """The poses a live stream of ``--lag``/``--lag-frames`` would have given
    (:func:`dqjax.online.replay`), and the index of the pose that released each."""
    from ..filters import Kalman
    from ..online import replay

    if t is None or args.at:
        raise ValueError("--lag replays a stream: it needs the timestamps, and not --at")
    lag = args.lag if args.lag is not None else args.lag_frames
    if lag < 0:
        raise ValueError(f"the lag must be at least 0, got {lag}")
    filt = None if args.filter in (None, "auto") and args.params is None else make_filter(args)[0]
    if args.filter == "kalman":  # beyond lag 0, the fixed-lag smoother
        filt = Kalman(rts=lag > 0)
    d = np.diff(t)
    rate = 1.25 / float(d[d > 0].min()) if np.any(d > 0) else None
    return replay(f.Q, t, filt, lag=lag, rate=rate)


def _lag_words(args: argparse.Namespace) -> str:
    return f"{args.lag} s" if args.lag is not None else f"{args.lag_frames} poses"


def _query_times(path: str) -> np.ndarray:
    """The times of ``--at``: a file of one time per line (seconds), or a trajectory file
    in any format (its timestamps)."""
    from ..tools import io

    with open(path, encoding="utf-8") as fh:
        first = next((ln.strip() for ln in fh if ln.strip() and not ln.startswith("#")), "")
    if first and len(first.replace(",", " ").split()) == 1:
        return io.read_times(path)[0]
    g = io.read(path)
    if g.t is None:
        raise ValueError(f"--at {path}: a {g.format} file without timestamps")
    return g.t
