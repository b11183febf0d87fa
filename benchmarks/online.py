"""Online smoothing (``dqjax.online.Stream``, ``dqjax stream``): the latency of a push, many
streams vmapped, the command line through a pipe, and the one-frame RPE against the lag on
every shared run beside a One-Euro filter (the everyday peer, ``pip install -e ".[bench]"``:
the authors' ``OneEuroFilter`` package). Every figure is measured in this run; ratios are to
the raw estimate (RPE) or to one stream (poses per second) measured here too.

    python benchmarks/online.py [--data ../shared/data] [--only latency,pipe,lags,causal]

- ``latency``: one pose a ``push`` (jitted, after a warm-up; the EuRoC MH_04 real-time SLAM
  run 3), p50 / p99 / max in microseconds, for each filter at a lag of its half-width; 64 streams in one vmapped push,
  their poses per second against one stream's.
- ``pipe``: ``dqjax stream`` with a file piped to its standard input, poses per second
  (whole process, and after its first poses), and the largest difference from the Python
  stream on the same poses.
- ``lags``: per shared run, the one-frame RPE (RMSE, translation / rotation) of the stream
  of the default (``Stream(lag=...)``, :func:`dqjax.online.replay`) at lags of 0, 1, 2, 4
  and 8 frames and at the batch default's half-width (and the share of the batch's gain it
  takes), and of the batch default, beside One-Euro filters on the position and the
  quaternion (their usual defaults, and the best of a grid chosen with the ground truth,
  per block).
- ``causal``: per shared run at lag 0, the translation's one-frame RPE of the best causal
  fits dqjax has (a one-sided local polynomial, the forward Kalman filter), each chosen with
  the ground truth, beside the One-Euro filter chosen so; and the default's own one-sided
  choice, predicted and measured.
"""

from __future__ import annotations

import argparse
import functools
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import dqjax  # noqa: E402
from dqjax import dualquat, filters, io, online  # noqa: E402
from dqjax.online import Stream  # noqa: E402

print = functools.partial(print, flush=True)  # noqa: A001 (a long run: each line as it comes)

LAGS = (0, 1, 2, 4, 8)


def local(path: str) -> tuple[np.ndarray, np.ndarray]:
    """A file's poses moved to its first position, float32, and its times from the first
    (float64: :func:`released` keeps them small)."""
    f = io.read(path)
    r, p = dualquat.to_rt(np.asarray(f.Q, np.float64))
    Q = np.asarray(dualquat.from_rt(np.asarray(r), np.asarray(p) - np.asarray(p)[0]), np.float32)
    return Q, np.asarray(f.t - f.t[0], np.float64)


def latency(data: str) -> None:
    # issue 57's stream: the shared MH_04 real-time SLAM run 3
    Q, t = local(os.path.join(data, "euroc", "MH_04_difficult_vislam_realtime_run3_estimate.tum"))
    cases = [("Loess(19)", filters.Loess(19), 9), ("Loess(bandwidth=0.3)", filters.Loess(bandwidth=0.3), 0.3),
             ("PCA(19)", filters.PCA(19), 9), ("WPCA(19)", filters.WPCA(19), 9),
             ("IRLS(19)", filters.IRLS(19), 9), ("Kalman(rts=True)", filters.Kalman(rts=True), 9)]  # fmt: skip
    print("| filter, lag | p50 us | p99 us | max us | 64 streams vmapped: poses/s against one |")
    print("|---|---|---|---|---|")
    for name, f, lag in cases:
        s = Stream(f, lag=lag, rate=25.0)
        push = jax.jit(s.push)
        state = s.init(np.float32)
        lat = []
        for j in range(min(len(t), 2200)):
            a = time.perf_counter()
            state, o = push(state, t[j], Q[j])
            o.q.block_until_ready()
            lat.append(time.perf_counter() - a)
        lat = np.asarray(lat[200:]) * 1e6
        vpush = jax.jit(jax.vmap(s.push))
        states = jax.tree_util.tree_map(lambda x: jnp.stack([x] * 64), s.init(np.float32))
        tt, QQ = np.tile(t[:, None], (1, 64)), np.tile(Q[:, None], (1, 64, 1))
        for j in range(50):
            states, o = vpush(states, tt[j], QQ[j])
        o.q.block_until_ready()
        a = time.perf_counter()
        for j in range(50, 350):
            states, o = vpush(states, tt[j], QQ[j])
        o.q.block_until_ready()
        per = (time.perf_counter() - a) / 300
        ratio = (64 / per) / (1 / (np.median(lat) * 1e-6))
        p50, p99, top = np.percentile(lat, [50, 99, 100])
        print(f"| {name}, lag {lag} | {p50:.0f} | {p99:.0f} | {top:.0f} | {ratio:.1f} |")


