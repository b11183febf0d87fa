"""Command line: ``dqjax demo`` (the built-in example), ``dqjax smooth IN OUT`` and
``dqjax tune EST... --truth GT... -o tuned.json``."""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

__all__ = ["main"]


def _demo(args: argparse.Namespace) -> int:
    import jax

    from . import filters, metrics, smooth, synthetic

    seeds = list(range(args.seed, args.seed + args.trajectories))
    data = synthetic.paper_batch(seeds, n=args.n)
    print(
        f"dqjax demo: the paper's synthetic protocol (Sec. 5.1), {len(seeds)} trajectories x "
        f"{args.n} poses, uniform noise 0.02, 5% outliers; window {args.window}; "
        f"backend {jax.default_backend()}"
    )

    def row(name: str, space: str, est, dt: str = "") -> None:
        e = metrics.rmse(est, data.truth)
        ang, dist = metrics.pose_errors(est, data.truth)
        print(
            f"{name:<8} {space:<6} {np.degrees(float(e.rotation)):9.3f} "
            f"{np.degrees(float(np.median(ang))):9.3f} {float(e.translation):10.5f} "
            f"{float(np.median(dist)):10.5f} {dt:>8}"
        )

    print(
        f"{'method':<8} {'space':<6} {'rot RMSE':>9} {'rot med':>9} {'tr RMSE':>10} "
        f"{'tr med':>10} {'time':>8}"
    )
    print(f"{'':<15} {'[deg]':>9} {'[deg]':>9} {'[units]':>10} {'[units]':>10} {'[s]':>8}")
    row("input", "", data.noisy)
    w = args.window
    rows = [
        (name, space, cls(w, space=space))
        for name, cls in [("pca", filters.PCA), ("wpca", filters.WPCA), ("irls", filters.IRLS)]
        for space in ("dual", "split")
    ]
    rows += [("loess", space, filters.Loess(w, space=space)) for space in ("dual", "split")]
    rows += [
        ("wpca*", "dual", filters.WPCA(w, placement=1.0)),
        ("irls*", "dual", filters.IRLS(w, placement=1.0)),
        ("kalman", "", filters.Kalman()),
    ]
    known = {"default"} | {name.rstrip("*") for name, _, _ in rows}
    wanted = set(args.methods.split(",")) if args.methods else known
    if wanted - known:
        raise ValueError(f"--methods: unknown {sorted(wanted - known)}; known: {sorted(known)}")
    if "default" in wanted:
        t0 = time.perf_counter()
        out = np.asarray(smooth(data.noisy, timestamps=data.t))
        row("default", "split", out, f"{time.perf_counter() - t0:.2f}")
    for name, space, filt in rows:
        if name.rstrip("*") not in wanted:
            continue
        t0 = time.perf_counter()
        out = np.asarray(jax.block_until_ready(smooth(data.noisy, filt)))
        row(name, space, out, f"{time.perf_counter() - t0:.2f}")
    print("(default: dqjax.filters.Auto, each block's bandwidth chosen from the data;")
    print(" * placement=1: the centre placed along the line by time, see README; times")
    print(" include compiling each configuration once)")
    if args.plot:
        one = data.noisy[0]
        _plot(args.plot, data, {
            "default": np.asarray(smooth(one, timestamps=data.t[0])),
            "dual IRLS": np.asarray(smooth(one, filters.IRLS(args.window))),
        })  # fmt: skip
    return 0


def _plot(path: str, data, estimates: dict) -> None:
    from .tools import plot

    try:
        plot.trajectory(
            data.t[0], estimates, truth=data.truth[0], noisy=data.noisy[0], path=path,
            title="dqjax demo: the paper's synthetic protocol, trajectory 0",
        )  # fmt: skip
    except ImportError as e:
        print(f"--plot: {e}", file=sys.stderr)
        return
    print(f"wrote {path}")


