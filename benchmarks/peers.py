"""dqjax beside the smoothers a user would pick instead, on the same data: accuracy and poses/s.

Peers (``pip install -e ".[peers]"`` for gtsam):

- **gtsam**: a robust factor-graph batch smoother. One ``Pose3`` per sample; a robust prior
  (Huber) on each measured pose; a constant-velocity factor on each three consecutive poses
  ``x0, x1, x2`` whose error is ``Log((x0^-1 x1)^-1 (x1^-1 x2))``, the change of the relative
  motion from one step to the next (a ``gtsam.CustomFactor`` with analytic Jacobians by the
  chain rule of gtsam's own ``between``/``Logmap`` Jacobians); Levenberg-Marquardt. Its noise
  levels (prior sigmas, smoothness sigmas, the Huber threshold) are chosen by a grid search on
  training data, never on the evaluation data.
- **scipy**: what an everyday user writes: ``scipy.signal.savgol_filter`` on the positions and
  a windowed ``scipy.spatial.transform.Rotation.mean`` of the rotations; its window and
  polynomial order chosen by the same grid search.

Data:

- the paper's synthetic protocol (evaluation seeds 0.., training seeds 1000..);
- EuRoC MH_01 ground truth at 20 Hz plus the paper's noise model (``synthetic.perturb``,
  3x the median step, 5 % outliers at 10x); training: V2_01's ground truth with its own noise;
- the EuRoC VIO estimates (ATE and RPE ratios to the raw estimate, as in
  ``real_estimates.py``); each run is evaluated with the peers tuned on the other run.

dqjax rows: the default (``dqjax.smooth(Q, timestamps=t)``, the data-only choice), and for the
VIO estimates ``dqjax tune`` on the other run. poses/s is measured on a second call (compiled;
gtsam and scipy have nothing to compile), the batch of trajectories at once for dqjax, one by
one for the peers.

Run: ``python benchmarks/peers.py [--data ../shared/data] [--seeds 20] [--quick]``.
"""

from __future__ import annotations

import argparse
import itertools
import os
import time
from collections.abc import Callable

import numpy as np
from scipy.signal import savgol_filter
from scipy.spatial.transform import Rotation

import dqjax
from dqjax import dualquat, filters, io, metrics, synthetic, tune

#: The peers' grid searches on real data run on the first EXCERPT poses (a minute at 20 Hz;
#: gtsam takes seconds per thousand poses and the grid has 18 points).
EXCERPT = 1200

Smoother = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (t (N,), Q (N, 8)) -> (N, 8)


# --- conversions --------------------------------------------------------------------------


