"""``dqjax eval EST GT`` (or ``dqjax eval EST1 EST2 ... --truth GT``, one table): the absolute
and relative pose errors of an estimate against a ground truth, as ``evo_ape`` / ``evo_rpe``
compute them with the same options (evo's association, no alignment unless ``--align``,
consecutive RPE pairs unless ``--all-pairs``); ``--save-results`` writes evo's results file
of the ATE (:mod:`dqjax.tools.io.results`), which ``evo_res`` reads.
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
    e.add_argument(
        "files", nargs="+", metavar="FILE",
        help="EST GT: an estimate and its ground truth (a trajectory file, or FILE:TOPIC); "
             "with --truth GT, one or more estimates, one row each in one table",
    )  # fmt: skip
    e.add_argument("--truth", metavar="GT", help="the ground truth of every estimate given")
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
    e.add_argument(
        "--save-results", metavar="ZIP",
        help="also write each estimate's ATE as evo's results file, which evo_res reads "
             "(needs evo: pip install 'dqjax[evo]'): ZIP for one estimate; for several, a "
             "folder ZIP with each estimate's NAME.zip",
    )  # fmt: skip
    e.add_argument("--force", action="store_true", help="replace results files that exist")
    e.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    check_positive(args, "tol", "delta", "delta_seconds", "delta_distance")
    if args.pairs_from_reference and args.delta_distance is None:
        raise ValueError("--pairs-from-reference applies to --delta-distance only")
    if args.truth is None:
        if len(args.files) != 2:
            raise ValueError(f"give EST GT, or estimates and --truth GT (got {len(args.files)} "
                             "files and no --truth)")  # fmt: skip
        ests, truth = args.files[:1], args.files[1]
    else:
        ests, truth = args.files, args.truth
    many = len(ests) > 1
    if many and (args.times or args.nees):
        raise ValueError("--times and --nees are for one estimate (EST GT)")
    targets = _targets(args, ests)  # the results files, checked before any work
    gt = read(truth, args.truth_format, times=args.truth_times, topic=args.truth_topic,
              stamps=args.stamps)  # fmt: skip
    rows = []
    for spec in ests:
        est = read(spec, args.format, args.drop_first, times=args.times, topic=args.topic,
                   stamps=args.stamps)  # fmt: skip
        r, how, matched = _report(args, est, gt)
        nees = _nees(args, spec, est, gt, *matched) if args.nees else None
        rows.append((spec, est, r, how, nees))
    for (spec, _, r, _, _), path in zip(rows, targets, strict=True):
        if path is not None:
            from ..tools.io import write_results

            write_results(path, r, _name(spec), _name(truth), overwrite=args.force)
    if args.json:
        out = []
        for _, _, r, how, nees in rows:
            extra = {} if nees is None else {"nees": _nees_dict(nees)}
            out.append({**r.as_dict(), "association": how, **extra})
        doc = out[0] if not many else {"truth": truth, "estimates": [
            {"estimate": spec, **o} for (spec, *_), o in zip(rows, out, strict=True)]}  # fmt: skip
        print(json.dumps(doc, indent=2))
    elif many:
        _table(rows, truth, gt)
    else:
        spec, est, r, how, nees = rows[0]
        _print_one(spec, est, truth, gt, r, how, nees)
    for path in targets:
        if path is not None and not args.json:
            print(f"results: {path} (evo_res reads it)")
    return 0


def _targets(args: argparse.Namespace, ests: list[str]) -> list[str | None]:
    """Where ``--save-results`` writes each estimate's results file (``None``: nowhere):
    the ZIP for one estimate, ``ZIP/NAME.zip`` for several; refused before any work where
    one exists (without ``--force``), its folder is missing or two names clash."""
    import os

    if args.save_results is None:
        return [None] * len(ests)
    if len(ests) == 1:
        paths = [args.save_results]
    else:
        os.makedirs(args.save_results, exist_ok=True)
        paths = [os.path.join(args.save_results, f"{_name(s)}.zip") for s in ests]
        if len(set(paths)) < len(paths):
            raise ValueError("--save-results: two estimates have the same name; give them "
                             "different file names")  # fmt: skip
    for p in paths:
        folder = os.path.dirname(os.path.abspath(p))
        if not os.path.isdir(folder):
            raise ValueError(f"--save-results: the folder {folder} does not exist")
        if os.path.exists(p) and not args.force:
            raise ValueError(f"{p} exists; pass --force to replace it")
    return paths


def _name(spec: str) -> str:
    """A file's (or a recording's topic's) name for a table's row and a results file."""
    import os

    path, _, topic = spec.partition(":") if not os.path.exists(spec) else (spec, "", "")
    stem = os.path.splitext(os.path.basename(path.rstrip("/")))[0]
    return stem + (topic.replace("/", "_") if topic else "")


def _report(args: argparse.Namespace, est: Any, gt: Any) -> tuple[Any, str, tuple]:
    """The :func:`~dqjax.metrics.report` of one estimate, how its samples were matched, and
    the times ``--nees`` matches by."""
    from ..tools import metrics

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
    return r, how, matched


_ROWS = (("ATE transl.", "ate_t", 1.0), ("ATE rot [deg]", "ate_r", 180 / np.pi),
         ("RPE transl.", "rpe_t", 1.0), ("RPE rot [deg]", "rpe_r", 180 / np.pi))  # fmt: skip


def _print_one(spec: str, est: Any, truth: str, gt: Any, r: Any, how: str, nees: Any) -> None:
    print(f"{spec} ({est.format}, {len(est.Q)} poses) against {truth} "
          f"({gt.format}, {len(gt.Q)} poses): {r.matched} {how}")  # fmt: skip
    scale = f" (scale {r.scale:.6g})" if r.align == "sim3" else ""
    print(f"aligned: {r.align}{scale}; RPE over {r.delta}, {r.pairing} ({r.rpe_t.n} pairs)")
    print(f"{'':<14}{'RMSE':>12}{'mean':>12}{'median':>12}{'max':>12}")
    for name, key, k in _ROWS:
        s = getattr(r, key).scaled(k)
        print(f"{name:<14}" + "".join(f"{v:>12.6g}" for v in (s.rmse, s.mean, s.median, s.max)))
    print("(translation in the files' length unit)")
    if nees is not None:
        _print_nees(nees)


def _table(rows: list, truth: str, gt: Any) -> None:
    """One row an estimate: its ATE's RMSE, mean, median and max (position), its RPE's
    RMSE (translation and rotation) and the samples matched."""
    r0 = rows[0][2]
    print(f"{len(rows)} estimates against {truth} ({gt.format}, {len(gt.Q)} poses); aligned: "
          f"{r0.align}; RPE over {r0.delta}, {r0.pairing}")  # fmt: skip
    head = ("estimate", "ATE RMSE", "mean", "median", "max", "RPE t RMSE", "RPE r [deg]",
            "matched")  # fmt: skip
    cells = [head]
    for spec, _, r, _, _ in rows:
        a = r.ate_t
        cells.append((_name(spec), *(f"{v:.6g}" for v in (a.rmse, a.mean, a.median, a.max)),
                      f"{r.rpe_t.rmse:.6g}", f"{r.rpe_r.scaled(180 / np.pi).rmse:.6g}",
                      str(r.matched)))  # fmt: skip
    w = [max(len(c[k]) for c in cells) for k in range(len(head))]
    for c in cells:
        rest = (f"  {v:>{wk}}" for v, wk in zip(c[1:], w[1:], strict=True))
        print(f"{c[0]:<{w[0]}}" + "".join(rest))
    print("(ATE of the positions; translation in the files' length unit)")


def _nees(
    args: argparse.Namespace, spec: str, est: Any, gt: Any, t_est: Any, t_gt: Any, tol: float
) -> Any:
    """The NEES of ``--nees`` (:func:`dqjax.consistency.consistency`) with the poses matched
    at ``t_est`` and ``t_gt`` within ``tol`` (their times, or their indices where neither
    file has any); an estimate without covariances is an error that says where they come
    from."""
    if est.cov is None:
        raise ValueError(f"--nees: {spec} has no covariances: write them with dqjax "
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
