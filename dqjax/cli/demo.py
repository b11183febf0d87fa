"""``dqjax demo``: the paper's synthetic protocol (Sec. 5.1) smoothed by the default and by
the paper's filters, with each one's errors and time, and a figure of one trajectory; with
``--real``, the real sample shipped with the package (:mod:`dqjax.samples`: a SLAM system's
real-time poses and their ground truth), each method's figures as ratios to the raw's."""

from __future__ import annotations

import argparse
import os
import sys
import time
from typing import Any

import numpy as np

from .common import check_output, start_jax

__all__ = ["add", "run"]

METHODS = ("default", "pca", "wpca", "irls", "loess", "kalman")


def add(sub: Any, common: argparse.ArgumentParser) -> None:
    d = sub.add_parser(
        "demo", parents=[common], help="smooth the built-in synthetic example and print errors"
    )
    d.add_argument("--seed", type=int, default=0, help="the first random seed (default 0)")
    d.add_argument("--trajectories", type=int, default=4, help="how many trajectories (default 4)")
    d.add_argument("--n", type=int, default=500, help="poses per trajectory (default 500)")
    d.add_argument(
        "--window", type=int, default=19, help="the paper's filters' window (default 19)"
    )
    d.add_argument(
        "--methods",
        metavar="A,B",
        help=f"only these rows ({', '.join(METHODS)}; default: all)",
    )
    d.add_argument(
        "--plot",
        "-o",
        metavar="PNG",
        help="where the figure of one trajectory goes (default dqjax-demo.png, or "
        "dqjax-demo-real.png with --real, each replaced by the next demo, never a file the "
        "demo did not write; needs matplotlib)",
    )
    d.add_argument("--no-plot", action="store_true", help="no figure")
    d.add_argument(
        "--real",
        action="store_true",
        help="the real sample shipped with dqjax instead (EuRoC MH_04, a SLAM system's "
        "real-time poses against their ground truth; --trajectories, --n and --seed unused)",
    )
    d.set_defaults(run=run)


def _filters(window: int) -> list[tuple[str, str, Any]]:
    """The rows after the default: ``(name, space, filter)``."""
    from .. import filters

    rows = [
        (name, space, cls(window, space=space))
        for name, cls in [("pca", filters.PCA), ("wpca", filters.WPCA), ("irls", filters.IRLS)]
        for space in ("dual", "split")
    ]
    rows += [("loess", space, filters.Loess(window, space=space)) for space in ("dual", "split")]
    return rows + [
        ("wpca*", "dual", filters.WPCA(window, placement=1.0)),
        ("irls*", "dual", filters.IRLS(window, placement=1.0)),
        ("kalman", "", filters.Kalman()),
    ]


def _row(name: str, space: str, est: Any, truth: Any, seconds: float | None) -> None:
    from ..tools import metrics

    e = metrics.rmse(est, truth)
    ang, dist = metrics.pose_errors(est, truth)
    dt = "" if seconds is None else f"{seconds:.2f}"
    print(
        f"{name:<8} {space:<6} {np.degrees(float(e.rotation)):9.3f} "
        f"{np.degrees(float(np.median(ang))):9.3f} {float(e.translation):10.5f} "
        f"{float(np.median(dist)):10.5f} {dt:>8}"
    )


def run(args: argparse.Namespace) -> int:
    start_jax(args)
    import jax

    from .. import smooth
    from ..tools import synthetic

    wanted = set(args.methods.split(",")) if args.methods else set(METHODS)
    if wanted - set(METHODS):
        raise ValueError(f"--methods: unknown {sorted(wanted - set(METHODS))}; known: {METHODS}")
    if args.plot:
        check_output(args.plot, [], False)
    elif not args.no_plot:
        _ours(DEFAULT_REAL if args.real else DEFAULT_PNG)
    if args.real:
        return _real(args, wanted)
    seeds = list(range(args.seed, args.seed + args.trajectories))
    data = synthetic.paper_batch(seeds, n=args.n)
    print(
        f"dqjax demo: the paper's synthetic protocol (Sec. 5.1), {len(seeds)} trajectories x "
        f"{args.n} poses, uniform noise 0.02, 5% outliers; window {args.window}; "
        f"backend {jax.default_backend()}"
    )
    print(
        f"{'method':<8} {'space':<6} {'rot RMSE':>9} {'rot med':>9} {'tr RMSE':>10} "
        f"{'tr med':>10} {'time':>8}"
    )
    print(f"{'':<15} {'[deg]':>9} {'[deg]':>9} {'[units]':>10} {'[units]':>10} {'[s]':>8}")
    _row("input", "", data.noisy, data.truth, None)
    rows = [("default", "split", None)] + _filters(args.window)
    outs = {}
    for name, space, filt in rows:
        if name.rstrip("*") not in wanted:
            continue
        t0 = time.perf_counter()
        kw = {"timestamps": data.t} if filt is None else {}
        out = np.asarray(jax.block_until_ready(smooth(data.noisy, filt, **kw)))
        _row(name, space, out, data.truth, time.perf_counter() - t0)
        outs["default" if filt is None else f"{space} {name}"] = out
    print("(default: dqjax.filters.Auto, each block's bandwidth chosen from the data;")
    print(" * placement=1: the centre placed along the line by time, see README; times")
    print(" include compiling each configuration once)")
    if not args.no_plot:  # trajectory 0: the default and the paper's dual IRLS, if computed
        shown = [k for k in ("default", "dual irls") if k in outs] or list(outs)[:2]
        _figure(args.plot or DEFAULT_PNG, data, {k: outs[k][0] for k in shown})
    return 0


