"""Compile time and run time per filter, forward and gradient, under XLA's default CPU code
generator and under the classic fusion emitter that the command line and the test suite use
(``dqjax.tools.compilation.fast_compile``), each measured in a fresh process (XLA reads its
flags once) without the persistent cache, in the same run.

Run: ``python benchmarks/bench_compile.py [--n 2000] [--filters pca,irls,loess,auto]``.
The forward is ``smooth`` of one trajectory of ``--n`` poses (float32, window 19); the
gradient is ``jax.value_and_grad`` of the pose loss of 2 trajectories of 200 poses with
respect to the filter's leaves (a tuning step; learnable window up to 19).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

CHILD = r"""
import json, sys, time
import jax, numpy as np
sys.path.insert(0, {root!r})
import dqjax
from dqjax import filters, synthetic, tune
name, n = {name!r}, {n}
build = {{
    "pca": lambda: filters.PCA(19),
    "irls": lambda: filters.IRLS(19),
    "loess": lambda: filters.Loess(19),
    "auto": lambda: filters.Auto(),
}}[name]
learn = {{
    "pca": lambda: filters.PCA(7, max_window=19),
    "irls": lambda: filters.IRLS(7, max_window=19, iters=3),
    "loess": lambda: filters.Loess(bandwidth=(0.05, 0.08), degree=2, max_window=19),
}}
d = synthetic.paper_batch(range(1), n=n)
Q, t = np.asarray(d.noisy[0], np.float32), np.asarray(d.t[0], np.float32)
out = {{}}
t0 = time.perf_counter(); jax.block_until_ready(dqjax.smooth(Q, build(), timestamps=t))
out["forward_first_s"] = time.perf_counter() - t0
t0 = time.perf_counter(); jax.block_until_ready(dqjax.smooth(Q, build(), timestamps=t))
out["forward_poses_per_s"] = n / (time.perf_counter() - t0)
if name in learn:
    g = synthetic.paper_batch(range(2), n=200)
    f = learn[name]()
    noisy, truth, tt = (np.asarray(x, np.float32) for x in (g.noisy, g.truth, g.t))
    loss = lambda f: tune.pose_loss(dqjax.smooth(noisy, f, timestamps=tt), truth)
    step = jax.jit(jax.value_and_grad(loss))
    t0 = time.perf_counter(); jax.block_until_ready(step(f))
    out["grad_first_s"] = time.perf_counter() - t0
    t0 = time.perf_counter(); jax.block_until_ready(step(f))
    out["grad_step_s"] = time.perf_counter() - t0
print("RESULT", json.dumps(out))
"""


def measure(name: str, n: int, classic: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    env["JAX_ENABLE_COMPILATION_CACHE"] = "false"
    if classic:
        env["XLA_FLAGS"] = "--xla_cpu_use_fusion_emitters=false"
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    code = CHILD.format(root=root, name=name, n=n)
    p = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    if p.returncode or not line:
        raise RuntimeError(f"{name} (classic={classic}) failed:\n{p.stderr[-2000:]}")
    return json.loads(line[0][7:])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--filters", default="pca,irls,loess,auto")
    a = ap.parse_args()
    print(f"{a.n} poses, float32, window 19; each figure from a fresh process, no cache\n")
    print(
        "| filter | emitter | forward first call s | forward poses/s | grad first s | grad step s |"
    )
    print("|---|---|---|---|---|---|")
    ratios = []
    for name in a.filters.split(","):
        rows = {c: measure(name, a.n, c) for c in (False, True)}
        for c, r in rows.items():
            g1 = f"{r['grad_first_s']:.1f}" if "grad_first_s" in r else "-"
            g2 = f"{r['grad_step_s']:.3f}" if "grad_step_s" in r else "-"
            print(
                f"| {name} | {'classic' if c else 'default'} | {r['forward_first_s']:.1f} | "
                f"{r['forward_poses_per_s']:.3g} | {g1} | {g2} |",
                flush=True,
            )
        d, c = rows[False], rows[True]
        line = f"- {name}: first call default / classic {d['forward_first_s'] / c['forward_first_s']:.2f}x"
        line += f", forward speed classic / default {c['forward_poses_per_s'] / d['forward_poses_per_s']:.2f}x"
        if "grad_first_s" in d:
            line += f", gradient first call {d['grad_first_s'] / c['grad_first_s']:.2f}x"
        ratios.append(line)
    print()
    print("\n".join(ratios))


if __name__ == "__main__":
    main()
