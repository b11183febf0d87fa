"""Real estimates against their ground truth: what the default filter does on every kind of
real estimate in the data folder, beside what a well-chosen filter could do.

    python benchmarks/real_estimates.py [--data ../shared/data] [--steps 100] [--runs NAME...]

Every ``<sequence>_<estimator>_estimate.tum`` with a ``<sequence>_groundtruth.tum`` beside it
(under ``$DQJAX_DATA``, else ``../shared/data``) is a run; the first row of a VIO estimate
(``_vio_``), a start-up identity, is dropped. Each estimate is matched to its ground truth
by time (nearest sample within 10 ms, as evo), and each figure is a ratio to the raw estimate's (below
1 is better): ATE (after rigid alignment), RPE over one frame and over one second,
translation and rotation (RMSE), and the median and the mean of the one-frame RPE. Rows:

- ``default``: ``dqjax.smooth(Q, timestamps=t)`` (the data-only choice, ``filters.Auto``);
- ``tuned``: ``dqjax tune`` (RPE loss; it starts from each block chosen with the truth of
  its training runs) on other runs of the same estimator, applied here: for an estimator
  with numbered runs, trained on the first three and applied to the rest; otherwise trained
  on the other sequence;
- ``best``: the best fixed ``Loess`` chosen *with* the ground truth, one block at a time
  (the other block left as it is): kernel half-widths of 1.5, 2, 3, 4, 6, 8, 12, 16 and 24
  median steps, degree 1 or 2, split space, or the block left alone when nothing helps.

``captured`` is ``(1 - default) / (1 - best)`` of the one-frame RPE of each block. At the
end, the floors of issues 27, 34 and 48, each with its figure, and the default's time
against the time of the ``Loess`` it chose.

**Decimated rows.** Every run sampled faster than 15 Hz is also taken every ``k``-th pose,
``k`` its rate over 10, 6.7 and 5 Hz rounded (EuRoC's 20 Hz every 2nd, 3rd and 4th pose, a
30 Hz camera every 3rd, 4th and 6th): the motion is then fast for the sampling, where the
noise is hardest to tell from the motion. Each such row gives the default's largest ratio
over every figure, its one-frame translation RPE (RMSE, mean and median, ratios to the
decimated raw estimate's), the truth-chosen best's RMSE, and the best of the candidates
that raise neither the median nor the mean (``--no-decimated`` leaves them out).
"""

from __future__ import annotations

import argparse
import glob
import os
import re
import subprocess
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import dqjax  # noqa: E402
from dqjax import filters, io, metrics  # noqa: E402
from dqjax.cli import main as cli  # noqa: E402
from dqjax.geometry import algebra  # noqa: E402
from dqjax.geometry.align import MATCH_TOL, match  # noqa: E402
from dqjax.tune import start  # noqa: E402

#: The data folder: ``$DQJAX_DATA``, else ``../shared/data`` beside the repository.
DATA = os.environ.get(
    "DQJAX_DATA",
    os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "data"),
)
NAMES = ("ATE", "RPE1 t", "RPE1 rot", "RPE1s t", "RPE1s rot", "t med", "t mean", "rot med",
         "rot mean")  # fmt: skip


def runs_in(data: str) -> list[dict]:
    """Every estimate with its ground truth: name, sequence, estimator, group, paths."""
    out = []
    for est in sorted(glob.glob(os.path.join(data, "**", "*_estimate.tum"), recursive=True)):
        folder, base = os.path.split(est)
        for gt in sorted(glob.glob(os.path.join(folder, "*_groundtruth.tum"))):
            seq = os.path.basename(gt)[: -len("_groundtruth.tum")]
            if base.startswith(seq + "_"):
                estimator = base[len(seq) + 1 : -len("_estimate.tum")]
                group = re.sub(r"_run\d+$", "", estimator)
                out.append(dict(name=base[: -len("_estimate.tum")], seq=seq,
                                estimator=estimator, group=group, est=est, gt=gt))  # fmt: skip
                break
    return out


def figures(e, g, Q) -> np.ndarray:
    """The RMSE figures of :func:`dqjax.metrics.evaluate`, then the median and the mean of
    the one-frame RPE, translation and rotation (what evo prints beside the RMSE)."""
    f = metrics.evaluate(e.t, Q, g.t, g.Q)
    ie, ir = match(e.t, g.t, MATCH_TOL)
    i = np.arange(len(ie) - 1)
    ang, dist = algebra.relative_errors(np.asarray(Q, np.float64)[ie],
                                        np.asarray(g.Q, np.float64)[ir], i, i + 1)  # fmt: skip
    stats = [np.median(dist), np.mean(dist), np.median(ang), np.mean(ang)]
    return np.asarray(list(f[:5]) + stats)


