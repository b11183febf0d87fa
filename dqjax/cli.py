"""Command line: ``dqjax demo`` (the built-in example), ``dqjax smooth IN [OUT]``, ``dqjax
eval EST GT``, ``dqjax plot FILE... -o fig.png`` and ``dqjax tune EST... --truth GT... -o
tuned.json``. Files in any format of :mod:`dqjax.io` (guessed unless ``--format``). Exit
status 0 on success, 2 on bad input or usage, with a one-line message on stderr (the
traceback with ``--debug``).

Compiled kernels are kept in JAX's persistent compilation cache, so that a second run does
not compile again: ``$DQJAX_CACHE_DIR``, else ``$XDG_CACHE_HOME/dqjax/jax``, else
``~/.cache/dqjax/jax``; ``--no-cache`` or ``DQJAX_NO_CACHE=1`` turns it off. On CPU the
kernels are generated with XLA's faster-compiling emitter
(:func:`dqjax.tools.compilation.fast_compile`; a setting of the flag in ``XLA_FLAGS`` wins)."""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import threading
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
    outs = {}
    if args.plot:
        _check_output(args.plot, [], False)
    if "default" in wanted:
        t0 = time.perf_counter()
        out = np.asarray(smooth(data.noisy, timestamps=data.t))
        row("default", "split", out, f"{time.perf_counter() - t0:.2f}")
        outs["default"] = out
    for name, space, filt in rows:
        if name.rstrip("*") not in wanted:
            continue
        t0 = time.perf_counter()
        out = np.asarray(jax.block_until_ready(smooth(data.noisy, filt)))
        row(name, space, out, f"{time.perf_counter() - t0:.2f}")
        outs[f"{space} {name}"] = out
    print("(default: dqjax.filters.Auto, each block's bandwidth chosen from the data;")
    print(" * placement=1: the centre placed along the line by time, see README; times")
    print(" include compiling each configuration once)")
    if not args.no_plot:  # trajectory 0: the default and the paper's dual IRLS, if computed
        shown = [k for k in ("default", "dual irls") if k in outs] or list(outs)[:2]
        _plot(args.plot or _free("dqjax-demo.png"), data, {k: outs[k][0] for k in shown})
    return 0


def _free(path: str) -> str:
    """``path``, or the first ``stem-N.ext`` that does not exist (the demo never replaces a
    file)."""
    stem, ext = os.path.splitext(path)
    k = 1
    while os.path.exists(path):
        path, k = f"{stem}-{k}{ext}", k + 1
    return path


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


def _read(path: str, fmt: str | None = None, drop_first: bool = False, times: str | None = None):
    """A trajectory file (:func:`dqjax.io.read`), its first pose dropped if asked."""
    from . import io

    f = io.read(path, fmt, times=times)
    if drop_first:
        if len(f.Q) < 3:
            raise ValueError(f"{path}: too few poses to drop the first")
        f = f.select(np.arange(1, len(f.Q)))
    return f


def _check_output(out: str, inputs: list[str], force: bool) -> None:
    """Refuse an output that is one of the inputs (even with --force) or that exists."""
    for i in inputs:
        if (
            os.path.exists(out)
            and os.path.samefile(out, i)
            or os.path.abspath(out) == os.path.abspath(i)
        ):
            raise ValueError(f"the output {out} is the input {i}; write elsewhere")
    if os.path.exists(out) and not force:
        raise FileExistsError(f"{out} exists; pass --force to replace it")


def _make_filter(args: argparse.Namespace, step: float):
    """The filter that --filter/--window/--bandwidth/--space/--params describe, and words."""
    from . import filters

    method = args.filter
    if args.params:
        if method or args.window or args.space or args.bandwidth:
            raise ValueError(
                "--params gives the whole filter: drop --filter/--window/--bandwidth/--space"
            )
        filt = filters.load(args.params)
        return filt, f"{type(filt).__name__} from {args.params}"
    if method in (None, "auto"):
        if args.window or args.space or args.bandwidth:
            raise ValueError(
                "the default filter chooses its own bandwidths: --window, --bandwidth and "
                "--space need --filter"
            )
        return filters.Auto(), "default"
    if method == "kalman":
        if args.window or args.space or args.bandwidth:
            raise ValueError("--filter kalman has no window, bandwidth or space")
        return filters.Kalman(), "kalman"
    kw: dict = dict(space=args.space or "dual", window=args.window or 19)
    if args.bandwidth is not None:
        if not args.bandwidth > 0:
            raise ValueError(f"--bandwidth must be positive (seconds), got {args.bandwidth}")
        if method != "loess":
            raise ValueError("--bandwidth is the loess kernel's half-width: use --filter loess")
        kw["bandwidth"] = args.bandwidth
        if args.window is None:  # gather the whole kernel: its half-width in samples
            kw["window"] = 2 * max(1, int(np.ceil(args.bandwidth / step - 1e-3))) + 1
    filt = filters.make(method, **kw)
    return filt, f"{method}, " + ", ".join(f"{k} {v}" for k, v in kw.items())


