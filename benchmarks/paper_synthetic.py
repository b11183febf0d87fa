"""The paper's synthetic experiment (Sec. 5.1, Figs. 4-5) reproduced: its methods (PCA, wPCA and
IRLS, each in the split space H1 x R3 and the dual space DH1, window 19, and the Kalman
baseline with its noise levels) beside ours (loess against time, the placement along the
line, the default data-only choice, and the default's filter tuned on training seeds), over
``--seeds`` trajectories of the protocol.

Prints (and writes to ``OUT/table.md``) a markdown table of the median, mean +- std and RMSE
of the translation error, the rotation angle error and the paper's rotation-axis angle error,
with the figures the paper reports beside its rows; writes ``OUT/fig4_trajectory.png`` (one
trajectory, like the paper's Fig. 4) and ``OUT/fig5_boxplots.png`` (like its Fig. 5).

Run: ``python benchmarks/paper_synthetic.py [--quick] [--out DIR]``
(``pip install -e ".[notebooks]"`` for the figures; ``--quick``: 3 seeds and a short tuning).
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np

import dqjax
from dqjax import filters, metrics, synthetic, tune

#: What the paper reports (Sec. 5.1, Fig. 5), by our row names: (statistic, translation,
#: axis angle in degrees). Its "angle error" is the angle between the rotation axes.
PAPER = {
    "split wPCA": ("mean +- std", "0.010 +- 0.020", "0.37 +- 0.55"),
    "dual IRLS": ("median", "4.3e-3", "0.26"),
}

KINDS = (
    ("translation", "translation error [units]", 1.0),
    ("rotation", "rotation angle error [deg]", 180 / np.pi),
    ("axis", "rotation-axis angle error [deg]", 180 / np.pi),
)


def methods(window: int) -> list[tuple[str, filters.Filter | None]]:
    """The rows: ``(name, filter)``; ``None`` is the default (``filters.Auto`` with the
    timestamps)."""
    rows: list[tuple[str, filters.Filter | None]] = []
    for name, cls in (("PCA", filters.PCA), ("wPCA", filters.WPCA), ("IRLS", filters.IRLS)):
        for space in ("split", "dual"):
            rows.append((f"{space} {name}", cls(window, space=space)))
    rows.append(("Kalman (paper's noise)", filters.Kalman()))
    rows.append(("Kalman + RTS", filters.Kalman(rts=True)))
    rows.append(("dual wPCA, placement 1", filters.WPCA(window, placement=1.0)))
    rows.append(("dual IRLS, placement 1", filters.IRLS(window, placement=1.0)))
    rows.append(("loess (window 19)", filters.Loess(window)))
    rows.append(("default (Auto)", None))
    return rows


def errors(est: np.ndarray, truth: np.ndarray) -> dict[str, np.ndarray]:
    """Per-pose errors: translation distance, rotation angle and axis angle (radians)."""
    ang, dist = (np.asarray(e, np.float64) for e in metrics.pose_errors(est, truth))
    return {"translation": dist, "rotation": ang, "axis": metrics.axis_errors(est, truth)}


def fmt(s: metrics.Summary, kind: str) -> str:
    if kind == "translation":
        return f"{s.median:.2e} | {s.mean:.2e} +- {s.std:.2e} | {s.rmse:.2e}"
    return f"{s.median:.3f} | {s.mean:.3f} +- {s.std:.3f} | {s.rmse:.3f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20, help="evaluation trajectories (seeds 0..)")
    ap.add_argument("--n", type=int, default=500, help="poses per trajectory")
    ap.add_argument("--window", type=int, default=19)
    ap.add_argument("--train", type=int, default=8, help="training trajectories (seeds 1000..)")
    ap.add_argument("--steps", type=int, default=60, help="tuning steps (adam 0.02)")
    ap.add_argument("--quick", action="store_true", help="3 seeds, 2 training seeds, 15 steps")
    here = os.path.dirname(os.path.abspath(__file__))
    ap.add_argument("--out", default=os.path.join(here, "out", "paper_synthetic"))
    args = ap.parse_args()
    if args.quick:
        args.seeds, args.train, args.steps = 3, 2, 15
    os.makedirs(args.out, exist_ok=True)
    t_start = time.perf_counter()
    data = synthetic.paper_batch(range(args.seeds), n=args.n)
    train = synthetic.paper_batch(range(1000, 1000 + args.train), n=args.n)
    print(
        f"paper's synthetic protocol: {args.seeds} evaluation trajectories (seeds 0-"
        f"{args.seeds - 1}) x {args.n} poses, window {args.window}, {jax.default_backend()}, "
        f"{np.asarray(data.noisy).dtype}; tuned on seeds 1000-{999 + args.train}"
    )

    results: dict[str, dict[str, np.ndarray]] = {"input": errors(data.noisy, data.truth)}
    outputs: dict[str, np.ndarray] = {}
    seconds: dict[str, float] = {}
    for name, filt in methods(args.window):
        t0 = time.perf_counter()
        if filt is None:
            out = dqjax.smooth(data.noisy, timestamps=data.t)
        else:
            out = dqjax.smooth(data.noisy, filt, timestamps=data.t)
        outputs[name] = np.asarray(jax.block_until_ready(out))
        seconds[name] = time.perf_counter() - t0
        results[name] = errors(outputs[name], data.truth)

    # Tuned: the default's choice on the first training trajectory, its bandwidths, blend and
    # robust cut-offs learned on the training seeds (pose loss, the truth's frame).
    t0 = time.perf_counter()
    start = filters.Auto().choose(train.noisy[0], train.t[0]).tunable()
    import optax

    res = tune.fit(
        start, train.noisy, train.truth, timestamps=train.t, steps=args.steps,
        optimizer=optax.adam(0.02), loss="abs", progress=False,
    )  # fmt: skip
    name = f"tuned loess ({args.train} seeds, {args.steps} steps)"
    outputs[name] = np.asarray(dqjax.smooth(data.noisy, res.filter, timestamps=data.t))
    seconds[name] = time.perf_counter() - t0
    results[name] = errors(outputs[name], data.truth)

    lines = [
        "| method | translation: median \\| mean +- std \\| RMSE | rotation angle [deg]: median "
        "\\| mean +- std \\| RMSE | axis angle [deg]: median \\| mean +- std \\| RMSE | the paper "
        "(translation / axis angle) | s |",
        "|---|---|---|---|---|---|",
    ]
    for name, errs in results.items():
        cells = [fmt(metrics.summary(errs[k]).scaled(f), k) for k, _, f in KINDS]
        paper = PAPER.get(name)
        ptxt = f"{paper[0]}: {paper[1]} / {paper[2]} deg" if paper else ""
        sec = f"{seconds[name]:.1f}" if name in seconds else ""
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {ptxt} | {sec} |")
    nan = int(np.sum(~np.isfinite(results["input"]["axis"])))
    lines.append("")
    lines.append(
        f"Per-pose statistics over {args.seeds} x {args.n} poses; the axis angle leaves out "
        f"{nan} poses whose true rotation is within 1e-6 rad of the identity. s: wall time of "
        "the call, compilation included (tuned: the whole fit). Tuned filter: "
        f"{res.filter!r}."
    )
    table = "\n".join(lines)
    print(table)
    with open(os.path.join(args.out, "table.md"), "w") as f:
        f.write(table + "\n")

    try:
        from dqjax import plot

        shown = ["split wPCA", "dual IRLS", "default (Auto)"]
        plot.trajectory(
            data.t[0], {k: outputs[k][0] for k in shown}, truth=data.truth[0],
            noisy=data.noisy[0], unit="units", path=os.path.join(args.out, "fig4_trajectory.png"),
            title="The paper's synthetic protocol (seed 0): input, truth and three filters",
        )  # fmt: skip
        scaled = {m: {k: e[k] * f for k, _, f in KINDS} for m, e in results.items()}
        plot.boxplots(
            scaled, kinds=[(k, label) for k, label, _ in KINDS],
            path=os.path.join(args.out, "fig5_boxplots.png"),
            title=f"Per-pose errors, {args.seeds} trajectories x {args.n} poses (log scale)",
        )  # fmt: skip
        print(f"figures: {args.out}/fig4_trajectory.png, fig5_boxplots.png")
    except ImportError as e:
        print(f"no figures: {e}")
    print(f"total {time.perf_counter() - t_start:.0f} s")


if __name__ == "__main__":
    main()
