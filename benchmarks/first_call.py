"""What a user waits for before the first result: each figure measured in a fresh process with
the persistent compilation cache off (``DQJAX_NO_CACHE=1``, no ``XLA_FLAGS``), for this tree
and, in the same run, for a base revision (``--base``, default ``HEAD~1``; checked out into a
temporary git worktree), so that the ratio is against a baseline of the same machine and load.

Run: ``python benchmarks/first_call.py [--base REV] [--only grad_jit,grad_eager,fit,smooth]
[--repeat 1]``. The figures (seconds, float32 unless said):

- ``grad_jit``: ``jax.jit(jax.grad(loss))`` of the README's WPCA soft-window loss (3 x 150
  synthetic poses), the first call and the second;
- ``grad_eager``: the same gradient as the README writes it (no ``jit``), first and second;
- ``fit``: ``tune.fit(f, noisy, truth, steps=3)`` from the README, a first and a second call
  with the same shapes (and the compilations the second one made);
- ``smooth``: the first ``smooth`` with the default, 150 and 10,000 poses;
- ``kalman_lengths``: ``Kalman(rts=True)`` of eleven sequences of 1,000 to 1,040 poses, one
  after the other (the seconds of all eleven and their compilations);
- ``tune_cli``: the whole process of ``dqjax tune`` of a shared SLAM real-time run against its
  truth (100 steps; ``$DQJAX_DATA`` or ``../shared/data``; skipped without it).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator

CHILD = {
    "grad_jit": r"""
import jax, dqjax
from dqjax import filters
data = dqjax.synthetic.paper_batch(range(3), n=150)
f = filters.WPCA(filters.Soft(7, max_window=11))
loss = lambda f: dqjax.tune.pose_loss(dqjax.smooth(data.noisy, f), data.truth)
g = jax.jit(jax.grad(loss))
t0 = time.perf_counter(); jax.block_until_ready(g(f)); out["first"] = time.perf_counter() - t0
t0 = time.perf_counter(); jax.block_until_ready(g(f)); out["second"] = time.perf_counter() - t0
""",
    "grad_eager": r"""
import jax, dqjax
from dqjax import filters
data = dqjax.synthetic.paper_batch(range(3), n=150)
f = filters.WPCA(filters.Soft(7, max_window=11))
loss = lambda f: dqjax.tune.pose_loss(dqjax.smooth(data.noisy, f), data.truth)
t0 = time.perf_counter(); jax.block_until_ready(jax.grad(loss)(f)); out["first"] = time.perf_counter() - t0
t0 = time.perf_counter(); jax.block_until_ready(jax.grad(loss)(f)); out["second"] = time.perf_counter() - t0
""",
    "fit": r"""
import jax, dqjax
from dqjax import filters
data = dqjax.synthetic.paper_batch(range(3), n=150)
f = filters.WPCA(filters.Soft(7, max_window=11))
t0 = time.perf_counter(); dqjax.tune.fit(f, data.noisy, data.truth, steps=3, progress=False)
out["first"] = time.perf_counter() - t0
n0 = compiles[0]
t0 = time.perf_counter(); dqjax.tune.fit(f, data.noisy, data.truth, steps=3, progress=False)
out["second"] = time.perf_counter() - t0
out["second_compilations"] = compiles[0] - n0
""",
    "smooth": r"""
import jax, numpy as np, dqjax
d = dqjax.synthetic.paper_batch([0], n=150)
t0 = time.perf_counter(); jax.block_until_ready(dqjax.smooth(d.noisy[0], timestamps=d.t[0]))
out["first_150"] = time.perf_counter() - t0
""",
    "smooth_10k": r"""
import jax, numpy as np, dqjax
d = dqjax.synthetic.paper_batch([0], n=10_000)
t0 = time.perf_counter(); jax.block_until_ready(dqjax.smooth(d.noisy[0], timestamps=d.t[0]))
out["first_10000"] = time.perf_counter() - t0
""",
    "kalman_lengths": r"""
import jax, numpy as np, dqjax
d = dqjax.synthetic.paper_batch([0], n=1040)
n0 = compiles[0]
t0 = time.perf_counter()
for n in range(1000, 1041, 4):  # eleven nearby lengths, as a folder of recordings brings
    jax.block_until_ready(dqjax.smooth(d.noisy[0, :n], dqjax.filters.Kalman(rts=True)))
out["eleven_lengths"] = time.perf_counter() - t0
out["eleven_lengths_compilations"] = compiles[0] - n0
""",
}

PRELUDE = r"""
import json, sys, time
sys.path.insert(0, {root!r})
compiles = [0]
import jax
from jax import monitoring
def _count(event, *a, **k):
    if event == "/jax/core/compile/backend_compile_duration":
        compiles[0] += 1