def _smooth_file(args: argparse.Namespace) -> int:
    from . import io
    from .engine import stream

    out_path = args.output_opt or args.output
    if out_path is None:
        raise ValueError("give the output file (OUT or -o OUT)")
    if args.output_opt and args.output:
        raise ValueError("give the output once (OUT or -o OUT, not both)")
    _check_output(out_path, [args.input], args.force)
    f = _read(args.input, args.format, times=args.times)
    if args.format is None:  # the guess, reported
        print(f"{args.input}: {f.format} ({len(f.Q)} poses)", file=sys.stderr)
    t = None if args.no_timestamps else f.t
    if args.bandwidth is not None and t is None:
        raise ValueError("--bandwidth is in seconds: it needs timestamps")
    filt, what = _make_filter(args, 1.0 if t is None else float(np.median(np.diff(t))))
    bar = stream.progress(f"smoothing {os.path.basename(args.input)}")
    with contextlib.nullcontext() if args.quiet else bar:
        out, t_out, what = _smooth_poses(args, f, t, filt, what)
    fmt = io.write(out_path, t_out, np.asarray(out), args.out_format, like=f, overwrite=args.force)
    print(f"smoothed {len(f.Q)} poses ({what}) -> {out_path} ({fmt})")
    return 0


def _smooth_poses(args: argparse.Namespace, f, t, filt, what: str):
    """``smooth``'s result for ``dqjax smooth``: the poses, their times and the words."""
    from . import filters, smooth

    t_out = f.t
    if args.at:
        if t is None:
            raise ValueError("--at needs the input's timestamps")
        t_out = _query_times(args.at)
        out = smooth(f.Q, filt, timestamps=t, at=t_out, extrapolate=args.extrapolate)
        what += f", at the {len(t_out)} times of {args.at}"
    elif isinstance(filt, filters.Auto):  # one pass: the result and what was chosen
        out, choice = filt.choose_and_smooth(f.Q, t)
        what = f"default: {choice}"
    else:
        out = smooth(f.Q, filt, timestamps=t)
    return out, t_out, what


def _query_times(path: str) -> np.ndarray:
    """The times of ``--at``: a file of one time per line (seconds), or a trajectory file
    in any format (its timestamps)."""
    from . import io

    with open(path, encoding="utf-8") as fh:
        first = next((ln.strip() for ln in fh if ln.strip() and not ln.startswith("#")), "")
    if first and len(first.replace(",", " ").split()) == 1:
        return io.read_times(path)[0]
    g = io.read(path)
    if g.t is None:
        raise ValueError(f"--at {path}: a {g.format} file without timestamps")
    return g.t


def _eval(args: argparse.Namespace) -> int:
    import json

    from . import metrics

    est = _read(args.estimate, args.format, args.drop_first)
    gt = _read(args.truth, args.truth_format)
    for f, p in ((est, args.estimate), (gt, args.truth)):
        if f.t is None:
            raise ValueError(f"{p}: no timestamps ({f.format}); eval matches samples by time")
    t_est, Q_est, t_gt, Q_gt = est.t, est.Q, gt.t, gt.Q
    how = f"matched within {args.tol} s"
    if args.resample_truth:
        t_est, Q_est, Q_gt, left = _resample(est, gt, args.resample_truth)
        t_gt = t_est
        how = f"GT resampled at EST's times (loess, {args.resample_truth} samples)"
        how += f", {left} outside GT's span left out" if left else ""
    r = metrics.report(
        t_est, Q_est, t_gt, Q_gt, align=args.align, delta=args.delta,
        delta_seconds=args.delta_seconds, tol=args.tol,
    )  # fmt: skip
    if args.json:
        print(json.dumps({**r.as_dict(), "association": how}, indent=2))
        return 0
    print(
        f"{args.estimate} ({est.format}, {len(est.Q)} poses) against {args.truth} "
        f"({gt.format}, {len(gt.Q)} poses): {r.matched} {how}, "
        f"aligned {r.align}" + (f" (scale {r.scale:.4f})" if r.align == "sim3" else "")
    )
    print(f"{'':<22} {'RMSE':>10} {'mean':>10} {'median':>10} {'max':>10}")
    deg = 180 / np.pi
    for name, s, k in (
        ("ATE translation", r.ate_t, 1.0),
        ("ATE rotation [deg]", r.ate_r, deg),
        (f"RPE {r.delta} transl.", r.rpe_t, 1.0),
        (f"RPE {r.delta} rot [deg]", r.rpe_r, deg),
    ):
        s = s.scaled(k)
        print(f"{name:<22} {s.rmse:10.5f} {s.mean:10.5f} {s.median:10.5f} {s.max:10.5f}")
    print("(translation in the files' length unit)")
    return 0


