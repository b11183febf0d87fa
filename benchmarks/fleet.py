"""Fleets of trajectories of different lengths: padded calls (``dqjax.smooth_many``, one
``smooth(..., lengths=)`` per length bucket) against a Python loop of single ``smooth`` calls,
and the tuner's time per step on runs of their own lengths, packed into padded batches
against run by run. Every figure is measured in this run; ratios are against the loop (the
run-by-run tuner) measured here too, each after a warm-up pass (compiled programs cached).

    python benchmarks/fleet.py [--data ../shared/data] [--fleet 1000] [--steps 10]

Rows:
- a synthetic fleet of ``--fleet`` trajectories of 200-2,000 poses (20 Hz, jittered clocks,
  their own lengths drawn uniformly), for ``Loess()``, ``Loess(bandwidth=0.3)`` and
  ``PCA(19)``;
- the shared real estimates (every ``*_estimate.tum`` but the keyframes) cut into pieces of
  200-2,000 poses at random, for the same filters and the default;
- the tuner on the five EuRoC MH_04 real-time runs against their ground truth (the start
  ``dqjax tune`` takes, :func:`dqjax.tune.start.from_truth`): seconds per step, the loss
  after the steps, packed and run by run (``tune.runs.packs`` replaced by one that packs
  nothing: today's code path before this change).
"""

from __future__ import annotations

import argparse
import functools
import glob
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import dqjax  # noqa: E402

print = functools.partial(print, flush=True)  # noqa: A001 (a long run: each line as it comes)
from dqjax import filters, io, synthetic, tune  # noqa: E402


def synthetic_fleet(n: int, rng: np.random.Generator) -> tuple[list, list]:
    """``n`` pieces of 200-2,000 poses, float32, cut at random from 16 trajectories of the
    paper's synthetic protocol (:func:`dqjax.synthetic.paper_trajectory`, its noise and
    outliers) of 4,000 poses, each piece with a clock that jitters about 20 Hz."""
    base = [np.asarray(synthetic.paper_trajectory(k, n=4000).noisy, np.float32)
            for k in range(16)]  # fmt: skip
    qs, ts = [], []
    for _ in range(n):
        m = int(rng.integers(200, 2001))
        i = int(rng.integers(0, 4000 - m + 1))
        qs.append(base[int(rng.integers(16))][i : i + m])
        ts.append(np.cumsum(rng.uniform(0.045, 0.055, m)))
    return qs, ts


def real_pieces(data: str, rng: np.random.Generator, most: int) -> tuple[list, list]:
    """The shared estimates (not keyframes) cut into pieces of 200-2,000 poses at random."""
    qs, ts = [], []
    for path in sorted(glob.glob(os.path.join(data, "**", "*_estimate.tum"), recursive=True)):
        if "keyframes" in path:
            continue
        f = io.read(path)
        Q, t = np.asarray(f.Q, np.float64), np.asarray(f.t, np.float64)
        i = 0
        while i + 200 <= len(t) and len(qs) < most:
            k = min(int(rng.integers(200, 2001)), len(t) - i)
            qs.append(Q[i : i + k])
            ts.append(t[i : i + k])
            i += k
    return qs, ts


def _loop(qs: list, ts: list, f) -> float:
    t0 = time.perf_counter()
    for q, t in zip(qs, ts, strict=True):
        np.asarray(dqjax.smooth(q, f, timestamps=t))
    return time.perf_counter() - t0


def _many(qs: list, ts: list, f) -> float:
    t0 = time.perf_counter()
    for o in dqjax.smooth_many(qs, f, timestamps=ts):
        np.asarray(o)
    return time.perf_counter() - t0


