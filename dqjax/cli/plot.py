"""``dqjax plot FILE... -o fig.png``: trajectories at a glance (top view, position and
orientation over time), aligned onto a ground truth when one is given (``--truth``), with a
second figure of their errors over time (with the 2-sigma band of a file's covariances,
where it has them: ``dqjax smooth --covariance``)."""

from __future__ import annotations

import argparse
import os
from typing import Any

import numpy as np

from ..geometry.align import MATCH_TOL
from .common import (
    add_format,
    add_times,
    add_topic,
    by_index,
    check_output,
    check_positive,
    labels,
    read,
    save_figure,
    times_for,
)

__all__ = ["add", "run"]


def add(sub: Any, common: argparse.ArgumentParser) -> None:
    q = sub.add_parser("plot", parents=[common], help="plot trajectory files")
    q.add_argument(
        "files", nargs="+", metavar="FILE", help="trajectories to draw (files or FILE:TOPIC)"
    )
    q.add_argument("-o", "--output", required=True, metavar="PNG", help="the figure to write")
    q.add_argument("--truth", metavar="GT", help="a ground truth: drawn, and the error plotted")
    add_format(q)
    add_format(q, "ground truth", "--truth-format")
    add_topic(q, "FILE")
    add_topic(q, "ground truth", "--truth-topic")
    add_times(q, "each FILE", many=True)
    add_times(q, "GT", "--truth-times")
    q.add_argument(
        "--plane",
        choices=["xy", "xz", "yz"],
        help="the top view's axes (default: the two of the largest extent; KITTI's ground is x-z)",
    )
    q.add_argument(
        "--align",
        choices=["se3", "sim3", "origin", "none"],
        default="se3",
        help="drawn onto GT (default se3: a picture in GT's frame; dqjax eval's default is "
        "none, as evo's)",
    )
    q.add_argument(
        "--tol",
        type=float,
        default=MATCH_TOL,
        help=f"seconds within which samples match (default {MATCH_TOL}, evo's)",
    )
    q.add_argument("--title", help="the figure's title (default none)")
    q.add_argument("--force", action="store_true", help="replace the figure if it exists")
    q.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..tools import plot

    check_positive(args, "tol")
    inputs = list(args.files) + ([args.truth] if args.truth else [])
    check_output(args.output, inputs, args.force)
    times = times_for(args.files, args.times, "--times")
    files = [read(p, args.format, times=tf, topic=args.topic, stamps=args.stamps)
             for p, tf in zip(args.files, times, strict=True)]  # fmt: skip
    gt = (
        read(
            args.truth,
            args.truth_format,
            times=args.truth_times,
            topic=args.truth_topic,
            stamps=args.stamps,
        )  # fmt: skip
        if args.truth
        else None
    )
    indexed = False
    if gt is not None:
        files, gts, indexed = by_index(files, args.files, [gt] * len(files),
                                       [args.truth] * len(files))  # fmt: skip
        gt = gts[0]
        if indexed:  # pose k with pose k: integer "times"
            args.tol = 0.5
    timed = gt is not None and gt.t is not None and all(f.t is not None for f in files)
    if timed and not indexed:
        gt = _over_span(gt, files)
    est = _aligned(args, files, gt if timed else None)
    unit = "s" if all(f.t is not None for f in files) and not indexed else "samples"
    title = args.title or ", ".join(est)
    fig = plot.trajectory(
        None, est, truth=None if gt is None else gt.Q, t_truth=None if gt is None else gt.t,
        title=title, time_unit=unit, plane=args.plane,
    )  # fmt: skip
    written = [args.output]
    save_figure(fig, args.output)
    if gt is not None:
        base, ext = os.path.splitext(args.output)
        epath = f"{base}_errors{ext or '.png'}"
        check_output(epath, inputs, args.force)
        covs = {name: f.cov for name, f in zip(est, files, strict=True)}
        fig = plot.errors_over_time(
            None, _matched(args, est, gt, covs), None, title=f"{title} (aligned {args.align})"
        )
        save_figure(fig, epath)
        written.append(epath)
    print("wrote " + ", ".join(written))
    return 0


def _over_span(gt: Any, files: list) -> Any:
    """The ground truth over the estimates' time span only (2 % either side)."""
    lo, hi = min(f.t[0] for f in files), max(f.t[-1] for f in files)
    span = (gt.t >= lo - 0.02 * (hi - lo)) & (gt.t <= hi + 0.02 * (hi - lo))
    return gt.select(np.flatnonzero(span)) if span.sum() >= 2 else gt


def _aligned(args: argparse.Namespace, files: list, gt: Any) -> dict[str, tuple]:
    """Each file's ``(t, Q)`` by its label, aligned onto ``gt`` (timed) unless
    ``--align none``."""
    from ..geometry.align import match
    from ..tools import metrics

    est = {}
    for name, p, f in zip(labels(args.files), args.files, files, strict=True):
        t = np.arange(len(f.Q), dtype=np.float64) if f.t is None else f.t
        Q = np.asarray(f.Q, np.float64)
        if gt is not None and args.align != "none":
            ie, ig = match(f.t, gt.t, args.tol)
            if len(ie) < 3:
                raise ValueError(f"{p}: only {len(ie)} samples within {args.tol} s of the truth")
            T = metrics.alignment(Q[ie], np.asarray(gt.Q, np.float64)[ig], args.align)
            Q = metrics.apply_alignment(T, Q)
        est[name] = (t, Q)
    return est


def _matched(args: argparse.Namespace, est: dict, gt: Any, covs: dict) -> dict[str, tuple]:
    """Each estimate's ``(t, Q, truth)`` at its samples matched to the ground truth, and
    its poses' covariances there where it has them (``covs``: each estimate's, or
    ``None``)."""
    from ..geometry.align import match

    err = {}
    for name, (t, Q) in est.items():
        ie, ig = match(t, gt.t, args.tol)
        if len(ie) == 0:
            raise ValueError(f"{name}: no sample within {args.tol} s of the ground truth")
        cov = () if covs.get(name) is None else (covs[name][ie],)
        err[name] = (t[ie], Q[ie], np.asarray(gt.Q)[ig], *cov)
    return err
