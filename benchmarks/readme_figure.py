"""The picture at the top of the README: a real estimate, raw and smoothed by the default,
beside its ground truth (``benchmarks/readme_figure.png``).

    python benchmarks/readme_figure.py [--data DATA] [-o benchmarks/readme_figure.png]

The estimate is the MH_04 (EuRoC, difficult) real-time poses of a monocular
visual-inertial SLAM system, run 0: the sample shipped in the package (:mod:`dqjax.samples`),
or with ``--data DATA`` the files ``euroc/MH_04_difficult_vislam_realtime_run0_estimate.tum``
and ``euroc/MH_04_difficult_groundtruth.tum`` of a data folder; matched to its ground truth
within 10 ms and aligned to it rigidly;
the smoothed trajectory is moved by the same alignment. Left: the top view of the whole run;
right: the frame-to-frame speed over a few seconds, where the jitter that the one-frame
RPE measures is visible. Needs matplotlib (``pip install "dqjax[notebooks]"``).
"""

from __future__ import annotations

import argparse
import pathlib

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
RUN = "euroc/MH_04_difficult_vislam_realtime_run0_estimate.tum"
TRUTH = "euroc/MH_04_difficult_groundtruth.tum"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--data", help="a data folder (default: the sample shipped in the package)")
    p.add_argument("-o", "--output", default=str(HERE / "readme_figure.png"))
    p.add_argument("--seconds", type=float, default=8.0, help="the zoom's length")
    args = p.parse_args()
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from dqjax import filters, io, metrics, samples
    from dqjax.geometry.align import match
    from dqjax.tools.io.common import rt_from_dq

    if args.data:
        est, gt = (io.read(pathlib.Path(args.data) / f) for f in (RUN, TRUTH))
    else:
        est, gt = samples.load()[:2]
    S, choice = filters.Auto().choose_and_smooth(est.Q, est.t)
    ie, ig = match(est.t, gt.t)
    T = metrics.alignment(est.Q[ie], gt.Q[ig], "se3")
    raw, smooth = (rt_from_dq(metrics.apply_alignment(T, np.asarray(Q)))[1] for Q in (est.Q, S))
    truth = rt_from_dq(np.asarray(gt.Q, np.float64))[1]
    t0 = est.t[0]
    fig = plt.figure(figsize=(12, 4.6), layout="constrained")
    grid = fig.add_gridspec(1, 2, width_ratios=(1.1, 1))
    top = fig.add_subplot(grid[:, 0])
    inside = (gt.t >= est.t[0]) & (gt.t <= est.t[-1])
    top.plot(truth[inside, 0], truth[inside, 1], color="k", lw=1.0, label="ground truth")
    top.plot(raw[:, 0], raw[:, 1], color="0.55", lw=0.7, label="estimate (raw)")
    top.plot(smooth[:, 0], smooth[:, 1], color="#d62728", lw=0.9, label="dqjax default")
    top.set(xlabel="x [m]", ylabel="y [m]", title="top view, the whole run")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(loc="best", fontsize=8)
    # the speed from one frame to the next: what the one-frame RPE sees (no alignment
    # enters); the truth's at the estimate's matched samples, the same frames apart
    mid = 0.5 * (est.t[0] + est.t[-1])
    k = ie[np.abs(est.t[ie] - mid) <= args.seconds / 2]
    k = k[np.isin(k + 1, ie)]
    g_at = dict(zip(ie, ig, strict=True))
    dt = est.t[k + 1] - est.t[k]
    speed = lambda p, a, b: np.linalg.norm(p[b] - p[a], axis=1) / dt
    ax = fig.add_subplot(grid[:, 1])
    tk = est.t[k] - t0
    ax.plot(tk, speed(truth, [g_at[i] for i in k], [g_at[i + 1] for i in k]), color="k",
            lw=1.0, label="ground truth")  # fmt: skip
    ax.plot(tk, speed(raw, k, k + 1), color="0.55", lw=0.8, label="estimate (raw)")
    ax.plot(tk, speed(smooth, k, k + 1), color="#d62728", lw=1.0, label="dqjax default")
    ax.set(xlabel="time [s]", ylabel="speed, frame to frame [m/s]")
    ax.set_title(f"{args.seconds:g} s of the run: the frame-to-frame motion")
    ax.legend(loc="best", fontsize=8)
    fig.suptitle(
        "EuRoC MH_04, a monocular visual-inertial SLAM system's real-time poses: raw, "
        "smoothed by dqjax's default (no settings), and the ground truth",
        fontsize=10,
    )
    fig.savefig(args.output, dpi=110)
    print(f"{choice}\nwrote {args.output}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