def _resample(est, gt, window: int):
    """The ground truth evaluated at the estimate's timestamps by a degree-2 loess fit over
    ``window`` samples (``smooth(..., at=)``), instead of the nearest sample: the estimate's
    samples inside the truth's span, their poses, the truth there, and how many were left
    out."""
    from . import filters, smooth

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


def _plot_files(args: argparse.Namespace) -> int:
    from . import metrics
    from .tools import plot
    from .tune.runs import match

    _check_output(args.output, list(args.files) + ([args.truth] if args.truth else []), args.force)
    files = [_read(p, args.format) for p in args.files]
    gt = _read(args.truth, args.truth_format) if args.truth else None
    if gt is not None and gt.t is not None and all(f.t is not None for f in files):
        lo = min(f.t[0] for f in files)
        hi = max(f.t[-1] for f in files)
        span = (gt.t >= lo - 0.02 * (hi - lo)) & (gt.t <= hi + 0.02 * (hi - lo))
        if span.sum() >= 2:  # the ground truth over the estimates' span only
            gt = gt.select(np.flatnonzero(span))
    est = {}
    for p, f in zip(args.files, files, strict=True):
        t = np.arange(len(f.Q), dtype=np.float64) if f.t is None else f.t
        Q = np.asarray(f.Q, np.float64)
        if gt is not None and gt.t is not None and f.t is not None and args.align != "none":
            ie, ig = match(f.t, gt.t, args.tol)
            if len(ie) < 3:
                raise ValueError(f"{p}: only {len(ie)} samples within {args.tol} s of the truth")
            T = metrics.alignment(Q[ie], np.asarray(gt.Q, np.float64)[ig], args.align)
            Q = metrics.apply_alignment(T, Q)
        est[os.path.basename(p)] = (t, Q)
    unit = "s" if all(f.t is not None for f in files) else "samples"
    title = args.title or ", ".join(os.path.basename(p) for p in args.files)
    fig = plot.trajectory(
        None, est, truth=None if gt is None else gt.Q, t_truth=None if gt is None else gt.t,
        title=title, time_unit=unit,
    )  # fmt: skip
    written = [args.output]
    _save_atomic(fig, args.output)
    if gt is not None:
        err = {}
        for name, (t, Q) in est.items():
            ie, ig = match(t, gt.t, args.tol)
            if len(ie) == 0:
                raise ValueError(f"{name}: no sample within {args.tol} s of the ground truth")
            err[name] = (t[ie], Q[ie], np.asarray(gt.Q)[ig])
        base, ext = os.path.splitext(args.output)
        epath = f"{base}_errors{ext or '.png'}"
        _check_output(epath, list(args.files) + [args.truth], args.force)
        fig2 = plot.errors_over_time(None, err, None, title=title + f" (aligned {args.align})")
        _save_atomic(fig2, epath)
        written.append(epath)
    print("wrote " + ", ".join(written))
    return 0