def best_of_grid(e, g) -> tuple[list[float], list[str]]:
    """The truth-chosen best one-frame RPE ratio of each block, and its filter in words
    (:func:`dqjax.tune.start.best_of_grid`, the grid ``dqjax tune`` starts from)."""
    rot = start.best_of_grid([e], [g], 0, (2,))  # RPE1 rot
    tr = start.best_of_grid([e], [g], 1, (1,))  # RPE1 t
    say = lambda b: f"degree {b.degree}, {b.halfwidth:g} steps" if b.smoothed else "leave"
    return [rot.score, tr.score], [say(rot), say(tr)]


def _tune(train: list[dict], truths: list[str], steps: int, out: str, group: str) -> str:
    """``dqjax tune`` of the estimates of ``train`` against the files ``truths``, to
    ``out``; returns the training runs' names."""
    argv = ["tune", *[m["est"] for m in train], "--truth", *truths, "-o", out, "--quiet",
            "--steps", str(steps)]  # fmt: skip
    if "_vio_" in "_" + group + "_":
        argv.append("--drop-first")
    t0 = time.perf_counter()
    assert cli(argv) == 0, argv
    names = ", ".join(m["name"] for m in train)
    print(f"[tuned on {names} in {time.perf_counter() - t0:.0f} s]")
    return names


def tune_groups(runs: list[dict], steps: int, tmp: str) -> dict[str, list[tuple]]:
    """The tuned filters that apply to each run, with what they were trained on: against
    the ground truth, and for numbered runs of one sequence also against each other (each
    training run's "truth" the next run's estimate: tuning without a ground truth)."""
    by_group: dict[str, list[dict]] = {}
    for r in runs:
        by_group.setdefault(r["group"], []).append(r)
    applied: dict[str, list[tuple]] = {}
    for group, members in by_group.items():
        numbered = all(re.search(r"_run\d+$", m["estimator"]) for m in members)
        if numbered and len(members) > 3:
            plans = [(members[:3], members[3:])]
        elif len(members) > 1:
            plans = [([o for o in members if o is not m], [m]) for m in members]
        else:
            continue
        for train, test in plans:
            out = os.path.join(tmp, f"{group}-{test[0]['name']}.json")
            names = _tune(train, [m["gt"] for m in train], steps, out, group)
            for m in test:
                applied.setdefault(m["name"], []).append((filters.load(out), f"tuned on {names}"))
            if numbered and len(train) > 1:
                out = os.path.join(tmp, f"{group}-{test[0]['name']}-cross.json")
                others = [train[(k + 1) % len(train)]["est"] for k in range(len(train))]
                names = _tune(train, others, steps, out, group)
                for m in test:
                    label = "tuned, no truth: runs against each other"
                    applied[m["name"]].append((filters.load(out), label))
    return applied


def predicted_and_measured(e, g, raw: np.ndarray, choice) -> list[tuple[str, bool, float, float]]:
    """Per block, the predicted one-frame RPE ratio of the candidate the default took (of
    least prediction where it left the block alone) and the ratio that candidate measures
    with the ground truth, that block alone smoothed."""
    out = []
    for k, (name, b) in enumerate(
        (("rotation", choice.rotation), ("translation", choice.translation))
    ):
        if not np.isfinite(b.scores).any():
            continue
        i = (np.flatnonzero((b.degrees == b.degree) & np.isclose(b.bandwidths, b.bandwidth))[0]
             if b.smoothed else int(np.nanargmin(b.scores)))  # fmt: skip
        blend = (1.0, 0.0) if k == 0 else (0.0, 1.0)
        f = filters.Loess(3, degree=int(b.degrees[i]), space="split", bandwidth=float(b.bandwidths[i]),
                          blend=blend, max_window=2 * 25 + 1)  # fmt: skip
        m = figures(e, g, np.asarray(dqjax.smooth(e.Q, f, timestamps=e.t)))[2 - k] / raw[2 - k]
        out.append((name, b.smoothed, float(b.scores[i]), float(m)))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=DATA)
    ap.add_argument("--steps", type=int, default=100, help="dqjax tune's steps")
    ap.add_argument("--runs", nargs="*", help="only runs whose name contains one of these")
    ap.add_argument("--no-decimated", action="store_true", help="leave out the decimated rows")
    args = ap.parse_args()
    runs = runs_in(args.data)
    if args.runs:
        runs = [r for r in runs if any(k in r["name"] for k in args.runs)]
    if not runs:
        print(f"skipped: no estimate/ground-truth pairs under {args.data}")
        return 0
    tuned = tune_groups(runs, args.steps, tempfile.mkdtemp(prefix="dqjax-real-"))
    results = {}
    for r in runs:
        e, g = _read(r)
        raw = figures(e, g, e.Q)
        t0 = time.perf_counter()
        S, choice = filters.Auto().choose_and_smooth(e.Q, e.t)
        S = np.asarray(S)
        t_first = time.perf_counter() - t0
        t0 = time.perf_counter()
        np.asarray(filters.Auto().choose_and_smooth(e.Q, e.t)[0])
        t_default = time.perf_counter() - t0
        dqjax.smooth(e.Q, choice.filter, timestamps=e.t)  # compiled once
        t0 = time.perf_counter()
        np.asarray(dqjax.smooth(e.Q, choice.filter, timestamps=e.t))
        t_chosen = time.perf_counter() - t0
        rows = {"default": figures(e, g, S) / raw}
        for f, label in tuned.get(r["name"], []):
            rows[label] = figures(e, g, np.asarray(dqjax.smooth(e.Q, f, timestamps=e.t))) / raw
        best, what = best_of_grid(e, g)
        pm = predicted_and_measured(e, g, raw, choice)
        results[r["name"]] = dict(run=r, rows=rows, best=best, what=what, poses=len(e.Q),
                                  times=(t_default, t_chosen), pm=pm)  # fmt: skip
        _print_run(r, e, raw, rows, best, what, choice, (t_first, t_default, t_chosen))
    _predictions(results)
    tenhz = {} if args.no_decimated else _decimated(runs)
    _floors(results, tenhz)
    return 0