monitoring.register_event_duration_secs_listener(_count)
out = {{}}
"""


def _env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_ENABLE_X64")}
    env["DQJAX_NO_CACHE"] = "1"
    env["JAX_ENABLE_COMPILATION_CACHE"] = "false"
    env["JAX_PLATFORMS"] = env.get("JAX_PLATFORMS", "cpu")
    return env


def child(root: str, name: str) -> dict:
    """One figure in a fresh Python process on the tree at ``root``."""
    code = PRELUDE.format(root=root) + CHILD[name] + '\nprint("RESULT", json.dumps(out))\n'
    p = subprocess.run(
        [sys.executable, "-c", code], env=_env(), capture_output=True, text=True, cwd=root
    )
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("RESULT ")]
    if p.returncode or not line:
        raise RuntimeError(f"{name} at {root} failed:\n{p.stderr[-3000:]}")
    return json.loads(line[0][7:])


HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DATA = os.environ.get("DQJAX_DATA") or os.path.join(HERE, "..", "shared", "data")


def tune_cli(root: str) -> dict:
    """The whole ``dqjax tune`` process on a shared SLAM real-time run (the same files for
    both trees: ``$DQJAX_DATA`` or this tree's ``../shared/data``), or ``{}``."""
    data = DATA
    est = os.path.join(data, "euroc", "MH_04_difficult_vislam_realtime_run3_estimate.tum")
    gt = os.path.join(data, "euroc", "MH_04_difficult_groundtruth.tum")
    if not (os.path.exists(est) and os.path.exists(gt)):
        return {}
    with tempfile.TemporaryDirectory() as tmp:
        code = f"import sys; sys.path.insert(0, {root!r}); from dqjax.cli import main; main()"
        args = [sys.executable, "-c", code, "tune", est, "--truth", gt, "-o",
                os.path.join(tmp, "t.json"), "--steps", "100"]  # fmt: skip
        t0 = time.perf_counter()
        p = subprocess.run(args, env=_env(), capture_output=True, text=True, cwd=tmp)
        wall = time.perf_counter() - t0
    if p.returncode:
        raise RuntimeError(f"dqjax tune at {root} failed:\n{p.stderr[-3000:]}")
    return {"whole_process": wall}


@contextlib.contextmanager
def worktree(rev: str) -> Iterator[tuple[str, str]]:
    """A temporary checkout of ``rev`` and its short hash, removed on leaving."""
    path = tempfile.mkdtemp(prefix="dqjax-base-")
    top = subprocess.check_output(["git", "rev-parse", "--show-toplevel"], text=True).strip()
    subprocess.run(["git", "-C", top, "worktree", "add", "--detach", path, rev],
                   check=True, capture_output=True)  # fmt: skip
    try:
        short = subprocess.check_output(["git", "-C", path, "rev-parse", "--short", "HEAD"],
                                        text=True).strip()  # fmt: skip
        yield path, short
    finally:
        subprocess.run(["git", "-C", top, "worktree", "remove", "--force", path],
                       capture_output=True)  # fmt: skip
        shutil.rmtree(path, ignore_errors=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="HEAD~1", help="the revision to compare with")
    ap.add_argument(
        "--only", default="grad_jit,grad_eager,fit,smooth,smooth_10k,kalman_lengths,tune_cli"
    )
    ap.add_argument("--repeat", type=int, default=1, help="each figure's best of N processes")
    a = ap.parse_args()
    here = HERE
    with worktree(a.base) as (base, rev):
        print(f"each figure: a fresh process, no persistent cache; base {a.base} = {rev}\n")
        print("| figure | base s | this tree s | base / this |")
        print("|---|---|---|---|")
        for name in a.only.split(","):
            run = tune_cli if name == "tune_cli" else (lambda r, n=name: child(r, n))
            trials: dict[str, list[dict]] = {"base": [], "this": []}
            for _ in range(a.repeat):  # alternating, so a drift of the machine hits both
                for label, root in (("base", base), ("this", here)):
                    trials[label].append(run(root))
            got = {
                label: {k: min(t[k] for t in ts) for k in ts[0]} if ts[0] else {}
                for label, ts in trials.items()
            }
            for k in got["this"]:
                b, t = got["base"].get(k), got["this"][k]
                ratio = f"{b / t:.2f}x" if b and t and "compilations" not in k else ""
                bs = "" if b is None else (f"{b:.0f}" if "compilations" in k else f"{b:.3f}")
                ts = f"{t:.0f}" if "compilations" in k else f"{t:.3f}"
                print(f"| {name} {k} | {bs} | {ts} | {ratio} |", flush=True)


if __name__ == "__main__":
    main()
