"""Real estimates against their ground truth: what smoothing does to real VIO output.

For every ``*_estimate.tum`` with a ``*_groundtruth.tum`` beside it under the data folder
(default ``../shared/data``): the estimate (first row, a start-up identity, dropped) is
matched to the ground truth by time (nearest sample within 5 ms) and each row of the table
gives the ratios to the raw estimate of ATE (after rigid alignment) and of the RPE over one
frame and over one second, translation and rotation (below 1 is better). Rows:

- ``default``: ``dqjax.smooth(Q, timestamps=t)`` (the data-only choice, dqjax.filters.Auto);
- ``Loess()`` (window 19, degree 1, the default before this benchmark) and fixed windows;
- ``tuned on X``: ``dqjax tune`` (RPE loss) on the other run, applied to this one.

Run: ``python benchmarks/real_estimates.py [--data DIR] [--steps 100]``.
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import dqjax  # noqa: E402
from dqjax import filters, io, metrics  # noqa: E402
from dqjax.cli import main as cli  # noqa: E402


def pairs_in(data: str) -> list[tuple[str, str, str]]:
    out = []
    for est in sorted(glob.glob(os.path.join(data, "**", "*_estimate.tum"), recursive=True)):
        stem = os.path.basename(est).split("_vio")[0].replace("_estimate.tum", "")
        gts = glob.glob(os.path.join(os.path.dirname(est), stem + "*groundtruth.tum"))
        if gts:
            out.append((stem, est, gts[0]))
    return out


def main() -> None:
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=os.path.join(here, "..", "..", "shared", "data"))
    ap.add_argument("--steps", type=int, default=100)
    args = ap.parse_args()
    runs = pairs_in(args.data)
    if not runs:
        raise SystemExit(f"no estimate/ground-truth pairs under {args.data}")
    loaded = {}
    for name, pe, pg in runs:
        e = io.read_tum(pe)
        loaded[name] = (io.PoseFile(e.t[1:], e.Q[1:]), io.read_tum(pg), pe, pg)
    tmp = tempfile.mkdtemp(prefix="dqjax-real-")
    tuned = {}
    for name, (_, _, pe, pg) in loaded.items():
        out = os.path.join(tmp, f"{name}.json")
        t0 = time.perf_counter()
        code = cli(
            [
                "tune",
                pe,
                "--truth",
                pg,
                "-o",
                out,
                "--drop-first",
                "--quiet",
                "--steps",
                str(args.steps),
            ]
        )
        assert code == 0
        tuned[name] = filters.load(out)
        print(f"[tuned on {name} in {time.perf_counter() - t0:.0f} s: {tuned[name]}]\n")
    rows = [
        ("default (Auto)", None),
        ("Loess() w19 d1", filters.Loess()),
        ("Loess(5, degree=2)", filters.Loess(5, degree=2)),
        ("Loess(19, degree=2)", filters.Loess(19, degree=2)),
    ]
    hdr = f"{'':<26} {'ATE':>6} {'RPE1 t':>7} {'RPE1 r':>7} {'RPE1s t':>8} {'RPE1s r':>8}"
    for name, (e, g, _, _) in loaded.items():
        raw = metrics.evaluate(e.t, e.Q, g.t, g.Q)
        print(
            f"{name}: {len(e.t)} poses, {raw.matched} matched; raw ATE {raw.ate:.4f} m, "
            f"RPE1 {raw.rpe1_t * 1e3:.2f} mm / {np.degrees(raw.rpe1_r):.4f} deg, "
            f"RPE1s {raw.rpe1s_t * 1e3:.1f} mm / {np.degrees(raw.rpe1s_r):.3f} deg"
        )
        print(hdr)
        todo = rows + [(f"tuned on {o}", f) for o, f in tuned.items() if o != name]
        for label, filt in todo:
            t0 = time.perf_counter()
            out = np.asarray(dqjax.smooth(e.Q, filt, timestamps=e.t))
            dt = time.perf_counter() - t0
            r = metrics.evaluate(e.t, out, g.t, g.Q).ratios(raw)
            print(
                f"{label:<26} {r.ate:6.3f} {r.rpe1_t:7.3f} {r.rpe1_r:7.3f} {r.rpe1s_t:8.3f} "
                f"{r.rpe1s_r:8.3f}   ({dt:.1f} s)"
            )
        c = filters.Auto().choose(e.Q, e.t)
        print(f"default chose: {c}\n")


if __name__ == "__main__":
    main()