def _read(r: dict):
    """A run's estimate (a VIO's start-up identity dropped) and its ground truth."""
    e, g = io.read_tum(r["est"]), io.read_tum(r["gt"])
    if "_vio_" in f"_{r['estimator']}_":
        e = e.select(np.arange(1, len(e.Q)))
    return e, g


#: The decimated rows' rates (Hz): every ``k``-th pose, ``k`` the run's rate over each rounded.
RATES = (10.0, 6.7, 5.0)


def _frontier(e, g, raw: np.ndarray) -> tuple[float, float, str]:
    """The truth-chosen best fixed translation ``Loess`` (the grid of ``best``): its
    one-frame translation RMSE ratio, and the least such ratio of the candidates that raise
    neither the median nor the mean (1 where none: the block left alone), with that
    candidate in words."""
    step = float(np.median(np.diff(np.asarray(e.t, np.float64))))
    widest = max(start.HALFWIDTHS)
    best, safe, what = 1.0, 1.0, "leave"
    for degree in (1, 2):
        for h in start.HALFWIDTHS:
            window = filters.Seconds.reaching(h * step, 1.0, margin=1, widest=widest)
            f = filters.Loess(window, degree=degree, space="split", blend=(0.0, 1.0))
            d = figures(e, g, np.asarray(dqjax.smooth(e.Q, f, timestamps=e.t))) / raw
            best = min(best, float(d[1]))
            if d[5] <= 1.0 and d[6] <= 1.0 and d[1] < safe:
                safe, what = float(d[1]), f"degree {degree}, {h:g} steps"
    return best, safe, what


def _decimated(runs: list[dict]) -> dict[str, dict]:
    """The decimated rows (module doc): per run faster than 15 Hz and per rate of
    :data:`RATES`, the default's largest ratio (every figure), its one-frame translation
    ratios (RMSE, mean, median), and the truth-chosen bests (:func:`_frontier`)."""
    print("\nDecimated (every k-th pose): the default's largest ratio over every figure, its "
          "one-frame translation RPE ratios, and the truth-chosen best fixed Loess (RMSE; and "
          "the best that raises neither the median nor the mean):")  # fmt: skip
    print("| run | Hz | k | largest | RMSE | mean | median | best | best, no median or mean "
          "raised | captured of it |\n|---|---|---|---|---|---|---|---|---|---|")  # fmt: skip
    out = {}
    for r in runs:
        e0, g = _read(r)
        rate = 1.0 / float(np.median(np.diff(np.asarray(e0.t, np.float64))))
        if rate < 15:
            continue
        for hz in RATES:
            k = int(round(rate / hz))
            e = e0.select(np.arange(0, len(e0.Q), k))
            raw = figures(e, g, e.Q)
            d = figures(e, g, np.asarray(dqjax.smooth(e.Q, timestamps=e.t))) / raw
            best, safe, what = _frontier(e, g, raw)
            row = dict(hz=hz, k=k, rmse=float(d[1]), mean=float(d[6]), median=float(d[5]),
                       worst=float(np.max(d)), best=best, safe=safe)  # fmt: skip
            out[f"{r['name']}@{k}"] = row
            print(f"| {r['name']} | {rate / k:.1f} | {k} | {row['worst']:.3f} | {row['rmse']:.3f} | "
                  f"{row['mean']:.3f} | {row['median']:.3f} | {best:.3f} | {safe:.3f} ({what}) | "
                  f"{_captured(row['rmse'], safe)} |", flush=True)  # fmt: skip
    return out


