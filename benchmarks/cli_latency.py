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

The bag rows (issue 28; they need rosbags, the ``ros`` extra) smooth one 10,000-pose
trajectory (the first 10,000 poses of MH_01's ground truth, noise added) three ways, with
the warm cache: from a TUM file to a TUM file, and from the ``/odom`` topic
(``nav_msgs/Odometry``) of an MCAP file beside a ``/tf`` topic of as many messages, to a TUM
file and to a new MCAP file (every message copied, the smoothed topic added). Each is
given as its median over the TUM row's.

The ``topics`` row (issue 56) lists a ROS 1 bag of three ``geometry_msgs/PoseStamped``
topics, 26,566 messages in all (MH_01's ground truth, noise added; about 3.7 MB): a whole
process of at most 1 s, the topics' counts and times read from the bag's index.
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
BAG_N, BAG_FLOOR = 10_000, 1.5  # issue 28: a bag topic's smooth, at most 1.5x its TUM file's
TOPICS_N, TOPICS_FLOOR = 26_566, 1.0  # issue 56: `dqjax topics` on a ROS 1 bag, seconds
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
    made = _bag_files(gt, work)
    if made:
        tum, bag = (str(x) for x in made)
        smooth = [*_dqjax(), "smooth", "--quiet", "--force"]
        rows["10k: TUM -> TUM"] = ([*smooth, tum, str(work / "b.tum")], lambda k: warm)
        rows["10k: bag -> TUM"] = ([*smooth, f"{bag}:/odom", str(work / "c.tum")], lambda k: warm)
        rows["10k: bag -> bag"] = ([*smooth, f"{bag}:/odom", str(work / "d.mcap")], lambda k: warm)
        rows["topics: ROS 1 bag"] = ([*_dqjax(), "topics", str(_ros1_bag(gt, work))],
                                     lambda k: base)  # fmt: skip
    return rows


def _ros1_bag(gt: str, work: pathlib.Path) -> pathlib.Path:
    """A ROS 1 bag of three PoseStamped topics, :data:`TOPICS_N` messages in all."""
    import numpy as np
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    from dqjax import io

    f = io.read_tum(gt)
    r, p = io.common.rt_from_dq(f.Q)
    ts = get_typestore(Stores.ROS1_NOETIC)
    T = ts.types
    path = work / "three.bag"
    rng = np.random.default_rng(1)
    with Writer(path) as w:
        for j, name in enumerate(("/pose", "/vio", "/slam")):
            c = w.add_connection(name, "geometry_msgs/msg/PoseStamped", typestore=ts)
            for k in range(TOPICS_N // 3 + (j < TOPICS_N % 3)):
                ns = int(round(f.t[k] * 1e9))
                x, y, z = p[k] + rng.normal(scale=0.01, size=3)
                msg = T["geometry_msgs/msg/PoseStamped"](
                    header=T["std_msgs/msg/Header"](
                        seq=k,
                        frame_id="map",
                        stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                    ),
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=x, y=y, z=z),
                        orientation=T["geometry_msgs/msg/Quaternion"](
                            w=r[k, 0], x=r[k, 1], y=r[k, 2], z=r[k, 3]
                        ),
                    ),
                )
                w.write(c, ns, ts.serialize_ros1(msg, "geometry_msgs/msg/PoseStamped"))
    return path


def _bag_files(gt: str, work: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path] | None:
    """The 10,000-pose trajectory as a TUM file and as an MCAP file's ``/odom`` (beside
    ``/tf``), or ``None`` without rosbags."""
    try:
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        return None
    import numpy as np

    from dqjax import io

    f = io.read_tum(gt)
    rng = np.random.default_rng(0)
    t, (r, p) = f.t[:BAG_N], io.common.rt_from_dq(f.Q[:BAG_N])
    p = p + rng.normal(scale=0.005, size=p.shape)
    tum = work / "10k.tum"
    io.write_tum(tum, t, io.common.dq_from_rt(r, p))
    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    bag = work / "10k"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        odom = w.add_connection("/odom", "nav_msgs/msg/Odometry", typestore=ts)
        tf = w.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
        for k, tk in enumerate(t):
            ns = int(round(tk * 1e9))
            h = T["std_msgs/msg/Header"](
                stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                frame_id="odom",
            )
            pt = T["geometry_msgs/msg/Point"](x=p[k, 0], y=p[k, 1], z=p[k, 2])
            v = T["geometry_msgs/msg/Vector3"](x=p[k, 0], y=p[k, 1], z=p[k, 2])
            q = T["geometry_msgs/msg/Quaternion"](w=r[k, 0], x=r[k, 1], y=r[k, 2], z=r[k, 3])
            pc = T["geometry_msgs/msg/PoseWithCovariance"](
                pose=T["geometry_msgs/msg/Pose"](position=pt, orientation=q),
                covariance=np.zeros(36),
            )
            zero = T["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0)
            tw = T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=zero, angular=zero),
                covariance=np.zeros(36),
            )
            msg = T["nav_msgs/msg/Odometry"](header=h, child_frame_id="base", pose=pc, twist=tw)
            w.write(odom, ns, ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))
            tr = T["geometry_msgs/msg/TransformStamped"](
                header=h,
                child_frame_id="base",
                transform=T["geometry_msgs/msg/Transform"](translation=v, rotation=q),
            )
            tfm = T["tf2_msgs/msg/TFMessage"](transforms=[tr])
            w.write(tf, ns, ts.serialize_cdr(tfm, "tf2_msgs/msg/TFMessage"))
    return tum, next(bag.glob("*.mcap"))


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
        for name in ("dqjax smooth (warm)", "10k: TUM -> TUM"):  # fill the warm cache
            if name in rows:
                _timed(rows[name][0], rows[name][1](0))  # type: ignore[operator]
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
    print(f"(the 10k rows: {BAG_N:,} poses of MH_01's ground truth, module doc)")
    print(f"{'command':<28} {'median':>8} {'min':>8} {'max':>8} {'/ evo_ape':>10}")
    for name, v in times.items():
        ratio = f"{med[name] / evo:10.2f}" if evo else f"{'-':>10}"
        print(f"{name:<28} {med[name]:8.2f} {min(v):8.2f} {max(v):8.2f} {ratio}")
    jax = med["python -c 'import jax'"]
    extra = med["python -c 'import dqjax'"] - jax
    print(f"\nimport dqjax - import jax: {extra:+.2f} s (floor: at most +{IMPORT_FLOOR} s)")
    every = med["import dqjax, every module"] - jax
    print(f"import dqjax and every module - import jax: {every:+.2f} s")
    if "10k: TUM -> TUM" in med:
        base = med["10k: TUM -> TUM"]
        for name in ("10k: bag -> TUM", "10k: bag -> bag"):
            r = med[name] / base
            print(f"{name}: {r:.2f} x TUM -> TUM (floor {BAG_FLOOR} x): "
                  f"{'met' if r <= BAG_FLOOR else 'NOT met'}")  # fmt: skip
        top, imp = med["topics: ROS 1 bag"], med["python -c 'import jax'"]
        print(f"dqjax topics, a ROS 1 bag of {TOPICS_N:,} messages: {top:.2f} s "
              f"({top / imp:.2f} x import jax; floor {TOPICS_FLOOR} s): "
              f"{'met' if top <= TOPICS_FLOOR else 'NOT met'}")  # fmt: skip
    else:
        print("rosbags not installed (pip install 'dqjax[ros]'): no bag rows")
    if not evo:
        print("evo not installed (pip install 'dqjax[bench]'): no ratios to evo_ape")
        return
    for name, floor in FLOORS.items():
        r = med[name] / evo
        print(f"{name}: {r:.2f} x evo_ape (floor {floor} x): {'met' if r <= floor else 'NOT met'}")


if __name__ == "__main__":
    raise SystemExit(main())
