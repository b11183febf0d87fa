"""``dqjax eval EST GT``: the absolute and relative pose errors of an estimate against a
ground truth, as ``evo_ape`` / ``evo_rpe`` compute them with the same options (evo's
association, no alignment unless ``--align``, consecutive RPE pairs unless ``--all-pairs``).
NumPy only: no JAX is imported unless ``--resample-truth`` asks for a loess fit of the
truth."""

from __future__ import annotations

import argparse
import json
from typing import Any

import numpy as np

from ..geometry.align import MATCH_TOL
from .common import add_format, add_times, add_topic, by_index, check_positive, read, start_jax

__all__ = ["add", "run"]


def add(sub: Any, common: argparse.ArgumentParser) -> None:
    e = sub.add_parser(
        "eval", parents=[common], help="ATE and RPE of an estimate against a ground truth"
    )
    e.add_argument("estimate", metavar="EST", help="the estimate: a trajectory file, or FILE:TOPIC")
    e.add_argument("truth", metavar="GT", help="its ground truth: a trajectory file, or FILE:TOPIC")
    add_format(e, "estimate")
    add_format(e, "ground truth", "--truth-format")
    add_topic(e, "estimate")
    add_topic(e, "ground truth", "--truth-topic")
    e.add_argument(
        "--align",
        choices=["none", "se3", "sim3", "origin"],
        default="none",
        help="align the estimate to the truth first: none (default, as evo), se3 rigid (evo's "
        "-a), sim3 with scale (-as, for monocular estimates) or origin (the first poses made "
        "equal, --align_origin)",
    )
    g = e.add_mutually_exclusive_group()
    g.add_argument("--delta", type=int, default=1, help="RPE over N matched samples (default 1)")
    g.add_argument("--delta-seconds", type=float, metavar="S", help="RPE over S seconds")
    g.add_argument("--delta-distance", type=float, metavar="D",
                   help="RPE over consecutive pairs D length units of EST's path apart (KITTI's "
                   "10 m; evo's --delta_unit m)")  # fmt: skip
    e.add_argument(
        "--all-pairs",
        action="store_true",
        help="RPE over every pair a delta apart (evo's --all_pairs), not the consecutive "
        "pairs (default, as evo)",
    )
    e.add_argument(
        "--pairs-from-reference",
        action="store_true",
        help="with --delta-distance: the pairs along GT's path, not EST's (evo's "
        "--pairs_from_reference; a smoothed path is shorter than a jittery one)",
    )
    add_times(e, "EST")
    add_times(e, "GT", "--truth-times")
    e.add_argument(
        "--tol",
        type=float,
        default=MATCH_TOL,
        help=f"seconds within which samples match (default {MATCH_TOL}, evo's)",
    )
    e.add_argument(
        "--resample-truth",
        nargs="?",
        type=int,
        const=5,
        metavar="N",
        help="evaluate GT at EST's timestamps (a degree-2 loess fit over N samples, default "
        "5) instead of matching the nearest GT sample within --tol; EST samples outside "
        "GT's span are left out",
    )
    e.add_argument("--drop-first", action="store_true", help="drop EST's first pose")
    e.add_argument(
        "--nees", action="store_true",
        help="also how well EST's covariances hold (the covariance file beside it, or a topic "
             "that carries them): the NEES of the poses (after --align) and of the one-frame "
             "increments, with their chi-square bounds",
    )  # fmt: skip
    e.add_argument("--json", action="store_true", help="print the figures as JSON")
    e.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from ..tools import metrics

    check_positive(args, "tol", "delta", "delta_seconds", "delta_distance")
    if args.pairs_from_reference and args.delta_distance is None:
        raise ValueError("--pairs-from-reference applies to --delta-distance only")
    est = read(args.estimate, args.format, args.drop_first, times=args.times, topic=args.topic,
               stamps=args.stamps)  # fmt: skip
    gt = read(args.truth, args.truth_format, times=args.truth_times, topic=args.truth_topic,
              stamps=args.stamps)  # fmt: skip
    t_est, Q_est, t_gt, Q_gt, tol, how = _by_index(args, est, gt)
    matched = (t_est, t_gt, tol)  # the times --nees matches by (the indices, where none)
    if args.resample_truth:
        start_jax(args)
        t_est, Q_est, Q_gt, left = _resample(est, gt, args.resample_truth)
        t_gt = t_est
        how = f"GT resampled at EST's times (loess, {args.resample_truth} samples)"
        how += f", {left} outside GT's span left out" if left else ""
    r = metrics.report(
        t_est, Q_est, t_gt, Q_gt, align=args.align, delta=args.delta,
        delta_seconds=args.delta_seconds, delta_distance=args.delta_distance,
        all_pairs=args.all_pairs, pairs_from_reference=args.pairs_from_reference, tol=tol,
    )  # fmt: skip
    nees = _nees(args, est, gt, *matched) if args.nees else None
    if args.json:
        extra = {} if nees is None else {"nees": _nees_dict(nees)}
        print(json.dumps({**r.as_dict(), "association": how, **extra}, indent=2))
        return 0
    print(f"{args.estimate} ({est.format}, {len(est.Q)} poses) against {args.truth} "
          f"({gt.format}, {len(gt.Q)} poses): {r.matched} {how}")  # fmt: skip
    scale = f" (scale {r.scale:.6g})" if r.align == "sim3" else ""
    print(f"aligned: {r.align}{scale}; RPE over {r.delta}, {r.pairing} ({r.rpe_t.n} pairs)")
    print(f"{'':<14}{'RMSE':>12}{'mean':>12}{'median':>12}{'max':>12}")
    deg = 180 / np.pi
    for name, s, k in (
        ("ATE transl.", r.ate_t, 1.0),
        ("ATE rot [deg]", r.ate_r, deg),
        ("RPE transl.", r.rpe_t, 1.0),
        ("RPE rot [deg]", r.rpe_r, deg),
    ):
        s = s.scaled(k)
        print(f"{name:<14}" + "".join(f"{v:>12.6g}" for v in (s.rmse, s.mean, s.median, s.max)))
    print("(translation in the files' length unit)")
    if nees is not None:
        _print_nees(nees)
    return 0


