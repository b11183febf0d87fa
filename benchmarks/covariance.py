"""How well the covariance of the smoothed poses (``dqjax.smooth(..., covariance=True)``) holds
the errors: their normalised estimation error squared (NEES) against a truth.

    python benchmarks/covariance.py [--data ../shared/data] [--seeds 20] [--quick]

- **Synthetic.** The paper's protocol (``dqjax.synthetic.paper_trajectory``, 500 poses at 30
  Hz, noise and 5 % outliers) and a correlated-noise variant (the same trajectories, each
  pose's error a Gaussian perturbation on the right shared by three neighbouring poses: a
  moving average), ``--seeds`` each; the truth is the noise-free trajectory. Per filter (the
  default, ``Loess()`` and the line fits ``PCA()``, ``WPCA()``, ``IRLS()``, window 19,
  linearised): the mean NEES of the smoothed poses (6 degrees of freedom: 6 is
  calibrated) and the share of poses inside the 95 % ellipsoid (chi-square, 6 degrees).
- **Real.** Every estimate with its ground truth in the data folder (as
  ``real_estimates.py``): the one-frame increments of the smoothed estimate against the
  truth's (samples matched within 10 ms), the mean NEES of the increment's rotation and
  translation apart (3 degrees of freedom each).
- **Cost.** ``smooth`` with and without ``covariance=True`` (the default, second calls), at
  3,600 and 100,000 poses; and ``PCA()`` (linearised) at 3,600.

Floors (issue 49): synthetic mean NEES within [5, 7.5] and the ellipsoid holding 92-97 %;
real increments' NEES within [2, 4.5] on at least 12 of 15 runs and below 10 on every run;
the covariance at most 2x the smoothing alone.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))

import real_estimates as R  # noqa: E402 (the runs, their reading and the data folder)

import dqjax  # noqa: E402
from dqjax import consistency, dualquat, filters, synthetic  # noqa: E402

CHI2_95 = {3: 7.8147, 6: 12.5916}
FILTERS = (("default", None), ("Loess()", filters.Loess()), ("PCA()", filters.PCA()),
           ("WPCA()", filters.WPCA()), ("IRLS()", filters.IRLS()))  # fmt: skip


def correlated(truth: np.ndarray, seed: int, sig: tuple[float, float] = (0.01, 0.01)) -> np.ndarray:
    """``truth`` with an error shared by three neighbouring poses (a moving average of white
    Gaussian perturbations, ``sig`` radians and units per component)."""
    rng = np.random.default_rng(1000 + seed)
    n = len(truth)
    w = rng.normal(size=(n + 2, 6)) * np.repeat(sig, 3)
    e = (w[2:] + w[1:-1] + w[:-2]) / np.sqrt(3.0)
    return np.asarray(dualquat.mul(truth, dualquat.exp(e / 2)), np.float64)


def synthetic_rows(seeds: int) -> list[tuple[str, str, float, float]]:
    rows = []
    for variant in ("paper's protocol", "correlated noise"):
        for name, f in FILTERS:
            vals = []
            for s in range(seeds):
                tr = synthetic.paper_trajectory(s)
                noisy = tr.noisy if variant == "paper's protocol" else correlated(tr.truth, s)
                S, cov = dqjax.smooth(noisy, f, timestamps=tr.t, covariance=True)
                vals.append(
                    consistency.nees(
                        consistency.errors(np.asarray(S, np.float64), tr.truth), cov.poses
                    )
                )
            v = np.concatenate(vals)
            rows.append((variant, name, float(v.mean()), float(np.mean(v <= CHI2_95[6]))))
    return rows


def real_rows(data: str) -> list[tuple[str, float, float, str]]:
    rows = []
    for r in R.runs_in(data):
        e, g = R._read(r)
        try:
            S, cov = dqjax.smooth(e.Q, timestamps=e.t, covariance=True)
        except ValueError as err:
            rows.append((r["name"], float("nan"), float("nan"), str(err).split(": ", 2)[-1][:60]))
            continue
        c = consistency.consistency(
            e.t, np.asarray(S, np.float64), cov.poses, g.t, g.Q, increments=cov.increments
        )  # as dqjax eval --nees
        nr, nt = c.increments["rotation"], c.increments["translation"]
        rows.append((r["name"], nr.mean, nt.mean, ""))
    return rows


def cost_rows(quick: bool = False) -> list[tuple[str, int, float, float]]:
    out = []
    cases = [("default", None, 3600), ("PCA()", filters.PCA(), 3600)]
    cases += [] if quick else [("default", None, 100_000)]
    for name, f, n in cases:
        tr = synthetic.paper_trajectory(0, n=n, knots=max(5, n // 100))
        Q, t = tr.noisy, tr.t
        for _ in range(2):  # the second calls
            t0 = time.perf_counter()
            np.asarray(dqjax.smooth(Q, f, timestamps=t))
            plain = time.perf_counter() - t0
            t0 = time.perf_counter()
            S, cov = dqjax.smooth(Q, f, timestamps=t, covariance=True)
            np.asarray(S)
            both = time.perf_counter() - t0
        out.append((name, n, plain, both))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=R.DATA)
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="3 seeds, no 100,000-pose timing")
    args = ap.parse_args()
    seeds = 3 if args.quick else args.seeds
    print(f"Synthetic, {seeds} seeds x 500 poses: mean NEES of the poses (6 dof), share inside "
          "the 95 % ellipsoid")  # fmt: skip
    print("| noise | filter | mean NEES | inside 95 % |\n|---|---|---|---|")
    syn = synthetic_rows(seeds)
    for v, f, m, c in syn:
        print(f"| {v} | {f} | {m:.2f} | {100 * c:.1f} % |")
    rows = real_rows(args.data) if os.path.isdir(args.data) else []
    if rows:
        print("\nReal: mean NEES of the one-frame increments, the default (3 dof each)")
        print("| run | rotation | translation | note |\n|---|---|---|---|")
        for n, r, t, why in rows:
            print(f"| {n} | {r:.2f} | {t:.2f} | {why} |")
    costs = cost_rows(args.quick)
    print("\nCost (second calls):")
    for name, n, plain, both in costs:
        print(f"  {name}, {n:,} poses: smooth {plain:.3f} s, with covariance {both:.3f} s "
              f"({both / plain:.2f}x)")  # fmt: skip
    print("\nFloors (issue 49):")
    ok = all(5 <= m <= 7.5 and 0.92 <= c <= 0.97 for *_, m, c in syn)
    print(f"- synthetic: mean NEES {min(m for *_, m, _ in syn):.2f}-{max(m for *_, m, _ in syn):.2f}"
          f" (floor 5-7.5), inside 95 %: {100 * min(c for *_, c in syn):.1f}-"
          f"{100 * max(c for *_, c in syn):.1f} % (floor 92-97 %): {'met' if ok else 'NOT met'}")  # fmt: skip
    if rows:
        vals = [(r, t) for _, r, t, _ in rows]
        inside = sum(1 for r, t in vals if 2 <= r <= 4.5 and 2 <= t <= 4.5)
        below = all(r < 10 and t < 10 for r, t in vals)
        print(f"- real: both blocks within [2, 4.5] on {inside} of {len(vals)} runs (floor 12 of "
              f"15), every run below 10: {below}: {'met' if inside >= 12 and below else 'NOT met'}")  # fmt: skip
    worst = max(b / p for name, _, p, b in costs if name == "default")
    lines = max(b / p for name, _, p, b in costs if name != "default")
    print(f"- cost: the default at most {worst:.2f}x the smoothing alone, the line fits "
          f"{lines:.0f}x (floor 2x): {'met' if max(worst, lines) <= 2 else 'NOT met'}")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
