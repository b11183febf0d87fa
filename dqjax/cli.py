"""Command line: ``dqjax demo`` (the built-in example) and ``dqjax smooth IN OUT``."""

from __future__ import annotations

import argparse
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
    for name, space, filt in rows:
        t0 = time.perf_counter()
        out = np.asarray(jax.block_until_ready(smooth(data.noisy, filt)))
        row(name, space, out, f"{time.perf_counter() - t0:.2f}")
    print("(* placement=1: the centre placed along the line by time, see README; times")
    print(" include compiling each configuration once)")
    if args.plot:
        _plot(args.plot, data, smooth(data.noisy[:1], filters.Loess(args.window)))
    return 0


def _plot(path: str, data, out) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("--plot needs matplotlib: pip install 'dqjax[notebooks]'", file=sys.stderr)
        return
    from . import dualquat

    tt = np.asarray(dualquat.translation(data.truth[0]))
    tn = np.asarray(dualquat.translation(data.noisy[0]))
    ts = np.asarray(dualquat.translation(out[0]))
    fig, ax = plt.subplots(1, 3, figsize=(12, 3.5))
    for i, name in enumerate("xyz"):
        ax[i].plot(tn[:, i], ".", ms=2, color="0.6", label="noisy")
        ax[i].plot(tt[:, i], "k-", lw=1, label="truth")
        ax[i].plot(ts[:, i], "r-", lw=1, label="loess")
        ax[i].set_title(f"t_{name}")
    ax[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    print(f"wrote {path}")


def _smooth_file(args: argparse.Namespace) -> int:
    from . import filters, io, smooth

    f = io.read_tum(args.input)
    t = None if args.no_timestamps else f.t
    kw = {} if args.method == "kalman" else dict(space=args.space, window=args.window)
    out = smooth(f.Q, filters.make(args.method, **kw), timestamps=t)
    io.write_tum(args.output, f.t, np.asarray(out), overwrite=args.force)
    print(
        f"smoothed {len(f.t)} poses ({args.method}, {args.space}, window {args.window})"
        f" -> {args.output}"
    )
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="dqjax", description=__doc__)
    sub = p.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser("demo", help="smooth the built-in synthetic example and print errors")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--trajectories", type=int, default=4)
    d.add_argument("--n", type=int, default=500, help="poses per trajectory")
    d.add_argument("--window", type=int, default=19)
    d.add_argument("--plot", metavar="PNG", help="also plot one trajectory (needs matplotlib)")
    d.set_defaults(func=_demo)
    s = sub.add_parser("smooth", help="smooth a TUM trajectory file")
    s.add_argument("input")
    s.add_argument("output")
    s.add_argument("--method", default="loess", choices=["loess", "pca", "wpca", "irls", "kalman"])
    s.add_argument("--no-timestamps", action="store_true", help="ignore the file's timestamps")
    s.add_argument("--space", default="dual", choices=["dual", "split"])
    s.add_argument("--window", type=int, default=19)
    s.add_argument("--force", action="store_true", help="overwrite OUTPUT if it exists")
    s.set_defaults(func=_smooth_file)
    args = p.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, FileExistsError, FileNotFoundError) as e:
        print(f"dqjax: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