def _nees(args: argparse.Namespace, est: Any, gt: Any, t_est: Any, t_gt: Any, tol: float) -> Any:
    """The NEES of ``--nees`` (:func:`dqjax.consistency.consistency`) with the poses matched
    at ``t_est`` and ``t_gt`` within ``tol`` (their times, or their indices where neither
    file has any); an estimate without covariances is an error that says where they come
    from."""
    if est.cov is None:
        raise ValueError(f"--nees: {args.estimate} has no covariances: write them with dqjax "
                         "smooth --covariance (a .cov.txt beside it, or a recording's topic), "
                         "or read a topic that carries them")  # fmt: skip
    if t_est is None or t_gt is None:
        raise ValueError("--nees matches the poses by their times: both files need them")
    start_jax(args)
    from ..tools import consistency

    return consistency.consistency(t_est, est.Q, est.cov, t_gt, gt.Q, align=args.align,
                                   increments=est.cov_increments, tol=tol)  # fmt: skip


def _nees_dict(c: Any) -> dict:
    out: dict = {"matched": c.matched, "align": c.align}
    for what in ("poses", "increments"):
        blocks = getattr(c, what)
        out[what] = None if blocks is None else {k: b._asdict() for k, b in blocks.items()}
    return out


def _print_nees(c: Any) -> None:
    print(f"\nNEES ({c.matched} poses; calibrated: the mean within its bounds, 95 % inside)")
    rows, missing = [], []
    for what, blocks in (("pose", c.poses), ("increment", c.increments)):
        if blocks is None:
            missing.append(what)
            continue
        for name, b in blocks.items():
            label = f"{what} {name}" if name != "pose" else f"{what} (both)"
            lo, hi = b.bounds
            rows.append((label, str(b.dof), f"{b.mean:.3f}", f"{lo:.3f}-{hi:.3f}",
                         f"{100 * b.inside:.1f}%"))  # fmt: skip
    head = ("", "dof", "mean", "bounds of the mean", "inside 95 %")
    # each column as wide as its widest cell, two spaces apart: aligned at any magnitude
    w = [max(len(r[k]) for r in (head, *rows)) for k in range(len(head))]
    for r in (head, *rows):
        print(
            f"{r[0]:<{w[0]}}" + "".join(f"  {v:>{wk}}" for v, wk in zip(r[1:], w[1:], strict=True))
        )
    for what in missing:
        print(f"{what}s: no covariances of them (the .cov.txt of dqjax smooth --covariance "
              "has them; a ROS message carries a pose's only)")  # fmt: skip
    print(f"(the poses aligned: {c.align}; the increments need no alignment. A smoothed "
          "pose's covariance is its error about the estimate's own path, not the estimator's "
          "drift, so against a truth a drifting estimate's poses read a large NEES; its "
          "increments' is the figure to trust)")  # fmt: skip


def _by_index(args: argparse.Namespace, est: Any, gt: Any) -> tuple:
    """The times to match by (``t_est, Q_est, t_gt, Q_gt, tol, how``): the files' own, or,
    where neither has any, the pose indices (:func:`~dqjax.cli.common.by_index`)."""
    (e,), (g,), indexed = by_index([est], ["EST"], [gt], ["GT"])
    if not indexed:
        return est.t, est.Q, gt.t, gt.Q, args.tol, f"associated within {args.tol:g} s"
    if args.resample_truth or args.delta_seconds is not None:
        raise ValueError("--resample-truth and --delta-seconds need timestamps (--times, "
                         "--truth-times)")  # fmt: skip
    return e.t, e.Q, g.t, g.Q, 0.5, "matched by index (no timestamps)"


def _resample(est: Any, gt: Any, window: int):
    """The ground truth evaluated at the estimate's timestamps by a degree-2 loess fit over
    ``window`` samples (``smooth(..., at=)``), instead of the nearest sample: the estimate's
    samples inside the truth's span, their poses, the truth there, and how many were left
    out."""
    from .. import filters, smooth

    if window < 3 or window % 2 == 0:
        raise ValueError(f"--resample-truth takes an odd number of samples >= 3, got {window}")
    if len(gt.Q) < window:
        raise ValueError(f"--resample-truth {window}: GT has only {len(gt.Q)} poses")
    inside = (est.t >= gt.t[0]) & (est.t <= gt.t[-1])
    if inside.sum() < 3:
        raise ValueError(
            f"only {int(inside.sum())} estimate samples lie inside GT's time span "
            f"[{gt.t[0]:.6f}, {gt.t[-1]:.6f}] s; check that both files use the same clock"
        )
    t = est.t[inside]
    ref = smooth(gt.Q, filters.Loess(window, degree=2), timestamps=gt.t, at=t)
    return t, est.Q[inside], np.asarray(ref), int((~inside).sum())
