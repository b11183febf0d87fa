"""The command line as a user meets it: whole processes, timed from start to exit, beside
evo's ``evo_ape`` on the same files (evo is an optional extra: ``pip install
"dqjax[bench]"``; without it the evo rows are skipped and the ratios are not printed).

    python benchmarks/cli_latency.py [--runs 5] [--data ../shared/data]

The pair is EuRoC MH_01's stereo-VIO estimate against its ground truth (``euroc/`` of the
data folder: ``$DQJAX_DATA``, else ``../shared/data``). Each round runs every command once,
in turn, so that the machine's load falls on all of them alike; the table gives the median,
the fastest and the slowest of ``--runs`` rounds, and each command's median over
``evo_ape``'s. ``smooth (warm)`` runs with a compilation cache that a first run filled;
``smooth (cold)`` with an empty one each time (a first run on a new machine: every kernel
compiled, the compiler flags probed once).
"""

from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = pathlib.Path(__file__).resolve().parent
PAIR = ("euroc/MH_01_easy_vio_stereo_estimate.tum", "euroc/MH_01_easy_groundtruth.tum")
# the floors of issue 26: (command, at most this many times evo_ape's median)
FLOORS = {"dqjax eval": 2.0, "dqjax smooth (warm)": 2.5, "dqjax smooth (cold)": 5.0}
IMPORT_FLOOR = 0.5  # seconds that `import dqjax` may add to `import jax`
# `import dqjax` imports its modules on first use: this row touches every one of them
EVERY = "import dqjax; [getattr(dqjax, name) for name in dqjax.__all__]"


def _dqjax() -> list[str]:
    """The installed console script beside this Python, else ``python -m dqjax.cli``."""
    script = pathlib.Path(sys.executable).with_name("dqjax")
    return [str(script)] if script.exists() else [sys.executable, "-m", "dqjax.cli"]


def _timed(argv: list[str], env: dict[str, str]) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(argv, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(argv)} failed ({r.returncode}):\n{r.stderr[-2000:]}")
    return dt


def commands(est: str, gt: str, work: pathlib.Path) -> dict[str, tuple[list[str], object]]:
    """Each row's command line and a function giving its environment for round ``k``."""
    base = {k: v for k, v in os.environ.items() if not k.startswith(("DQJAX_", "XLA_FLAGS"))}
    warm = {**base, "DQJAX_CACHE_DIR": str(work / "warm" / "jax")}

    def cold(k: int) -> dict[str, str]:
        return {**base, "DQJAX_CACHE_DIR": str(work / f"cold{k}" / "jax")}

    out = str(work / "out.tum")
    rows: dict[str, tuple[list[str], object]] = {
        "python -c 'import jax'": ([sys.executable, "-c", "import jax"], lambda k: base),
        "python -c 'import dqjax'": ([sys.executable, "-c", "import dqjax"], lambda k: base),
        "import dqjax, every module": ([sys.executable, "-c", EVERY], lambda k: base),
        "dqjax eval": ([*_dqjax(), "eval", est, gt], lambda k: base),
        "dqjax smooth (warm)": (
            [*_dqjax(), "smooth", "--quiet", "--force", est, out],
            lambda k: warm,
        ),
        "dqjax smooth (cold)": ([*_dqjax(), "smooth", "--quiet", "--force", est, out], cold),
    }
    evo = shutil.which("evo_ape")
    if evo:
        rows = {"evo_ape tum EST GT -a": ([evo, "tum", est, gt, "-a"], lambda k: base), **rows}
    return rows


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=5, help="rounds (each command once a round)")
    p.add_argument(
        "--data", default=os.environ.get("DQJAX_DATA", str(HERE.parent.parent / "shared" / "data"))
    )
    args = p.parse_args()
    est, gt = (pathlib.Path(args.data) / f for f in PAIR)
    if not est.exists() or not gt.exists():
        print(f"skipped: {est} or {gt} not found (set DQJAX_DATA or pass --data)")
        return 0
    with tempfile.TemporaryDirectory(prefix="dqjax-cli-latency-") as d:
        work = pathlib.Path(d)
        rows = commands(str(est), str(gt), work)
        warm_argv, warm_env = rows["dqjax smooth (warm)"]
        _timed(warm_argv, warm_env(0))  # fills the warm cache
        times: dict[str, list[float]] = {name: [] for name in rows}
        for k in range(args.runs):
            for name, (argv, env) in rows.items():
                times[name].append(_timed(argv, env(k)))
    _report(times, args.runs)
    return 0


def _report(times: dict[str, list[float]], runs: int) -> None:
    med = {name: statistics.median(v) for name, v in times.items()}
    evo = med.get("evo_ape tum EST GT -a")
    print(f"MH_01 stereo VIO (3,682 poses) against its ground truth; {runs} rounds, seconds")
    print(f"{'command':<28} {'median':>8} {'min':>8} {'max':>8} {'/ evo_ape':>10}")
    for name, v in times.items():
        ratio = f"{med[name] / evo:10.2f}" if evo else f"{'-':>10}"
        print(f"{name:<28} {med[name]:8.2f} {min(v):8.2f} {max(v):8.2f} {ratio}")
    jax = med["python -c 'import jax'"]
    extra = med["python -c 'import dqjax'"] - jax
    print(f"\nimport dqjax - import jax: {extra:+.2f} s (floor: at most +{IMPORT_FLOOR} s)")
    every = med["import dqjax, every module"] - jax
    print(f"import dqjax and every module - import jax: {every:+.2f} s")
    if not evo:
        print("evo not installed (pip install 'dqjax[bench]'): no ratios to evo_ape")
        return
    for name, floor in FLOORS.items():
        r = med[name] / evo
        print(f"{name}: {r:.2f} x evo_ape (floor {floor} x): {'met' if r <= floor else 'NOT met'}")


if __name__ == "__main__":
    raise SystemExit(main())