DEFAULT_PNG, DEFAULT_REAL = "dqjax-demo.png", "dqjax-demo-real.png"
SIGNATURE = "dqjax demo"
"""The PNG's ``Software`` text: a figure the demo wrote, which the next demo may replace."""


def _ours(path: str) -> None:
    """Refuse, before any work, a default figure name held by a file the demo did not
    write (its PNG text says :data:`SIGNATURE`)."""
    if not os.path.exists(path):
        return
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    if not (head.startswith(b"\x89PNG") and SIGNATURE.encode() in head):
        raise ValueError(f"{path} exists and is not a figure of dqjax demo: pass --plot PNG "
                         "(or --no-plot)")  # fmt: skip


def _figure(path: str, data: Any, estimates: dict) -> None:
    title = "dqjax demo: the paper's synthetic protocol, trajectory 0"
    _draw(path, data.t[0], estimates, data.truth[0], data.t[0], title, noisy=data.noisy[0])


def _draw(path: str, t: Any, estimates: dict, truth: Any, t_truth: Any, title: str,
          noisy: Any = None) -> None:  # fmt: skip
    """The figure (:func:`dqjax.plot.trajectory`), or a note where matplotlib is missing."""
    from ..tools import plot

    try:
        fig = plot.trajectory(t, estimates, truth=truth, t_truth=t_truth, noisy=noisy,
                              title=title)  # fmt: skip
    except ImportError as e:
        print(f"--plot: {e}", file=sys.stderr)
        return
    fig.savefig(path, dpi=150, bbox_inches="tight", metadata={"Software": SIGNATURE})
    print(f"wrote {path}")


def _real(args: argparse.Namespace, wanted: set[str]) -> int:
    """The real sample smoothed by each method: ATE and one-frame RPE (RMSE and median) as
    ratios to the raw estimate's, matched to the ground truth by time (10 ms)."""
    import jax

    from .. import smooth
    from ..geometry.align import match
    from ..tools import metrics, samples

    s = samples.load()
    est, gt = s.estimate, s.truth
    print(
        f"dqjax demo --real: EuRoC MH_04, a monocular visual-inertial SLAM system's real-time "
        f"poses ({len(est)} at 20 Hz) against their ground truth (dqjax.samples; "
        f"{os.path.dirname(s.estimate_path)}/README.md); window {args.window}; backend "
        f"{jax.default_backend()}"
    )

    def figures(Q: Any) -> np.ndarray:
        r = metrics.report(est.t, np.asarray(Q, np.float64), gt.t, gt.Q, align="se3")
        return np.array([r.ate_t.rmse, r.rpe_t.rmse, r.rpe_t.median, r.rpe_r.rmse,
                         r.rpe_r.median])  # fmt: skip

    raw = figures(est.Q)
    head = ("ATE", "RPE1 t", "t med", "RPE1 rot", "rot med")
    print(f"{'method':<8} {'space':<6} " + " ".join(f"{h:>9}" for h in head) + f" {'time':>8}")
    print(
        f"{'input':<15} {raw[0]:8.4f}m {raw[1]:8.4f}m {raw[2]:8.4f}m "
        f"{np.degrees(raw[3]):7.3f}deg {np.degrees(raw[4]):6.3f}deg"
    )
    outs = {}
    for name, space, filt in [("default", "split", None)] + _filters(args.window):
        if name.rstrip("*") not in wanted:
            continue
        t0 = time.perf_counter()
        out = np.asarray(jax.block_until_ready(smooth(est.Q, filt, timestamps=est.t)))
        dt = time.perf_counter() - t0
        r = figures(out) / raw
        print(f"{name:<8} {space:<6} " + " ".join(f"{x:9.3f}" for x in r) + f" {dt:8.2f}")
        outs["default" if filt is None else f"{space} {name}"] = out
    print("(ratios to the input's figures, below 1 is better; times include compiling)")
    if not args.no_plot and outs:
        path = args.plot or DEFAULT_REAL
        ie, ig = match(est.t, gt.t)
        T = metrics.alignment(np.asarray(est.Q)[ie], np.asarray(gt.Q)[ig], "se3")
        keys = [k for k in ("default", "dual irls") if k in outs] or list(outs)[:2]
        shown = {k: (est.t, metrics.apply_alignment(T, outs[k])) for k in keys}
        shown = {"input": (est.t, metrics.apply_alignment(T, np.asarray(est.Q))), **shown}
        _draw(path, None, shown, gt.Q, gt.t, "dqjax demo --real: EuRoC MH_04, SLAM real-time")
    return 0