def _save_atomic(fig, path: str) -> None:
    """Write a matplotlib figure through a temporary file in the same folder, then rename."""
    import tempfile

    folder = os.path.dirname(os.path.abspath(path))
    ext = os.path.splitext(path)[1] or ".png"
    fd, tmp = tempfile.mkstemp(prefix=".dqjax-", suffix=ext, dir=folder)
    os.close(fd)
    try:
        fig.savefig(tmp, dpi=150, bbox_inches="tight", format=ext[1:])
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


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
    _check_output(args.output, list(args.estimates) + list(args.truth), args.force)
    est = [_read(p, args.format, args.drop_first) for p in args.estimates]
    gt = [_read(p) for p in args.truth]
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
    from .tools.io import FORMATS

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--debug", action="store_true", help="a traceback on errors")
    common.add_argument(
        "--no-cache", action="store_true", help="do not use the persistent compilation cache"
    )
    p = argparse.ArgumentParser(
        prog="dqjax", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = p.add_subparsers(dest="cmd", required=True)
    d = sub.add_parser(
        "demo", parents=[common], help="smooth the built-in synthetic example and print errors"
    )
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--trajectories", type=int, default=4)
    d.add_argument("--n", type=int, default=500, help="poses per trajectory")
    d.add_argument("--window", type=int, default=19)
    d.add_argument(
        "--methods",
        metavar="A,B",
        help="only these rows (default, pca, wpca, irls, loess, kalman; default: all)",
    )
    d.add_argument(
        "--plot",
        metavar="PNG",
        help="where the figure of one trajectory goes (default dqjax-demo.png, or the next "
        "free dqjax-demo-N.png; needs matplotlib)",
    )
    d.add_argument("--no-plot", action="store_true", help="no figure")
    d.set_defaults(func=_demo)

    def formats(q: argparse.ArgumentParser, what: str = "input") -> None:
        q.add_argument("--format", choices=FORMATS, help=f"the {what} format (default: guessed)")

    s = sub.add_parser("smooth", parents=[common], help="smooth a trajectory file")
    s.add_argument("input", metavar="IN")
    s.add_argument("output", metavar="OUT", nargs="?")
    s.add_argument("-o", dest="output_opt", metavar="OUT", help="the output file (or OUT)")
    formats(s)
    s.add_argument("--out-format", choices=FORMATS, help="the output format (default: the input's)")
    s.add_argument("--times", metavar="FILE", help="KITTI: the times file of IN")
    s.add_argument(
        "--filter",
        "--method",
        dest="filter",
        choices=["auto", "loess", "pca", "wpca", "irls", "kalman"],
        help="default: auto, each block's bandwidth chosen from the data",
    )
    s.add_argument("--params", metavar="JSON", help="a filter saved by dqjax tune")
    s.add_argument("--window", type=int, help="poses per window (default 19)")
    s.add_argument(
        "--bandwidth", type=float, metavar="SECONDS", help="loess: the kernel half-width"
    )
    s.add_argument("--space", choices=["dual", "split"], help="with --filter (default dual)")
    s.add_argument(
        "--at",
        metavar="TIMES",
        help="the smoothed trajectory at these times instead (a file of one time per line, "
        "or a trajectory whose timestamps to use; loess or the default)",
    )
    s.add_argument(
        "--extrapolate", action="store_true", help="with --at: allow times outside IN's span"
    )
    s.add_argument("--no-timestamps", action="store_true", help="ignore the file's timestamps")
    s.add_argument("--quiet", action="store_true", help="no progress bar (shown on a terminal)")
    s.add_argument("--force", action="store_true", help="replace OUT if it exists")
    s.set_defaults(func=_smooth_file)

    e = sub.add_parser(
        "eval", parents=[common], help="ATE and RPE of an estimate against a ground truth"
    )
    e.add_argument("estimate", metavar="EST")
    e.add_argument("truth", metavar="GT")
    formats(e, "estimate")
    e.add_argument("--truth-format", choices=FORMATS, help="GT's format (default: guessed)")
    e.add_argument("--align", choices=["se3", "sim3", "none"], default="se3")
    g = e.add_mutually_exclusive_group()
    g.add_argument("--delta", type=int, default=1, help="RPE over N matched samples (default 1)")
    g.add_argument("--delta-seconds", type=float, metavar="S", help="RPE over S seconds")
    e.add_argument(
        "--tol", type=float, default=0.005, help="seconds within which samples match (0.005)"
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
    e.add_argument("--json", action="store_true", help="print the figures as JSON")
    e.set_defaults(func=_eval)

    q = sub.add_parser("plot", parents=[common], help="plot trajectory files")
    q.add_argument("files", nargs="+", metavar="FILE")
    q.add_argument("-o", "--output", required=True, metavar="PNG")
    q.add_argument("--truth", metavar="GT", help="a ground truth: drawn, and the error plotted")
    formats(q)
    q.add_argument("--truth-format", choices=FORMATS, help="GT's format (default: guessed)")
    q.add_argument(
        "--align", choices=["se3", "sim3", "none"], default="se3", help="onto GT (default se3)"
    )
    q.add_argument(
        "--tol", type=float, default=0.005, help="seconds within which samples match (0.005)"
    )
    q.add_argument("--title")
    q.add_argument("--force", action="store_true", help="replace the figure if it exists")
    q.set_defaults(func=_plot_files)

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
    t.add_argument("-o", "--output", required=True, metavar="JSON")
    formats(t)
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
    try:
        args = p.parse_args(argv)
    except SystemExit as e:  # usage errors (2, argparse's message printed) and --help (0)
        return int(e.code or 0)
    from .tools import compilation

    compilation.fast_compile()  # before JAX's first computation
    if not args.no_cache:
        compilation.use_cache()
    # a terminated run unwinds (SystemExit), so that a write in progress removes its
    # temporary file; the output is renamed into place only when complete
    main_thread = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGTERM, _terminate) if main_thread else None
    try:
        return args.func(args)
    except (ValueError, OSError, ImportError) as e:
        if args.debug:
            raise
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        if isinstance(e, OSError) and e.filename and e.strerror:
            msg = f"{e.filename}: {e.strerror}"
        print(f"dqjax: error: {msg}", file=sys.stderr)
        return 2
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, old)


def _terminate(signum: int, frame: object) -> None:
    raise SystemExit(128 + signum)


if __name__ == "__main__":
    raise SystemExit(main())