def _read(path: str, drop_first: bool):
    from . import io

    f = io.read_tum(path)
    if drop_first:
        if len(f.t) < 3:
            raise ValueError(f"{path}: too few poses to drop the first")
        f = io.PoseFile(f.t[1:], f.Q[1:])
    return f


def _smooth_file(args: argparse.Namespace) -> int:
    from . import filters, io, smooth

    f = _read(args.input, False)
    t = None if args.no_timestamps else f.t
    if args.params:
        filt = filters.load(args.params)
        if args.method or args.window or args.space:
            raise ValueError("--params gives the whole filter: drop --method/--window/--space")
        what = f"{type(filt).__name__} from {args.params}"
    elif args.method in (None, "auto"):
        if args.window or args.space:
            raise ValueError(
                "the default filter chooses its own bandwidths: --window and --space need --method"
            )
        filt = filters.Auto()
    else:
        kw = (
            {}
            if args.method == "kalman"
            else dict(space=args.space or "dual", window=args.window or 19)
        )
        filt = filters.make(args.method, **kw)
        what = f"{args.method}, " + ", ".join(f"{k} {v}" for k, v in kw.items())
    if os.path.exists(args.output) and not args.force:
        raise FileExistsError(f"{args.output} exists; pass --force to replace it")
    if isinstance(filt, filters.Auto):  # one pass: the result and what was chosen
        out, choice = filt.choose_and_smooth(f.Q, t)
        what = f"default: {choice}"
    else:
        out = smooth(f.Q, filt, timestamps=t)
    io.write_tum(args.output, f.t, np.asarray(out), overwrite=args.force)
    print(f"smoothed {len(f.t)} poses ({what}) -> {args.output}")
    return 0


def _figures_table(names, before, after) -> None:
    print(
        f"{'run':<28} {'':<7} {'ATE':>9} {'RPE1 t':>9} {'RPE1 rot':>9} {'RPE1s t':>9} "
        f"{'RPE1s rot':>9}"
    )
    for name, b, a in zip(names, before, after, strict=True):
        deg = lambda x: np.degrees(x)
        print(
            f"{name[:28]:<28} {'raw':<7} {b.ate:9.4f} {b.rpe1_t:9.5f} {deg(b.rpe1_r):9.4f} "
            f"{b.rpe1s_t:9.5f} {deg(b.rpe1s_r):9.4f}"
        )
        r = a.ratios(b)
        print(
            f"{'':<28} {'ratio':<7} {r.ate:9.3f} {r.rpe1_t:9.3f} {r.rpe1_r:9.3f} "
            f"{r.rpe1s_t:9.3f} {r.rpe1s_r:9.3f}"
        )
    print("(ATE and RPE translation in the files' length unit, rotation in degrees; ratio:")
    print(" tuned / raw, below 1 is better)")


