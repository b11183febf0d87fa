"""The default (``dqjax.smooth(Q, timestamps=t)``: the data-only choice, ``filters.Auto``)
and robust local regression against time (``method="loess"``, window 19) beside the paper's
dual IRLS (window 19), in one run: the synthetic protocol over 8 seeds, a real EuRoC ground truth with
the paper's noise model added, and the same with 30 % of the samples dropped (loess with and
without timestamps). Prints rotation RMSE (deg), translation RMSE (m) and ratios.

Run: ``python benchmarks/loess_vs_paper.py [--data ../shared/data]``.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

import dqjax
from dqjax import dualquat, io, metrics, synthetic


def rm(est, ref):
    e = metrics.rmse(est, ref)
    return np.degrees(float(e.rotation)), float(e.translation)


def row(name, a, b):
    print(f"{name:<34} rot {a[0]:8.4f} / {b[0]:8.4f} deg ({a[0] / b[0]:5.2f}x)   "
          f"trans {a[1]:9.5f} / {b[1]:9.5f} ({a[1] / b[1]:5.2f}x)")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser()
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument(
        "--data",
        default=os.environ.get("DQJAX_DATA", os.path.join(here, "..", "..", "shared", "data")),
    )
    ap.add_argument("--seeds", type=int, default=8)
    args = ap.parse_args()
    print("loess / dual IRLS (window 19); ratio = IRLS / loess (higher: loess better)")

    data = synthetic.paper_batch(range(args.seeds), n=500)
    irls = rm(dqjax.smooth(data.noisy, method="irls"), data.truth)
    lo = rm(dqjax.smooth(data.noisy, method="loess"), data.truth)
    auto = rm(dqjax.smooth(data.noisy, timestamps=data.t), data.truth)
    print(f"synthetic protocol, {args.seeds} seeds x 500 poses:")
    row("  IRLS / loess", irls, lo)
    row("  IRLS / default", irls, auto)

    path = os.path.join(args.data, "euroc", "MH_01_easy_groundtruth.tum")
    gt = io.read_tum(path)
    t, Q = gt.t[::10], gt.Q[::10]  # 20 Hz
    rng = np.random.default_rng(0)
    noisy = synthetic.perturb(Q, t, factor=3.0, seed=rng).noisy
    step_r, step_t = (float(np.median(e)) for e in dualquat.distance(Q[1:], Q[:-1]))
    print(f"EuRoC MH_01 ground truth at 20 Hz ({len(Q)} poses), noise 3x the median step "
          f"({np.degrees(step_r):.3f} deg, {step_t * 1000:.1f} mm), 5% outliers at 10x:")  # fmt: skip
    irls = rm(dqjax.smooth(noisy, method="irls"), Q)
    lo = rm(dqjax.smooth(noisy, method="loess"), Q)
    row("  IRLS / loess", irls, lo)
    row("  IRLS / default", irls, rm(dqjax.smooth(noisy, timestamps=t), Q))

    keep = np.sort(rng.choice(len(Q), int(0.7 * len(Q)), replace=False))
    nk, Qk, tk = noisy[keep], Q[keep], t[keep]
    without = rm(dqjax.smooth(nk, method="loess"), Qk)
    with_t = rm(dqjax.smooth(nk, method="loess", timestamps=tk), Qk)
    irls_k = rm(dqjax.smooth(nk, method="irls"), Qk)
    print("  30 % of the samples dropped at random:")
    row("  loess without / with timestamps", without, with_t)
    row("  IRLS / loess with timestamps", irls_k, with_t)
    row("  IRLS / default with timestamps", irls_k, rm(dqjax.smooth(nk, timestamps=tk), Qk))


if __name__ == "__main__":
    main()