def pipe(data: str, repeat: int = 10) -> None:
    src = os.path.join(data, "euroc", "MH_01_easy_vio_stereo_estimate.tum")
    f = io.read(src)
    span = f.t[-1] - f.t[0] + 0.05
    with tempfile.TemporaryDirectory() as tmp:
        one = os.path.join(tmp, "one.txt")
        io.write(one, f.t, f.Q)
        many = os.path.join(tmp, "many.txt")
        io.write(many, np.concatenate([f.t + k * span for k in range(repeat)]),
                 np.concatenate([f.Q] * repeat))  # fmt: skip
        args = ["dqjax", "stream", "--lag-frames", "9", "--filter", "loess", "--window", "19"]
        walls = []
        for path, n in ((one, len(f.t)), (many, repeat * len(f.t))):
            with open(path) as fin:
                a = time.perf_counter()
                res = subprocess.run(args, stdin=fin, capture_output=True, text=True, check=True)
                walls.append(time.perf_counter() - a)
            print(f"dqjax stream, {n} poses through a pipe: {walls[-1]:.2f} s, "
                  f"{n / walls[-1]:,.0f} poses/s (the whole process: start, compilation, "
                  "reading, writing)")  # fmt: skip
        extra = (repeat - 1) * len(f.t) / max(walls[1] - walls[0], 1e-9)
        print(f"past the first {len(f.t)} poses (the difference of the two): {extra:,.0f} poses/s")
        out = os.path.join(tmp, "out.txt")
        with open(out, "w") as fo:
            fo.write(res.stdout)
        g = io.read(out)
        m = io.read(many)
    ref, _ = online.replay(m.Q, m.t, filters.Loess(19), lag=9)
    _, pg = dualquat.to_rt(np.asarray(g.Q))
    _, pr = dualquat.to_rt(ref)
    d = np.abs(np.asarray(pg) - np.asarray(pr)).max(axis=1)
    cut = len(f.t) - 20  # the first copy, away from its jump back to the start
    print(f"the same poses as the Python stream (blocks cut elsewhere): largest position "
          f"difference {d[:cut].max():.1e} in the first copy, {d.max():.1e} across the jumps "
          "between copies (metres, smoothed with their robust weights)")  # fmt: skip


def one_euro(Q: np.ndarray, t: np.ndarray, block: int, mincutoff: float, beta: float) -> np.ndarray:
    """A One-Euro filter (``OneEuroFilter``, per coordinate) on the position (``block`` 1)
    or on the quaternion's components (``block`` 0, each on the hemisphere of the one
    before, normalised after); the other block as it is."""
    from OneEuroFilter import OneEuroFilter

    r, p = (np.asarray(x, np.float64) for x in dualquat.to_rt(np.asarray(Q, np.float64)))
    x = r.copy() if block == 0 else p.copy()
    if block == 0:
        for i in range(1, len(x)):
            if x[i] @ x[i - 1] < 0:
                x[i:] *= -1
    rate = 1 / float(np.median(np.diff(t)))
    fs = [OneEuroFilter(rate, mincutoff, beta) for _ in range(x.shape[1])]
    tt = np.asarray(t, np.float64)
    for i in range(len(x)):
        x[i] = [fs[c](float(x[i, c]), float(tt[i] + 1.0 + 1e-9 * i)) for c in range(x.shape[1])]
    if block == 0:
        r = x / np.linalg.norm(x, axis=1, keepdims=True)
    else:
        p = x
    return np.asarray(dualquat.from_rt(r, p))


def lags(data: str) -> None:
    import real_estimates as R

    grid = [(m, b) for m in (0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0) for b in (0.0, 0.1, 1.0, 10.0)]
    print("| run | block | " + " | ".join(f"lag {k}" for k in LAGS)
          + " | lag of the batch's half-width (frames; share of its gain) | batch "
          "| One-Euro (defaults) | One-Euro (best of grid, truth) |")  # fmt: skip
    print("|---|---|" + "---|" * (len(LAGS) + 4))
    for run in R.runs_in(data):
        e, g = io.read(run["est"]), io.read(run["gt"])
        raw = R.figures(e, g, e.Q)
        rows = {0: [], 1: []}
        for k in LAGS:
            fr = R.figures(e, g, online.replay(e.Q, e.t, None, lag=k)[0]) / raw
            rows[0].append(fr[2])
            rows[1].append(fr[1])
        sb, ch = dqjax.smooth(e.Q, timestamps=e.t, report=True)
        fb = R.figures(e, g, sb) / raw
        half = max(int(np.ceil(b.bandwidth / ch.step - 1e-6)) if b.smoothed else 0
                   for b in (ch.rotation, ch.translation))  # fmt: skip
        fh = R.figures(e, g, online.replay(e.Q, e.t, None, lag=half)[0]) / raw
        for blk, col in ((1, 1), (0, 2)):
            d = R.figures(e, g, one_euro(e.Q, e.t, blk, 1.0, 0.0))[col] / raw[col]
            best = min(R.figures(e, g, one_euro(e.Q, e.t, blk, m, b))[col] / raw[col]
                       for m, b in grid)  # fmt: skip
            cells = " | ".join(f"{x:.3f}" for x in rows[blk])
            name = "translation" if blk == 1 else "rotation"
            gain = f"{(1 - fh[col]) / (1 - fb[col]):.0%}" if fb[col] < 0.995 else "-"
            print(
                f"| {run['name']} | {name} | {cells} | {fh[col]:.3f} ({half}; {gain}) | "
                f"{fb[col]:.3f} | {d:.3f} | {best:.3f} |"
            )