def _tune(args: argparse.Namespace) -> int:
    import jax
    import optax

    from . import filters, metrics, smooth, tune

    if len(args.estimates) != len(args.truth):
        raise ValueError(
            f"{len(args.estimates)} estimates but {len(args.truth)} ground truths: give one "
            "--truth per estimate, in the same order"
        )
    if os.path.exists(args.output) and not args.force:
        raise FileExistsError(f"{args.output} exists; pass --force to replace it")
    est = [_read(p, args.drop_first) for p in args.estimates]
    gt = [_read(p, False) for p in args.truth]
    freeze = list(args.freeze or [])
    if args.start:
        start = filters.load(args.start)
    else:
        choice = filters.Auto().choose(est[0].Q, est[0].t)
        start = choice.tunable()
        print(f"start: the data-only choice on {os.path.basename(args.estimates[0])}: {choice}")
        if not args.free:  # a block the data gave no evidence to smooth stays as it is
            blocks = (choice.rotation, choice.translation)
            freeze += [f"blend[{b}]" for b, c in enumerate(blocks) if not c.smoothed]
    print(
        f"tuning {type(start).__name__} on {len(est)} run(s), loss {args.loss}, {args.steps} "
        f"steps, frozen: {', '.join(freeze) or 'nothing'} (backend {jax.default_backend()})"
    )
    res = tune.fit(
        start,
        est,
        gt,
        loss=args.loss,
        steps=args.steps,
        freeze=freeze,
        optimizer=optax.adam(args.lr),
        match_tol=args.tol,
        progress=not args.quiet,
    )
    print(f"loss {res.history[0]:.4f} -> {res.history[-1]:.4f} (rpe/ate: 1 is the raw estimate)")
    before, after = [], []
    for e, g in zip(est, gt, strict=True):
        out = np.asarray(smooth(e.Q, res.filter, timestamps=e.t))
        before.append(metrics.evaluate(e.t, e.Q, g.t, g.Q, args.tol))
        after.append(metrics.evaluate(e.t, out, g.t, g.Q, args.tol))
    _figures_table(args.estimates, before, after)
    note = f"dqjax tune --loss {args.loss} --steps {args.steps} on " + ", ".join(
        os.path.basename(p) for p in args.estimates
    )
    filters.save(res.filter, args.output, note=note, overwrite=args.force)
    print(f"{res.filter}\n-> {args.output}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="dqjax", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("demo", help="smooth the built-in synthetic example and print errors")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--trajectories", type=int, default=4)
    d.add_argument("--n", type=int, default=500, help="poses per trajectory")
    d.add_argument("--window", type=int, default=19)
    d.add_argument(
        "--methods",
        metavar="A,B",
        help="only these rows (default, pca, wpca, irls, loess, kalman; default: all)",
    )
    d.add_argument("--plot", metavar="PNG", help="also plot one trajectory (needs matplotlib)")
    d.set_defaults(func=_demo)
    s = sub.add_parser("smooth", help="smooth a TUM trajectory file")
    s.add_argument("input")
    s.add_argument("output")
    s.add_argument(
        "--method",
        choices=["auto", "loess", "pca", "wpca", "irls", "kalman"],
        help="default: auto, each block's bandwidth chosen from the data",
    )
    s.add_argument("--params", metavar="JSON", help="a filter saved by dqjax tune")
    s.add_argument("--no-timestamps", action="store_true", help="ignore the file's timestamps")
    s.add_argument("--space", choices=["dual", "split"], help="with --method (default dual)")
    s.add_argument("--window", type=int, help="with --method (default 19)")
    s.add_argument("--force", action="store_true", help="overwrite OUTPUT if it exists")
    s.set_defaults(func=_smooth_file)
    t = sub.add_parser("tune", help="learn a filter from estimates and their ground truth")
    t.add_argument("estimates", nargs="+", metavar="EST", help="TUM estimate files")
    t.add_argument(
        "--truth",
        nargs="+",
        required=True,
        metavar="GT",
        help="one TUM ground-truth file per estimate, in the same order",
    )
    t.add_argument("-o", "--output", required=True, metavar="JSON")
    t.add_argument(
        "--loss",
        default="rpe",
        choices=["rpe", "ate", "abs"],
        help="rpe (default): relative pose error over 1 frame and 1 s",
    )
    t.add_argument("--steps", type=int, default=100)
    t.add_argument("--lr", type=float, default=0.02, help="adam learning rate")
    t.add_argument(
        "--tol",
        type=float,
        default=0.005,
        help="seconds within which samples are matched (default 0.005)",
    )
    t.add_argument(
        "--start",
        metavar="JSON",
        help="start from a saved filter (default: the data-only choice on the first estimate)",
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
        help="also learn a block the data-only choice leaves alone (by default "
        "its blend stays 0: smoothing learned there on one run did not transfer)",
    )
    t.add_argument("--quiet", action="store_true", help="no progress bar")
    t.add_argument("--force", action="store_true", help="overwrite OUTPUT if it exists")
    t.set_defaults(func=_tune)
    args = p.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileExistsError, FileNotFoundError) as e:
        print(f"dqjax: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