def to_rt(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(N, 8)`` dual quaternions to wxyz quaternions ``(N, 4)`` and translations ``(N, 3)``."""
    r, t = dualquat.to_rt(np.asarray(Q, np.float64))
    return np.asarray(r), np.asarray(t)


def from_rt(r: np.ndarray, t: np.ndarray, like: np.ndarray) -> np.ndarray:
    Q = np.asarray(dualquat.from_rt(np.asarray(r, np.float64), np.asarray(t, np.float64)))
    return np.asarray(dualquat.align(Q, like))


# --- gtsam --------------------------------------------------------------------------------


def gtsam_smoother(sig_r: float, sig_t: float, lam_r: float, lam_t: float, k: float) -> Smoother:
    """The robust constant-velocity factor graph: prior sigmas ``sig_r`` (rad), ``sig_t``
    (length), smoothness sigmas ``lam_r * sig_r`` and ``lam_t * sig_t``, Huber threshold ``k``
    (whitened units)."""
    import gtsam

    prior = gtsam.noiseModel.Robust.Create(
        gtsam.noiseModel.mEstimator.Huber.Create(k),
        gtsam.noiseModel.Diagonal.Sigmas(np.array([sig_r] * 3 + [sig_t] * 3)),
    )
    smooth = gtsam.noiseModel.Diagonal.Sigmas(np.array([lam_r * sig_r] * 3 + [lam_t * sig_t] * 3))

    def cv_error(this, values, H):
        k0, k1, k2 = this.keys()
        x0, x1, x2 = values.atPose3(k0), values.atPose3(k1), values.atPose3(k2)
        J = [np.zeros((6, 6), order="F") for _ in range(7)]
        d1 = x0.between(x1, J[0], J[1])
        d2 = x1.between(x2, J[2], J[3])
        r = d1.between(d2, J[4], J[5])
        e = gtsam.Pose3.Logmap(r, J[6])
        if H is not None:
            A, B = J[6] @ J[4], J[6] @ J[5]
            H[0] = A @ J[0]
            H[1] = A @ J[1] + B @ J[2]
            H[2] = B @ J[3]
        return e

    def run(t: np.ndarray, Q: np.ndarray) -> np.ndarray:
        r, p = to_rt(Q)
        graph = gtsam.NonlinearFactorGraph()
        init = gtsam.Values()
        for i in range(len(Q)):
            pose = gtsam.Pose3(gtsam.Rot3.Quaternion(*r[i]), p[i])
            graph.add(gtsam.PriorFactorPose3(i, pose, prior))
            init.insert(i, pose)
        for i in range(len(Q) - 2):
            graph.add(gtsam.CustomFactor(smooth, [i, i + 1, i + 2], cv_error))
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(50)
        params.setRelativeErrorTol(1e-6)
        res = gtsam.LevenbergMarquardtOptimizer(graph, init, params).optimize()
        out_r = np.empty_like(r)
        out_p = np.empty_like(p)
        for i in range(len(Q)):
            pose = res.atPose3(i)
            qq = pose.rotation().toQuaternion()
            out_r[i] = (qq.w(), qq.x(), qq.y(), qq.z())
            out_p[i] = pose.translation()
        return from_rt(out_r, out_p, Q)

    return run


def gtsam_grid(noise_r: float, noise_t: float, quick: bool) -> list[tuple[str, Smoother]]:
    """The smoothness sigmas relative to the prior's (``lam``), Huber at 1.345 (the usual
    95 %-efficiency constant); :func:`choose` then tries other thresholds at the best."""
    lams = (0.01, 0.03, 0.1, 0.3) if not quick else (0.03, 0.1)
    return [
        (
            f"gtsam lam_r {lr}, lam_t {lt}, huber 1.345",
            gtsam_smoother(noise_r, noise_t, lr, lt, 1.345),
        )
        for lr, lt in itertools.product(lams, lams)
    ]


def gtsam_refine(name: str, noise_r: float, noise_t: float) -> list[tuple[str, Smoother]]:
    """The Huber thresholds 0.5 and 3 at the grid's best ``lam`` pair."""
    lr, lt = (float(x.split()[1].rstrip(",")) for x in name.split("lam_")[1:])
    return [
        (f"gtsam lam_r {lr}, lam_t {lt}, huber {k}", gtsam_smoother(noise_r, noise_t, lr, lt, k))
        for k in (0.5, 3.0)
    ]


# --- scipy --------------------------------------------------------------------------------


def scipy_smoother(window: int, order: int) -> Smoother:
    """Savitzky-Golay on the positions, windowed ``Rotation.mean`` (the window truncated at
    the ends) of the rotations."""
    h = window // 2

    def run(t: np.ndarray, Q: np.ndarray) -> np.ndarray:
        r, p = to_rt(Q)
        ps = savgol_filter(p, window, order, axis=0, mode="interp")
        rot = Rotation.from_quat(r[:, [1, 2, 3, 0]])
        out = np.empty_like(r)
        for i in range(len(Q)):
            m = rot[max(0, i - h) : i + h + 1].mean().as_quat()
            out[i] = (m[3], m[0], m[1], m[2])
        return from_rt(out, ps, Q)

    return run


def scipy_grid(quick: bool) -> list[tuple[str, Smoother]]:
    windows = (5, 9, 13, 19, 27) if not quick else (9, 19)
    return [
        (f"scipy window {w}, order {o}", scipy_smoother(w, o))
        for w, o in itertools.product(windows, (2, 3))
        if o < w
    ]


# --- evaluation ---------------------------------------------------------------------------


def rms(est: list[np.ndarray], ref: list[np.ndarray]) -> tuple[float, float]:
    """RMSE over every pose of every trajectory: rotation (deg), translation."""
    ang, dist = zip(
        *(metrics.pose_errors(e, r) for e, r in zip(est, ref, strict=True)), strict=True
    )
    a = np.concatenate([np.asarray(x) for x in ang])
    d = np.concatenate([np.asarray(x) for x in dist])
    return float(np.degrees(np.sqrt(np.mean(a**2)))), float(np.sqrt(np.mean(d**2)))


def run_all(f: Smoother, ts: list[np.ndarray], Qs: list[np.ndarray]) -> tuple[list, float]:
    t0 = time.perf_counter()
    out = [f(t, Q) for t, Q in zip(ts, Qs, strict=True)]
    return out, time.perf_counter() - t0


