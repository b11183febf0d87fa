"""``dqjax tune EST... --truth GT... -o tuned.json``: a filter learned (optax) from
estimates and their ground truth, started from each block chosen with the truth
(:mod:`dqjax.tune.start`; or ``--start``), with a table of each run's figures before and
after, saved as JSON for ``dqjax smooth --params``."""

from __future__ import annotations

import argparse
import os
from typing import Any

import numpy as np

from ..geometry.align import MATCH_TOL
from ..tune import LEARNING_RATE, STEPS
from .common import (
    add_format,
    add_times,
    add_topic,
    by_index,
    check_output,
    check_positive,
    labels,
    read,
    start_jax,
    times_for,
)

__all__ = ["add", "run"]


def add(sub: Any, common: argparse.ArgumentParser) -> None:
    t = sub.add_parser(
        "tune", parents=[common], help="learn a filter from estimates and their ground truth"
    )
    t.add_argument("estimates", nargs="+", metavar="EST", help="estimate files")
    t.add_argument(
        "--truth",
        nargs="+",
        required=True,
        metavar="GT",
        help="one ground-truth file per estimate, in the same order",
    )
    t.add_argument(
        "-o", "--output", required=True, metavar="JSON", help="the tuned filter to write"
    )
    add_format(t)
    add_topic(t, "estimate")
    add_topic(t, "ground truth", "--truth-topic")
    add_times(t, "each EST", many=True)
    add_times(t, "each GT", "--truth-times", many=True)
    t.add_argument(
        "--loss",
        default="rpe",
        choices=["rpe", "ate", "abs"],
        help="rpe (default): relative pose error over 1 frame and 1 s",
    )
    t.add_argument("--steps", type=int, default=STEPS, help=f"optimisation steps (default {STEPS})")
    t.add_argument("--lr", type=float, default=LEARNING_RATE,
                   help=f"adam learning rate (default {LEARNING_RATE})")  # fmt: skip
    t.add_argument(
        "--tol",
        type=float,
        default=MATCH_TOL,
        help=f"seconds within which samples are matched (default {MATCH_TOL}, evo's)",
    )
    t.add_argument(
        "--start",
        metavar="JSON",
        help="start from a saved filter (default: each block chosen with the ground truth "
        "from a grid of loess bandwidths and degrees, or left alone where none helps)",
    )
    t.add_argument(
        "--drop-first",
        action="store_true",
        help="drop each estimate's first pose (a start-up identity in VIO output)",
    )
    t.add_argument(
        "--freeze",
        nargs="+",
        metavar="LEAF",
        help="leaves to keep, e.g. blend[0] (the rotation's blend) or bandwidth",
    )
    t.add_argument(
        "--free",
        action="store_true",
        help="also learn a block that no starting candidate improved (by default its "
        "blend stays 0)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.add_argument("--force", action="store_true", help="overwrite OUTPUT if it exists")
    t.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    check_positive(args, "tol", "steps", "lr")
    if len(args.estimates) != len(args.truth):
        raise ValueError(
            f"{len(args.estimates)} estimates but {len(args.truth)} ground truths: give one "
            "--truth per estimate, in the same order"
        )
    check_output(args.output, list(args.estimates) + list(args.truth), args.force)
    te = times_for(args.estimates, args.times, "--times")
    tg = times_for(args.truth, args.truth_times, "--truth-times")
    est = [read(p, args.format, args.drop_first, times=tf, topic=args.topic, stamps=args.stamps)
           for p, tf in zip(args.estimates, te, strict=True)]  # fmt: skip
    gt = [read(p, times=tf, topic=args.truth_topic, stamps=args.stamps)
          for p, tf in zip(args.truth, tg, strict=True)]  # fmt: skip
    est, gt, indexed = by_index(est, args.estimates, gt, args.truth)
    if indexed:  # pose k with pose k; the bandwidths are then in samples
        args.tol = 0.5
        print("no timestamps: poses compared by index, bandwidths in samples")
    start_jax(args)
    import jax
    import optax

    from .. import filters, tune

    start, freeze = _start(args, est, gt)
    print(
        f"tuning {type(start).__name__} on {len(est)} run(s), loss {args.loss}, {args.steps} "
        f"steps, frozen: {', '.join(freeze) or 'nothing'} (backend {jax.default_backend()})"
    )
    res = tune.fit(
        start, est, gt, loss=args.loss, steps=args.steps, freeze=freeze,
        optimizer=optax.adam(args.lr), match_tol=args.tol, progress=not args.quiet,
    )  # fmt: skip
    print(f"loss {res.history[0]:.4f} -> {res.history[-1]:.4f} (rpe/ate: 1 is the raw estimate)")
    _table(labels(args.estimates), est, gt, res.filter, args.tol)
    note = f"dqjax tune --loss {args.loss} --steps {args.steps} on " + ", ".join(
        os.path.basename(p) for p in args.estimates
    )
    filters.save(res.filter, args.output, note=note, overwrite=args.force)
    print(f"{res.filter}\n-> {args.output}")
    return 0


def _start(args: argparse.Namespace, est: list, gt: list) -> tuple[Any, list[str]]:
    """The filter tuning starts from, and the leaves it keeps frozen: ``--start``, or each
    block decided from the truth (:func:`dqjax.tune.start.from_truth`)."""
    from .. import filters
    from ..tune import start

    freeze = list(args.freeze or [])
    if args.start:
        return filters.load(args.start), freeze
    filt, blocks = start.from_truth(est, gt, tol=args.tol)
    for name, b in zip(("rotation", "translation"), blocks, strict=True):
        print(f"start, {name}: {b}")
    if not args.free:  # a block that no candidate improved stays as it is
        freeze += [f"blend[{k}]" for k, b in enumerate(blocks) if not b.smoothed]
    return filt, freeze


def _table(names: list[str], est: list, gt: list, filt: Any, tol: float) -> None:
    """Each run's figures, raw, and the tuned filter's as ratios to them."""
    from .. import smooth
    from ..tools import metrics

    width = max(8, *map(len, names))
    cols = ("ATE", "RPE1 t", "RPE1 rot", "RPE1s t", "RPE1s rot")
    print(f"{'run':<{width}} {'':<7} " + " ".join(f"{c:>9}" for c in cols))
    for name, e, g in zip(names, est, gt, strict=True):
        out = np.asarray(smooth(e.Q, filt, timestamps=e.t))
        b = metrics.evaluate(e.t, e.Q, g.t, g.Q, tol)
        r = metrics.evaluate(e.t, out, g.t, g.Q, tol).ratios(b)
        deg = np.degrees
        print(
            f"{name:<{width}} {'raw':<7} {b.ate:9.4f} {b.rpe1_t:9.5f} {deg(b.rpe1_r):9.4f} "
            f"{b.rpe1s_t:9.5f} {deg(b.rpe1s_r):9.4f}"
        )
        print(
            f"{'':<{width}} {'ratio':<7} {r.ate:9.3f} {r.rpe1_t:9.3f} {r.rpe1_r:9.3f} "
            f"{r.rpe1s_t:9.3f} {r.rpe1s_r:9.3f}"
        )
    print("(ATE and RPE translation in the files' length unit, rotation in degrees; ratio:")
    print(" tuned / raw, below 1 is better)")
