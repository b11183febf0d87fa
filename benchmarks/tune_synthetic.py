"""Tune on 8 synthetic trajectories of the paper's protocol, evaluate on 8 others: RMSE of
the defaults (window 19, default D) against the tuned parameters, for dual wPCA and dual
IRLS, and the time per optimisation step.

Run: ``python benchmarks/tune_synthetic.py [--steps 100] [--methods wpca,irls]``. Each method is
tuned twice: the paper's knobs only (L, h, scale; ``freeze=("placement",)``) and with the
placement extension (see ``dqjax.filters.PCA``).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import optax

import dqjax
from dqjax import filters, metrics, synthetic


def rm(est, ref):
    e = metrics.rmse(est, ref)
    return np.degrees(float(e.rotation)), float(e.translation)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--n", type=int, default=400)
    ap.add_argument("--max-window", type=int, default=31)
    ap.add_argument("--iters", type=int, default=10)
    ap.add_argument("--lr", type=float, default=0.05)
    ap.add_argument("--methods", default="wpca,irls")
    args = ap.parse_args()
    train = synthetic.paper_batch(range(0, 8), n=args.n)
    test = synthetic.paper_batch(range(100, 108), n=args.n)
    print(f"train seeds 0-7, test seeds 100-107, {args.n} poses each; {args.steps} adam "
          f"steps (lr {args.lr}), max window {args.max_window}")  # fmt: skip
    print(f"{'method':<10} {'':<22} {'rot RMSE deg':>13} {'trans RMSE':>11} {'window':>7}")
    for method in args.methods.split(","):
        kw = dict(iters=args.iters) if method == "irls" else {}
        cls = filters.METHODS[method]
        base = rm(dqjax.smooth(test.noisy, cls(19, **kw)), test.truth)
        print(f"{'dual ' + method:<10} {'default':<22} {base[0]:13.4f} {base[1]:11.5f} {19:7d}")
        # the paper's knobs only (placement held at 0), then with the placement extension
        for label, freeze in (("tuned L,h,scale", ("placement",)), ("tuned + placement", ())):
            init = cls(19, max_window=args.max_window, **kw)
            t0 = time.perf_counter()
            res = dqjax.tune.fit(init, train.noisy, train.truth, steps=args.steps,
                                 optimizer=optax.adam(args.lr), progress=False,
                                 freeze=freeze)  # fmt: skip
            total = time.perf_counter() - t0
            p = res.filter
            tuned = rm(dqjax.smooth(test.noisy, p), test.truth)
            print(f"{'':<10} {label:<22} {tuned[0]:13.4f} {tuned[1]:11.5f} {res.window:7d}"
                  f"   (h = {float(p.window.h):.2f}, scale = {float(p.scale):.3f}, "
                  f"placement = {float(p.placement):.3f})")  # fmt: skip
            print(f"{'':<10} {'  lower by':<22} {100 * (1 - tuned[0] / base[0]):12.1f}% "
                  f"{100 * (1 - tuned[1] / base[1]):10.1f}%")  # fmt: skip
            step = float(np.median(res.seconds[1:])) if args.steps > 1 else float("nan")
            print(f"{'':<10}   train loss {res.history[0]:.4e} -> {res.history[-1]:.4e}; "
                  f"{step:.2f} s/step (median), first step {res.seconds[0]:.1f} s (compile); "
                  f"{total:.1f} s in all", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
