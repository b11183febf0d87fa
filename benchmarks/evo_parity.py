"""``dqjax eval`` beside ``evo_ape`` / ``evo_rpe`` (the ``bench`` extra) on every pair of an
estimate and its ground truth in the data folder, with the same options: the alignments
(none, se3, sim3, origin), the RPE over one and ten frames (consecutive and all pairs), over a
distance (along the estimate's path and the reference's), the rotation figures, and the
truth used as a dense estimate against the sparser estimate (evo's association).

    python benchmarks/evo_parity.py [--data ../shared/data]

Prints, per pair and case, the largest relative difference of RMSE, mean, median and max and
whether the pair counts agree; exits 1 where a difference exceeds 1e-4 or a count differs.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile

import numpy as np

CASES = {
    "APE": ([], "ate_t", "evo_ape", []),
    "APE se3": (["--align", "se3"], "ate_t", "evo_ape", ["-a"]),
    "APE sim3 rot": (["--align", "sim3"], "ate_r", "evo_ape", ["-as", "-r", "angle_deg"]),
    "APE origin": (["--align", "origin"], "ate_t", "evo_ape", ["--align_origin"]),
    "RPE 1": ([], "rpe_t", "evo_rpe", []),
    "RPE 10": (["--delta", "10"], "rpe_t", "evo_rpe", ["--delta", "10"]),
    "RPE 10 all": (
        ["--delta", "10", "--all-pairs"],
        "rpe_t",
        "evo_rpe",
        ["--delta", "10", "--all_pairs"],
    ),  # fmt: skip
    "RPE 10 rot": (["--delta", "10"], "rpe_r", "evo_rpe", ["--delta", "10", "-r", "angle_deg"]),
    "RPE 1 m": (
        ["--delta-distance", "1"],
        "rpe_t",
        "evo_rpe",
        ["--delta", "1", "--delta_unit", "m"],
    ),  # fmt: skip
    "RPE 1 m ref": (
        ["--delta-distance", "1", "--pairs-from-reference"],
        "rpe_t",
        "evo_rpe",
        ["--delta", "1", "--delta_unit", "m", "--pairs_from_reference"],
    ),  # fmt: skip
}


def evo(tool: str, gt: str, est: str, extra: list[str]) -> tuple[float, ...]:
    res = os.path.join(tempfile.mkdtemp(), "r.zip")
    subprocess.run([shutil.which(tool), "tum", gt, est, *extra, "--save_results", res,
                    "--no_warnings"], check=True, capture_output=True, text=True)  # fmt: skip
    with zipfile.ZipFile(res) as z:
        s = json.loads(z.read("stats.json"))
        n = len(np.load(z.open("error_array.npy")))
    return s["rmse"], s["mean"], s["median"], s["max"], n


def ours(est: str, gt: str, opts: list[str], key: str) -> tuple[float, ...]:
    out = subprocess.run([sys.executable, "-m", "dqjax.cli", "eval", est, gt, "--json", *opts],
                         check=True, capture_output=True, text=True).stdout  # fmt: skip
    s = json.loads(out)[key]
    return s["rmse"], s["mean"], s["median"], s["max"], s["n"]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    here = os.path.dirname(os.path.abspath(__file__))
    default = os.environ.get("DQJAX_DATA", os.path.join(here, "..", "..", "shared", "data"))
    ap.add_argument("--data", default=default)
    args = ap.parse_args()
    if shutil.which("evo_ape") is None:
        print("evo is not installed: pip install -e '.[bench]'")
        return 2
    pairs = []
    for est in sorted(glob.glob(os.path.join(args.data, "**", "*_estimate.tum"), recursive=True)):
        folder, base = os.path.split(est)
        for gt in sorted(glob.glob(os.path.join(folder, "*_groundtruth.tum"))):
            if base.startswith(os.path.basename(gt)[: -len("_groundtruth.tum")] + "_"):
                pairs.append((est, gt))
    worst, bad = 0.0, 0
    print("| pair | case | largest relative difference | pairs (dqjax / evo) |")
    print("|---|---|---|---|")
    for est, gt in pairs:
        name = os.path.basename(est).replace("_estimate.tum", "")
        cases = dict(CASES)
        cases["dense estimate"] = (["--align", "se3"], "ate_t", "evo_ape", ["-a"])
        for case, (opts, key, tool, theirs) in cases.items():
            e, g = (gt, est) if case == "dense estimate" else (est, gt)
            try:
                want = evo(tool, g, e, theirs)
            except subprocess.CalledProcessError as err:  # evo refuses (too short a path)
                print(f"| {name} | {case} | evo: {err.stderr.strip().splitlines()[-1]} | |")
                continue
            got = ours(e, g, opts, key)
            rel = max(abs(a - b) / max(abs(b), 1e-12) for a, b in zip(got[:4], want[:4],
                                                                       strict=True))  # fmt: skip
            worst = max(worst, rel)
            ok = rel <= 1e-4 and got[4] == want[4]
            bad += not ok
            print(
                f"| {name} | {case} | {rel:.1e}{'' if ok else ' **differs**'} | "
                f"{got[4]} / {want[4]} |"
            )
    print(f"\n{len(pairs)} pairs; the largest relative difference {worst:.1e}; {bad} differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
