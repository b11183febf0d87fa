"""The default's reading of the translation noise against the truth's, at each run's rate and
decimated: where the choice's evidence goes wrong at low rates (issue 58).

    python benchmarks/noise_level.py [--data ../shared/data] [--runs NAME...]

Per run of ``real_estimates.py`` (keyframe estimates left out: too few evenly spaced samples
to read a noise) and per rate (its own; every ``k``-th pose of a run faster than 15 Hz, ``k``
its rate over 10, 6.7 and 5 Hz rounded, as ``real_estimates.py``'s decimated rows):

- ``read / truth``: the translation noise ``gamma(0)`` of ``Auto().choose`` (the increments'
  noise variance, :class:`dqjax.filters.BlockChoice` ``gamma``) over the truth's, the mean
  squared difference of the estimate's one-frame position increments and the truth's
  (consecutive samples matched within 10 ms, after the rigid alignment);
- ``lag1 read / truth``: the noise's lag-one correlation ``gamma(1) / gamma(0)``, read and
  true;
- ``decimation check``: ``gamma(0)`` read from every second pose (both phases, their mean)
  over what the noise read at the rate predicts for it, ``2 gamma(0) + 2 gamma(1)``: 1 where
  the model holds; larger where the motion leaks into the reading more at the coarser rate.

NumPy and the choice only (no smoothing): a few seconds a row.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
sys.path.insert(0, os.path.dirname(__file__))

import real_estimates as re_  # noqa: E402

from dqjax import dualquat, filters  # noqa: E402
from dqjax.geometry.align import MATCH_TOL, match, umeyama  # noqa: E402


def _read_noise(Q: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The translation noise autocovariance ``gamma(0 ..)`` the default reads."""
    return np.asarray(filters.Auto().choose(Q, t).translation.gamma, np.float64)


def _true_noise(e, g) -> np.ndarray:
    """The truth's ``gamma(0), gamma(1)``: the autocovariance (summed over the components)
    of the estimate's one-frame position increments minus the truth's, aligned."""
    ie, ig = match(e.t, g.t, MATCH_TOL)
    pe = np.asarray(dualquat.translation(np.asarray(e.Q)[ie]), np.float64)
    pg = np.asarray(dualquat.translation(np.asarray(g.Q)[ig]), np.float64)
    _, R, _ = umeyama(pg, pe)
    n = np.diff(pe, axis=0) - np.diff(pg, axis=0) @ R.T
    n = n[np.diff(ie) == 1]  # consecutive samples only
    return np.asarray([np.mean(np.sum(n * n, 1)), np.mean(np.sum(n[:-1] * n[1:], 1))])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=re_.DATA)
    ap.add_argument("--runs", nargs="*", help="only runs whose name contains one of these")
    args = ap.parse_args()
    runs = [r for r in re_.runs_in(args.data) if "keyframe" not in r["estimator"]]
    if args.runs:
        runs = [r for r in runs if any(s in r["name"] for s in args.runs)]
    if not runs:
        print(f"no estimate with its ground truth under {args.data}")
        return 1
    print("| run | Hz | read / truth | lag1 read / truth | decimation check |")
    print("|---|---|---|---|---|")
    for r in runs:
        e0, g = re_._read(r)
        rate = 1.0 / float(np.median(np.diff(np.asarray(e0.t, np.float64))))
        ks = [1] + ([int(round(rate / hz)) for hz in re_.RATES] if rate >= 15 else [])
        for k in ks:
            e = e0.select(np.arange(0, len(e0.Q), k))
            t = np.asarray(e.t, np.float64)
            gam = _read_noise(np.asarray(e.Q), t)
            true = _true_noise(e, g)
            coarse = np.mean([_read_noise(np.asarray(e.Q)[p::2], t[p::2])[0] for p in (0, 1)])
            check = coarse / (2 * gam[0] + 2 * gam[1])
            print(f"| {r['name']} | {rate / k:.1f} | {gam[0] / true[0]:.2f} | "
                  f"{gam[1] / gam[0]:.2f} / {true[1] / true[0]:.2f} | {check:.2f} |",
                  flush=True)  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