def _predictions(results: dict) -> None:
    """The table of predicted against measured one-frame RPE ratios (benchmarks/README.md)."""
    print("\nPredicted against measured (one-frame RPE ratio of the candidate the default took, "
          "or of least prediction where it left the block alone; that block alone smoothed):")  # fmt: skip
    print("| run | block | taken | predicted | measured |\n|---|---|---|---|---|")
    for n, v in results.items():
        for block, smoothed, pred, meas in v["pm"]:
            took = "smoothed" if smoothed else "left alone"
            print(f"| {n} | {block} | {took} | {pred:.3f} | {meas:.3f} |")


def _captured(value: float, best: float) -> str:
    return "-" if best >= 1.0 else f"{100 * (1 - value) / (1 - best):.0f} %"


def _print_run(r, e, raw, rows, best, what, choice, times) -> None:
    print(f"\n{r['name']}: {len(e.Q)} poses; raw ATE {raw[0]:.4f}, RPE1 {raw[1] * 1e3:.2f} mm / "
          f"{np.degrees(raw[2]):.4f} deg, RPE1s {raw[3] * 1e3:.1f} mm / {np.degrees(raw[4]):.3f} deg")  # fmt: skip
    print(f"{'':<44} " + " ".join(f"{n:>9}" for n in NAMES))
    for label, v in rows.items():
        print(f"{label[:44]:<44} " + " ".join(f"{x:9.3f}" for x in v))
    print(f"{'best (truth-chosen, per block)':<44} {'':>9} {best[1]:9.3f} {best[0]:9.3f}"
          f"   (translation: {what[1]}; rotation: {what[0]})")  # fmt: skip
    d = rows["default"]
    print(f"captured by the default: translation {_captured(d[1], best[1])}, rotation "
          f"{_captured(d[2], best[0])}; default {times[0]:.2f} s (first call), then "
          f"{times[1]:.3f} s, its Loess {times[2]:.3f} s ({times[1] / times[2]:.0f}x)")  # fmt: skip
    print(f"default chose: {choice}")