def choose(
    grid: list[tuple[str, Smoother]],
    score: Callable[[list[np.ndarray]], float],
    ts,
    Qs,
    refine: Callable[[str], list[tuple[str, Smoother]]] | None = None,
) -> tuple[str, Smoother, float]:
    """The grid point with the lowest training score (then ``refine``'s points around it);
    prints the search's cost."""
    t0 = time.perf_counter()
    best = min(((score(run_all(f, ts, Qs)[0]), name, f) for name, f in grid), key=lambda x: x[0])
    tried = len(grid)
    if refine is not None:
        more = refine(best[1])
        tried += len(more)
        best = min(
            [best] + [(score(run_all(f, ts, Qs)[0]), n, f) for n, f in more], key=lambda x: x[0]
        )
    print(
        f"    grid: {tried} settings in {time.perf_counter() - t0:.0f} s -> {best[1]} (score {best[0]:.4f})"
    )
    return best[1], best[2], best[0]


def rmse_score(ref: list[np.ndarray], noisy: list[np.ndarray]) -> Callable:
    """Training score: the sum of the rotation and translation RMSE, each relative to the
    input's (so that neither unit dominates)."""
    r0, t0 = rms(noisy, ref)
    return lambda est: rms(est, ref)[0] / r0 + rms(est, ref)[1] / t0


def table_rms(rows: list[tuple[str, tuple[float, float], float, int]]) -> None:
    base = next(r for r in rows if r[0].startswith("dqjax default"))
    print("| method | rotation RMSE [deg] | translation RMSE | poses/s | dqjax default's poses/s over it |")  # fmt: skip
    print("|---|---|---|---|---|")
    for name, (er, et), sec, n in rows:
        speed = n / sec if sec else float("nan")
        ratio = (base[3] / base[2]) / speed if sec else float("nan")
        print(f"| {name} | {er:.4f} | {et:.5f} | {speed:,.0f} | {ratio:.1f}x |")


def dqjax_default(ts: list[np.ndarray], Qs: list[np.ndarray]) -> tuple[list, float]:
    """The default on every trajectory (stacked when they have one length), timed on the
    second call."""
    same = len({len(q) for q in Qs}) == 1

    def go():
        if same:
            out = np.asarray(dqjax.smooth(np.stack(Qs), timestamps=np.stack(ts)))
            return list(out)
        return [np.asarray(dqjax.smooth(Q, timestamps=t)) for t, Q in zip(ts, Qs, strict=True)]

    go()
    t0 = time.perf_counter()
    out = go()
    return out, time.perf_counter() - t0


def accuracy_section(title: str, train, evaluate, quick: bool, noise: tuple[float, float]):
    """One data set with a known truth: ``train``/``evaluate`` are ``(ts, noisy, truth)``."""
    print(f"\n## {title}\n")
    ts, Qs, Gs = evaluate
    n = sum(len(q) for q in Qs)
    rows = [("input", rms(Qs, Gs), 0.0, n)]
    out, sec = dqjax_default(ts, Qs)
    rows.append(("dqjax default (Auto)", rms(out, Gs), sec, n))
    score = rmse_score(train[2], train[1])
    refine = None if quick else (lambda name: gtsam_refine(name, *noise))
    for grid, ref in ((gtsam_grid(*noise, quick), refine), (scipy_grid(quick), None)):
        name, f, _ = choose(grid, score, train[0], train[1], ref)
        out, sec = run_all(f, ts, Qs)
        rows.append((f"{name} (tuned)", rms(out, Gs), sec, n))
    table_rms(rows)


