"""The window engine's figures (issue 57), for this tree and, in the same run, for a base
revision (``--base``, default ``HEAD~1``, checked out into a temporary git worktree), each
tree in a process of its own, alternating, so that every ratio is against a baseline of the
same machine and load:

- ``jit``: poses/s of ``smooth(Q, f)`` eager and inside the caller's ``jax.jit`` (the filter
  closed over) on 100,000 synthetic poses (``bench_scale.poses``), for ``PCA(19)``,
  ``IRLS(19)`` and ``Loess()`` (timestamps at 20 Hz), and their ratio;
- ``grad``: value and gradient of a ``Loess(19)`` loss with timestamps (20 Hz) under
  ``jax.jit`` (no compiler options: the caller's own ``jit``) against the forward pass, at
  1,000, 16,000 and 64,000 poses, and the step's time per pose: the poses, ground truth and
  timestamps passed as arguments (as :func:`dqjax.tune.fit` passes them), and, beside it,
  closed over as constants (the form of the figures before stop 64: XLA then computes
  the pose-only part of a short sequence at compile time, which makes its forward pass
  look two to three times cheaper per pose than a long one's).

Run: ``python benchmarks/engine.py [--base REV] [--only jit,grad] [--repeat 1]``; float32,
best of 3 calls after a warm-up each (``bench_scale.best``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def child(section: str) -> dict:
    """The figures of ``section`` for the dqjax on ``sys.path`` (this process)."""
    # isort: off
    import dqjax  # first: bench_scale puts this tree's root on sys.path
    from dqjax import dualquat, filters
    # isort: on

    import jax
    import jax.numpy as jnp
    import numpy as np
    from bench_scale import best, poses

    out: dict = {"dqjax": os.path.dirname(os.path.dirname(dqjax.__file__))}
    if section == "jit":
        n = 100_000
        Q = poses(n)
        t = np.arange(n) / 20.0
        tt = jnp.asarray(t, jnp.float32)
        for name, f, timed in (
            ("PCA(19)", filters.PCA(19), False),
            ("IRLS(19)", filters.IRLS(19), False),
            ("Loess()", filters.Loess(), True),
        ):
            if timed:
                e = best(lambda q, f=f: dqjax.smooth(q, f, timestamps=t), Q)[1]
                j = best(jax.jit(lambda q, s, f=f: dqjax.smooth(q, f, timestamps=s)), Q, tt)[1]
            else:
                e = best(lambda q, f=f: dqjax.smooth(q, f), Q)[1]
                j = best(jax.jit(lambda q, f=f: dqjax.smooth(q, f)), Q)[1]
            out[f"{name} eager poses/s"] = n / e
            out[f"{name} jit poses/s"] = n / j
            out[f"{name} jit/eager"] = e / j
    if section == "grad":
        f = filters.Loess(19)
        for n in (1000, 16_000, 64_000):
            Q, G = poses(n, seed=2), poses(n, seed=1)
            t = jnp.asarray(np.arange(n) / 20.0, jnp.float32)

            def loss(f, q, g, t):
                a, d = dualquat.distance(dqjax.smooth(q, f, timestamps=t), g)
                return jnp.mean(a**2) + jnp.mean(d**2)

            reps = max(3, 20_000 // n)  # the short ones: more calls, the noise is theirs
            for form, args, fn in (
                ("", (f, Q, G, t), loss),
                # the data closed over: XLA folds the pose-only work of one piece (1,000
                # poses) into constants at compile time, not that of the blocks' loop
                (" (data closed over)", (f,), lambda f, q=Q, g=G, t=t: loss(f, q, g, t)),
            ):
                step = best(jax.jit(jax.value_and_grad(fn)), *args, reps=reps)[1]
                fwd = best(jax.jit(fn), *args, reps=reps)[1]
                out[f"{n:,} step s{form}"] = step
                out[f"{n:,} step/forward{form}"] = step / fwd
                out[f"{n:,} step us/pose{form}"] = 1e6 * step / n
    return out


def run_in(root: str, section: str) -> dict:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([root, HERE]), DQJAX_NO_CACHE="1")
    p = subprocess.run([sys.executable, __file__, "--child", section], env=env, cwd=root,
                       capture_output=True, text=True)  # fmt: skip
    if p.returncode:
        raise RuntimeError(f"{section} at {root} failed:\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="HEAD~1", help="the revision to compare with")
    ap.add_argument("--only", default="jit,grad")
    ap.add_argument("--repeat", type=int, default=1, help="alternating runs of each tree")
    ap.add_argument("--child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        print(json.dumps(child(a.child)))
        return
    from first_call import worktree

    with worktree(a.base) as (base, rev):
        print(f"base {a.base} = {rev}; each tree in its own process, alternating\n")
        print("| figure | base | this tree | this / base |")
        print("|---|---|---|---|")
        for section in a.only.split(","):
            got: dict = {"base": [], "this": []}
            for _ in range(a.repeat):
                for label, root in (("base", base), ("this", ROOT)):
                    got[label].append(run_in(root, section))
            print(f"| {section}: dqjax from | {got['base'][0].pop('dqjax')} | "
                  f"{got['this'][0].pop('dqjax')} | |")  # fmt: skip
            for r in got["base"] + got["this"]:
                r.pop("dqjax", None)
            for k in got["this"][0]:
                kk = k.split(" (")[0]  # without the form's label
                pick = min if kk.endswith(" s") or "/pose" in kk or "forward" in kk else max
                b = pick(r[k] for r in got["base"])
                t = pick(r[k] for r in got["this"])
                fmt = (lambda v: f"{v:,.0f}") if "poses/s" in k else (lambda v: f"{v:.3g}")
                print(f"| {section}: {k} | {fmt(b)} | {fmt(t)} | {t / b:.2f} |", flush=True)


if __name__ == "__main__":
    main()