def _translated(Q: np.ndarray, S: np.ndarray) -> np.ndarray:
    """The rotation of ``Q`` with the position of ``S`` (a translation-only smoothing)."""
    r, _ = dualquat.to_rt(np.asarray(Q, np.float64))
    _, p = dualquat.to_rt(np.asarray(S, np.float64))
    return np.asarray(dualquat.from_rt(np.asarray(r), np.asarray(p)))


def causal(data: str) -> None:
    """At lag 0, the translation's one-frame RPE (RMSE, ratio to the raw) of the best
    causal fits dqjax has, each chosen with the ground truth, beside the One-Euro filter
    chosen so: a causal local polynomial (``Loess(causal=True)``, degree 0-2, the default's
    half-widths) and the forward Kalman filter (process to measurement noise 1e-5 .. 1e2),
    the rotation left as it is; and the default's own one-sided choice (``Auto.choose(...,
    lag=0)``, which the default streamed does not apply: module doc), predicted and
    measured."""
    import real_estimates as R

    print("| run | One-Euro, best by truth | causal Loess, best by truth (degree, half-width) "
          "| forward Kalman, best by truth | the default's one-sided choice: predicted, "
          "measured |")  # fmt: skip
    print("|---|---|---|---|---|")
    for run in R.runs_in(data):
        print(f"| {run['name']} | " + " | ".join(_causal_run(R, run)) + " |")


def _causal_run(R, run: dict) -> list[str]:
    """One row of :func:`causal`."""
    from dqjax.filters.auto import HALFWIDTHS
    from dqjax.filters.windowing import median_step

    e, g = io.read(run["est"]), io.read(run["gt"])
    raw = R.figures(e, g, e.Q)[1]

    def score(S: np.ndarray) -> float:
        return float(R.figures(e, g, _translated(e.Q, S))[1] / raw)

    def one_sided(degree: int, h: float) -> np.ndarray:
        win = filters.Seconds(h, 2 * int(np.ceil(max(HALFWIDTHS))) + 1)
        return dqjax.smooth(e.Q, filters.Loess(win, degree=degree, causal=True), timestamps=e.t)

    grid = [(m, b) for m in (0.1, 0.3, 1.0, 3.0, 10.0, 30.0, 100.0) for b in (0.0, 0.1, 1.0, 10.0)]
    oe = min(score(one_euro(e.Q, e.t, 1, m, b)) for m, b in grid)
    step = float(median_step(np.asarray(e.t, np.float64)))
    loess = min((score(one_sided(d, h * step)), d, h)
                for d in (0, 1, 2) for h in HALFWIDTHS if d < 2 or h >= 3)  # fmt: skip
    kal = min(score(dqjax.smooth(e.Q, filters.Kalman((1.0, 1.0, x, 1.0)), timestamps=e.t))
              for x in 10.0 ** np.arange(-5, 2.01, 0.5))  # fmt: skip
    ch = filters.Auto(degrees=online.default.DEGREES).choose(e.Q, e.t, lag=0).translation
    mine = "left alone"
    if ch.smoothed:  # the chosen candidate: its predicted ratio, and what it measures
        at = (ch.degrees == ch.degree) & np.isclose(ch.bandwidths, ch.bandwidth)
        pred = float(ch.scores[np.flatnonzero(at)[0]])
        mine = f"{pred:.3f}, {score(one_sided(ch.degree, ch.bandwidth)):.3f}"
    return [f"{oe:.3f}", f"{loess[0]:.3f} ({loess[1]}, {loess[2]:g})", f"{kal:.3f}", mine]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--data", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data")
    )
    ap.add_argument("--only", default="latency,pipe,lags,causal")
    a = ap.parse_args()
    print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}, float32")
    for part in a.only.split(","):
        print(f"\n## {part}")
        {"latency": latency, "pipe": pipe, "lags": lags, "causal": causal}[part](a.data)


if __name__ == "__main__":
    main()