def speed(name: str, qs: list, ts: list, fs: list) -> None:
    """Poses/s of the loop and of the padded calls, each after a warm-up pass; the largest
    difference of a result from its single call's."""
    poses = sum(len(q) for q in qs)
    print(f"\n{name}: {len(qs)} trajectories, {poses:,} poses ({min(map(len, qs))}-"
          f"{max(map(len, qs))} each)")  # fmt: skip
    print(
        f"{'filter':28s} {'loop poses/s':>13s} {'padded poses/s':>15s} {'ratio':>6s}  "
        "largest difference"
    )
    for label, f in fs:
        _loop(qs, ts, f), _many(qs, ts, f)  # warm-up: every program compiled
        a, b = _loop(qs, ts, f), _many(qs, ts, f)
        out = dqjax.smooth_many(qs, f, timestamps=ts)
        diff = max(float(np.abs(np.asarray(o) - np.asarray(dqjax.smooth(q, f, timestamps=t))).max())
                   for o, q, t in zip(out[:50], qs[:50], ts[:50], strict=True))  # fmt: skip
        print(f"{label:28s} {poses / a:13,.0f} {poses / b:15,.0f} {a / b:6.2f}  {diff:.1e}")


def tuner(data: str, steps: int) -> None:
    """Seconds per step of ``tune.fit`` on the five MH_04 real-time runs, packed and run by
    run (its first step, the compilation, apart)."""
    euroc = os.path.join(data, "euroc")
    paths = sorted(
        glob.glob(os.path.join(euroc, "MH_04_difficult_vislam_realtime_run*_estimate.tum"))
    )
    if len(paths) < 2:
        print("\ntuner: the MH_04 real-time runs are not in", euroc)
        return
    est = [io.read(p) for p in paths]
    gt = [io.read(os.path.join(euroc, "MH_04_difficult_groundtruth.tum"))] * len(est)
    start, _ = tune.start.from_truth(est, gt)
    print(
        f"\ntuner: {len(est)} runs of {[len(e.t) for e in est]} poses, {steps} steps, "
        "the start dqjax tune takes"
    )
    rows = {}
    real = tune.loop.packs
    for label, packs in (("run by run", lambda runs: None), ("packed", real)):
        tune.loop.packs = packs
        try:
            res = tune.fit(start, est, gt, steps=steps, progress=False)
        finally:
            tune.loop.packs = real
        rows[label] = res
        per = float(np.median(res.seconds[1:]))
        print(
            f"{label:12s} first step {res.seconds[0]:6.1f} s, then {per:.3f} s a step "
            f"(median), final loss {res.history[-1]:.6f}"
        )
    a, b = (float(np.median(rows[k].seconds[1:])) for k in ("run by run", "packed"))
    d = abs(rows["packed"].history[-1] - rows["run by run"].history[-1])
    print(f"packed / run by run: {a / b:.2f}x faster a step; final losses differ by {d:.1e}")


def main() -> int:
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--data",
        default=os.environ.get("DQJAX_DATA", os.path.join(here, "..", "..", "shared", "data")),
    )
    ap.add_argument("--fleet", type=int, default=1000, help="synthetic trajectories")
    ap.add_argument("--pieces", type=int, default=200, help="most pieces of the real runs")
    ap.add_argument("--steps", type=int, default=10, help="tuner steps of each kind")
    ap.add_argument("--only", choices=("speed", "tuner"), help="one part only")
    args = ap.parse_args()
    if args.only == "tuner":
        tuner(args.data, args.steps)
        return 0
    rng = np.random.default_rng(0)
    fs = [("Loess()", filters.Loess()), ("Loess(bandwidth=0.3)", filters.Loess(bandwidth=0.3)),
          ("PCA(19)", filters.PCA(19))]  # fmt: skip
    speed("synthetic fleet", *synthetic_fleet(args.fleet, rng), fs)
    if os.path.isdir(args.data):
        qs, ts = real_pieces(args.data, rng, args.pieces)
        if qs:
            speed("shared estimates cut at random", qs, ts, fs + [("default (Auto)", None)])
        tuner(args.data, args.steps)
    else:
        print(f"\n(no data folder at {args.data}: the real rows are left out)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