def _floors(results: dict, tenhz: dict) -> None:
    print("\nFloors (issues 27, 34 and 48; every ratio, RMSE, median and mean alike):")
    worst = max((float(np.max(v["rows"]["default"])), n) for n, v in results.items())
    print(
        f"- no harm: the default's largest ratio {worst[0]:.3f} ({worst[1]}); floor 1.01: "
        f"{'met' if worst[0] <= 1.01 else 'NOT met'}"
    )
    for label, key, col, floor, b in (
        ("translation, runs at 10 Hz or faster", lambda g: "keyframes" not in g, 1, 0.90, 1),
        ("rotation, real-time runs (not a floor)", lambda g: "realtime" in g, 2, 0.50, 0),
    ):
        fr = []
        for n, v in results.items():
            if key(v["run"]["group"]) and v["best"][b] < 1.0:
                fr.append(((1 - v["rows"]["default"][col]) / (1 - v["best"][b]), n))
        if fr:
            lo = min(fr)
            print(f"- {label}: least captured {100 * lo[0]:.0f} % ({lo[1]}); floor "
                  f"{100 * floor:.0f} %: {'met' if lo[0] >= floor else 'NOT met'}")  # fmt: skip
    for hz in RATES if tenhz else ():
        rows = {n: v for n, v in tenhz.items() if v["hz"] == hz}
        worst = max((max(v["mean"], v["median"], v["worst"]), n) for n, v in rows.items())
        print(f"- {hz:g} Hz: the default's largest ratio (every figure, RMSE, median and mean) "
              f"{worst[0]:.3f} ({worst[1]}); floor 1.01: {'met' if worst[0] <= 1.01 else 'NOT met'}")  # fmt: skip
        fr = [((1 - v["rmse"]) / (1 - v["best"]), n) for n, v in rows.items() if v["best"] < 1]
        if fr and hz == RATES[0]:
            lo = min(fr)
            print(f"- {hz:g} Hz: least of the best's RMSE gain captured {100 * lo[0]:.0f} % "
                  f"({lo[1]}); floor 70 %: {'met' if lo[0] >= 0.70 else 'NOT met'}")  # fmt: skip
    left = [(float(v["rows"]["default"][2]), n) for n, v in results.items() if v["best"][0] >= 1.0]
    if left:
        w = max(left)
        print(f"- rotation where the best is to leave it: at most {w[0]:.3f} ({w[1]}); floor "
              f"1.005: {'met' if w[0] <= 1.005 else 'NOT met'}")  # fmt: skip
    for n, v in results.items():
        x = v["rows"].get("tuned, no truth: runs against each other")
        if x is not None:
            print(f"- tuned without a truth, {n}: RPE1 t {x[1]:.3f}, rot {x[2]:.3f} (the default "
                  f"{v['rows']['default'][1]:.3f}, {v['rows']['default'][2]:.3f}; not a floor)")  # fmt: skip
    for n, v in results.items():
        t = [(k, x) for k, x in v["rows"].items() if k.startswith("tuned on")]
        if "realtime" in v["run"]["group"] and t:
            x = t[0][1]
            cap = [(1 - x[1]) / (1 - v["best"][1]), (1 - x[2]) / (1 - v["best"][0])]
            ok = min(cap) >= 0.9 and float(np.max(x)) <= 1.01
            print(
                f"- tuned, {n}: captured {100 * cap[1]:.0f} % / {100 * cap[0]:.0f} % "
                f"(rotation / translation), largest ratio {float(np.max(x)):.3f}: "
                f"{'met' if ok else 'NOT met'}"
            )
    long = [a / b for a, b in (v["times"] for v in results.values() if v["poses"] >= 3000)]
    short = [a / b for a, b in (v["times"] for v in results.values() if v["poses"] < 3000)]
    if long:
        print(f"- the default against the Loess it chose (second calls), runs of 3,000 poses or "
              f"more: at most {max(long):.1f}x; floor 5x: {'met' if max(long) <= 5 else 'NOT met'}")  # fmt: skip
    if short:
        print(f"  (shorter runs, not a floor: at most {max(short):.1f}x)")
    _speed(results)


def _speed(results: dict) -> None:
    """The default against the Loess it chose on 100,000 poses (the longest run's estimate
    tiled, each copy moved on by the last pose's translation so that it stays one path),
    and the first call of a fresh process on the longest run's file."""
    longest = max(results.values(), key=lambda v: len(io.read_tum(v["run"]["est"]).Q))
    e = io.read_tum(longest["run"]["est"])
    Q, t = np.asarray(e.Q, np.float64), np.asarray(e.t, np.float64)
    reps = -(-100_000 // len(Q))
    shift = dqjax.dualquat.translation(Q[-1]) - dqjax.dualquat.translation(Q[0])
    r, p = Q[:, :4], np.asarray(dqjax.dualquat.translation(Q))
    big = np.concatenate(
        [np.asarray(dqjax.dualquat.from_rt(r, p + k * shift)) for k in range(reps)]
    )
    tb = np.concatenate([t + k * (t[-1] - t[0] + (t[1] - t[0])) for k in range(reps)])
    big, tb = big[:100_000], tb[:100_000]
    times = []
    for what in ("default", "loess"):
        f = filters.Auto() if what == "default" else filters.Auto().choose(big, tb).filter
        np.asarray(dqjax.smooth(big, f, timestamps=tb))  # compiled
        t0 = time.perf_counter()
        np.asarray(dqjax.smooth(big, f, timestamps=tb))
        times.append(time.perf_counter() - t0)
    print(f"- 100,000 poses ({longest['run']['name']} tiled): default {times[0]:.2f} s, its "
          f"Loess {times[1]:.2f} s ({times[0] / times[1]:.1f}x); floor 5x: "
          f"{'met' if times[0] <= 5 * times[1] else 'NOT met'}")  # fmt: skip
    code = ("import time, numpy as np, dqjax; from dqjax import io; "
            f"e = io.read_tum({longest['run']['est']!r}); t0 = time.perf_counter(); "
            "np.asarray(dqjax.smooth(e.Q, timestamps=e.t)); print(time.perf_counter() - t0)")  # fmt: skip
    env = dict(os.environ, JAX_ENABLE_COMPILATION_CACHE="false")
    first = float(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                 check=True, env=env).stdout.split()[-1])  # fmt: skip
    print(f"- first call in a fresh process (no compilation cache), {len(e.Q)} poses: "
          f"{first:.2f} s; floor 3 s: {'met' if first < 3 else 'NOT met'}")  # fmt: skip


if __name__ == "__main__":
    raise SystemExit(main())
