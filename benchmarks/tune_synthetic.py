"""Tune on 8 synthetic trajectories of the paper's protocol, evaluate on 8 others: RMSE of
the defaults (window 19, default D) against the tuned parameters, for dual wPCA and dual
IRLS, and the time per optimisation step.

Run: ``python benchmarks/tune_synthetic.py [--steps 60]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import optax

import dqjax
from dqjax import metrics, synthetic


def rm(est, ref):
    e = metrics.rmse(est, ref)
    return np.degrees(float(e.rotation)), float(e.translation)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--max-window", type=int, default=31)
    ap.add_argument("--iters", type=int, default=10)
    args = ap.parse_args()
    train = synthetic.paper_batch(range(0, 8), n=args.n)
    test = synthetic.paper_batch(range(100, 108), n=args.n)
    print(f"train seeds 0-7, test seeds 100-107, {args.n} poses each; {args.steps} adam steps")
    print(f"{'method':<10} {'':<8} {'rot RMSE deg':>13} {'trans RMSE':>11} {'window':>7}")
    for method in ("wpca", "irls"):
        kw = dict(iters=args.iters) if method == "irls" else {}
        base = rm(dqjax.smooth(test.noisy, method=method, window=19, **kw), test.truth)
        init = dqjax.SmootherParams.create(19, max_window=args.max_window)
        t0 = time.perf_counter()
        res = dqjax.tune.fit(train.noisy, train.truth, method=method, init=init,
                             steps=args.steps, optimizer=optax.adam(0.05), progress=False,
                             **kw)  # fmt: skip
        total = time.perf_counter() - t0
        tuned = rm(dqjax.smooth(test.noisy, method=method, params=res.params, **kw), test.truth)
        print(f"{'dual ' + method:<10} {'default':<8} {base[0]:13.4f} {base[1]:11.5f} {19:7d}")
        print(f"{'':<10} {'tuned':<8} {tuned[0]:13.4f} {tuned[1]:11.5f} {res.window:7d}"
              f"   (h = {float(res.params.h):.2f}, scale = {float(res.params.scale):.3f})")  # fmt: skip
        print(f"{'':<10} {'lower by':<8} {100 * (1 - tuned[0] / base[0]):12.1f}% "
              f"{100 * (1 - tuned[1] / base[1]):10.1f}%")  # fmt: skip
        print(f"{'':<10} train loss {res.history[0]:.4e} -> {res.history[-1]:.4e}; "
              f"{total:.1f} s for {args.steps} steps incl. compile "
              f"({total / args.steps:.2f} s/step)", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