def vio_section(data: str, quick: bool, steps: int) -> None:
    print("\n## EuRoC VIO estimates (ratios to the raw estimate; below 1 is better)\n")
    runs = {}
    for stem in ("MH_01_easy", "V2_01_easy"):
        e = io.read_tum(os.path.join(data, "euroc", f"{stem}_vio_stereo_estimate.tum"))
        g = io.read_tum(os.path.join(data, "euroc", f"{stem}_groundtruth.tum"))
        runs[stem] = (np.asarray(e.t[1:]), np.asarray(e.Q[1:]), g)

    def figs(stem: str, est: np.ndarray) -> metrics.Figures:
        t, Q, g = runs[stem]
        return metrics.evaluate(t, est, g.t, g.Q)

    def score_on(stem: str) -> Callable:
        t, Q, g = runs[stem]
        raw = metrics.evaluate(t[:EXCERPT], Q[:EXCERPT], g.t, g.Q)

        def score(out: list[np.ndarray]) -> float:
            r = metrics.evaluate(t[:EXCERPT], out[0], g.t, g.Q).ratios(raw)
            return (r.rpe1_t + r.rpe1_r + r.rpe1s_t + r.rpe1s_r) / 4

        return score

    grids = {"gtsam": gtsam_grid(0.001, 0.005, quick), "scipy": scipy_grid(quick)}
    print("| evaluated on | method | ATE | RPE1 t | RPE1 rot | RPE 1 s t | RPE 1 s rot | poses/s |")
    print("|---|---|---|---|---|---|---|---|")
    for stem, other in (("MH_01_easy", "V2_01_easy"), ("V2_01_easy", "MH_01_easy")):
        t, Q, _ = runs[stem]
        raw = figs(stem, Q)
        rows = []
        out, sec = dqjax_default([t], [Q])
        rows.append(("dqjax default (Auto)", out[0], sec))
        to, Qo, go = runs[other]
        start = filters.Auto().choose(Qo, to).tunable()
        freeze = [f"blend[{i}]" for i, b in enumerate(start.blend) if float(b) == 0.0]
        res = tune.fit(
            start, [(to, Qo)], [(go.t, go.Q)], steps=steps, progress=False, freeze=freeze
        )
        dqjax.smooth(Q, res.filter, timestamps=t)
        t0 = time.perf_counter()
        tuned = np.asarray(dqjax.smooth(Q, res.filter, timestamps=t))
        rows.append((f"dqjax tune on {other[:5]}", tuned, time.perf_counter() - t0))
        for label, grid in grids.items():
            print(f"    [{label} for {stem[:5]}, tuned on {other[:5]}]")
            ref = None if quick or label != "gtsam" else (lambda n: gtsam_refine(n, 0.001, 0.005))
            name, f, _ = choose(grid, score_on(other), [to[:EXCERPT]], [Qo[:EXCERPT]], ref)
            o, sec = run_all(f, [t], [Q])
            rows.append((f"{name} (tuned on {other[:5]})", o[0], sec))
        for name, est, sec in rows:
            r = figs(stem, est).ratios(raw)
            print(f"| {stem[:5]} | {name} | {r.ate:.3f} | {r.rpe1_t:.3f} | {r.rpe1_r:.3f} | "
                  f"{r.rpe1s_t:.3f} | {r.rpe1s_r:.3f} | {len(Q) / sec:,.0f} |")  # fmt: skip


def main() -> None:
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--data",
        default=os.environ.get("DQJAX_DATA", os.path.join(here, "..", "..", "shared", "data")),
    )
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--train", type=int, default=3, help="training seeds for the peers' grids")
    ap.add_argument("--steps", type=int, default=100, help="dqjax tune steps (VIO)")
    ap.add_argument("--quick", action="store_true", help="5 seeds, small grids, 20 tune steps")
    args = ap.parse_args()
    if args.quick:
        args.seeds, args.train, args.steps = 5, 2, 20
    t_start = time.perf_counter()

    ev = synthetic.paper_batch(range(args.seeds), n=500)
    tr = synthetic.paper_batch(range(1000, 1000 + args.train), n=500)
    # the protocol's noise: uniform +-0.02 (rad on the angle, units on the translation)
    accuracy_section(
        f"The paper's synthetic protocol ({args.seeds} x 500 poses; peers tuned on "
        f"{args.train} training seeds)",
        (list(tr.t), list(tr.noisy), list(tr.truth)),
        (list(ev.t), list(ev.noisy), list(ev.truth)),
        args.quick,
        (0.02, 0.012),
    )

    def noisy_gt(stem: str, seed: int) -> tuple[list, list, list]:
        g = io.read_tum(os.path.join(args.data, "euroc", f"{stem}_groundtruth.tum"))
        d = synthetic.perturb(np.asarray(g.Q[::10]), np.asarray(g.t[::10]), seed=seed)
        return [d.t], [d.noisy], [d.truth]

    mh = noisy_gt("MH_01_easy", 0)
    v2 = tuple([x[0][:EXCERPT]] for x in noisy_gt("V2_01_easy", 1))  # the grid's training data
    step_r, step_t = (float(np.median(e)) for e in dualquat.distance(mh[2][0][1:], mh[2][0][:-1]))
    accuracy_section(
        f"EuRoC MH_01 ground truth at 20 Hz ({len(mh[1][0])} poses) + the paper's noise model "
        "(3x the median step, 5 % outliers at 10x); peers tuned on V2_01's (its first minute) + noise",
        v2, mh, args.quick, (3 * step_r / np.sqrt(3), 3 * step_t / np.sqrt(3)),
    )  # fmt: skip
    vio_section(args.data, args.quick, args.steps)
    print(f"\ntotal {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
