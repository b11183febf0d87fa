"""Speed and scale: poses/s against the sequence length, the window, IRLS's iterations, the
batch size and the device count, eager and inside ``jax.jit``, and the gradient; the peak
memory of a long sequence; a roofline estimate from XLA's cost analysis of the block
kernel beside the machine's measured matmul and copy rates. Every figure is measured in
this run; ratios are against baselines of the same run (eager against ``jit``, achieved
against the roofline).

Run: ``python benchmarks/bench_scale.py [--quick] [--sections n,window,iters,batch,grad,
devices,scale,roofline,memory] [--memory-n 10000000] [--out FILE.json]``. ``scale``: weak
and strong scaling over 1-8 simulated devices with the per-device memory, and two processes
of four devices (``jax.distributed``). ``--quick`` (a few
minutes) stops N at 1e5 and the memory run at 1e6 poses. Simulated devices
(``--xla_force_host_platform_device_count``) and the memory runs each run in a process of
their own. Float32, window 19 unless a section varies it.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))

import dqjax  # noqa: E402
from dqjax import filters  # noqa: E402

WINDOW = 19


def poses(n: int, b: int = 1, seed: int = 0) -> jax.Array:
    """``(b, n, 8)`` (or ``(n, 8)`` for ``b == 1``) float32 poses: a smooth motion (turning
    about a slowly moving axis, along a bounded curve, so that float32 keeps its digits on
    long sequences) with uniform noise of 0.01 rad and 0.005 units, made a million poses at a time (so that a long sequence costs its own memory
    only)."""
    from dqjax.tools.synthetic import axis_angle_to_dq

    rng = np.random.default_rng(seed)
    out = np.empty((b * n, 8), np.float32)
    for a in range(0, b * n, 1 << 20):
        s = np.arange(a, min(a + (1 << 20), b * n), dtype=np.float64) % n / 200.0
        axis = np.stack([np.cos(0.3 * s), np.sin(0.3 * s), np.full_like(s, 2.0)], 1)
        axis += rng.uniform(-0.01, 0.01, axis.shape)
        angle = 1.5 * np.sin(0.5 * s) + rng.uniform(-0.01, 0.01, s.shape)
        trans = np.stack([np.cos(s), np.sin(s), 0.5 * np.sin(0.1 * s)], 1)
        trans += rng.uniform(-5e-3, 5e-3, (len(s), 3))
        out[a : a + len(s)] = axis_angle_to_dq(axis, angle, trans)
    Q = jnp.asarray(out.reshape(b, n, 8))
    return Q[0] if b == 1 else Q


def best(fn, *args, reps: int = 3) -> tuple[float, float]:
    """(first call, best of ``reps`` later calls) of ``fn(*args)``, seconds."""
    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*args))
        times.append(time.perf_counter() - t0)
    return first, min(times)


def make(name: str, window: int = WINDOW, **kw) -> filters.Filter:
    return {
        "pca": filters.PCA,
        "wpca": filters.WPCA,
        "irls": filters.IRLS,
        "loess": filters.Loess,
    }[name](window, **kw)


def rate(n: int, f: filters.Filter, Q: jax.Array, reps: int) -> dict:
    """Eager and ``jit`` poses/s of ``smooth(Q, f)``, ``n`` poses in all: ``jit`` closes over
    the filter (its settings are constants, as in ``jax.jit(lambda q: smooth(q, f))``);
    "filter traced" passes it as an argument, so that its leaves are traced and the
    shortcuts that known values allow (a default metric, no placement) are not taken."""
    eager = best(dqjax.smooth, Q, f, reps=reps)
    traced = best(jax.jit(lambda q: dqjax.smooth(q, f)), Q, reps=reps)
    leaves = best(jax.jit(dqjax.smooth), Q, f, reps=reps)
    return {
        "eager": n / eager[1],
        "jit": n / traced[1],
        "jit/eager": eager[1] / traced[1],
        "jit, filter traced": n / leaves[1],
        "first eager s": eager[0],
        "first jit s": traced[0],
    }


def show(title: str, rows: list[tuple[str, dict]]) -> None:
    print(f"\n## {title}", flush=True)
    for name, r in rows:
        cells = ", ".join(
            str(v) if isinstance(v, str) else f"{k} {v:,.0f}" if v > 100 else f"{k} {v:.2f}"
            for k, v in r.items()
            if v is not None
        )
        print(f"  {name}: {cells}", flush=True)


def section_n(quick: bool) -> list:
    sizes = [1_000, 10_000, 100_000] + ([] if quick else [1_000_000, 10_000_000])
    rows = []
    for n in sizes:
        Q = poses(n)
        for name in ("pca", "irls", "loess"):
            reps = 3 if n <= 100_000 else 1
            if n >= 10_000_000:  # eager only: jit's one program would hold every block
                e = best(dqjax.smooth, Q, make(name), reps=1)
                rows.append((f"N={n:.0e} {name}", {"eager": n / e[1], "first eager s": e[0]}))
                continue
            rows.append((f"N={n:.0e} {name}", rate(n, make(name), Q, reps)))
    show("poses/s against N (window 19)", rows)
    return rows


def section_window(quick: bool) -> list:
    n = 50_000 if quick else 200_000
    Q = poses(n)
    rows = []
    for w in (5, 11, 19, 31, 61):
        for name in ("pca", "loess"):
            rows.append((f"window {w} {name}", rate(n, make(name, w), Q, 2)))
    show(f"poses/s against the window ({n:,} poses)", rows)
    return rows


def section_iters(quick: bool) -> list:
    n = 50_000 if quick else 200_000
    Q = poses(n)
    rows = []
    for it in (0, 2, 5, 10):
        rows.append((f"IRLS iters {it}", rate(n, make("irls", iters=it), Q, 2)))
    show(f"dual IRLS against its iterations ({n:,} poses)", rows)
    return rows


def section_batch(quick: bool) -> list:
    total = 64_000 if quick else 256_000
    rows = []
    for b in (1, 8, 64):
        Q = poses(total // b, b)
        rows.append((f"{b} x {total // b:,}", rate(total, make("loess"), Q, 2)))
    show(f"loess against the batch size ({total:,} poses in all)", rows)
    return rows


def section_grad(quick: bool) -> list:
    from dqjax import dualquat
    from dqjax.engine import compiled

    rows = []
    for b, n in ((8, 2000), (1, 50_000 if quick else 200_000)):
        truth = poses(n, b, seed=1)
        Q = poses(n, b, seed=1)
        f = filters.Loess(3, degree=2, space="split", bandwidth=(6.0, 6.0), max_window=41)

        def loss(f, q=Q, g=truth):
            ang, dist = dualquat.distance(dqjax.smooth(q, f), g)
            return jnp.mean(ang**2) + jnp.mean(dist**2)

        # compiled as tune.fit compiles its step: with the filter's XLA options
        opts = compiled.supported(f.compiler_options)
        vg = jax.jit(jax.value_and_grad(loss), compiler_options=opts)
        value = jax.jit(loss, compiler_options=opts)
        first, step = best(vg, f)
        _, fwd = best(value, f)
        rows.append(
            (
                f"loess bandwidths, {b} x {n:,}, window 41",
                {
                    "step s": step,
                    "first step s": first,
                    "poses/s": b * n / step,
                    "step/forward": step / fwd,
                },
            )
        )
    show("value and gradient (the tuning step)", rows)
    return rows


def _child(args: list[str], env: dict | None = None) -> dict:
    """Run this script's ``--child`` mode in a new process; its last line is JSON."""
    run = subprocess.run(
        [sys.executable, os.path.abspath(__file__), "--child", *args],
        env={**os.environ, **(env or {})}, capture_output=True, text=True, check=False,
    )  # fmt: skip
    if run.returncode:
        return {"error": (run.stdout + run.stderr)[-800:]}
    return json.loads(run.stdout.strip().splitlines()[-1])


def section_devices(quick: bool) -> list:
    rows = []
    n = 8 * (12_800 if quick else 51_200)  # a whole number of poses per device along time
    for d in (1, 2, 4, 8):
        flag = f"--xla_force_host_platform_device_count={d}"
        r = _child(["devices", str(n)], {"XLA_FLAGS": flag})
        rows.append((f"{d} simulated devices", r))
    show(f"PCA, 8 x {n // 8:,} poses, sharded over the batch / over time", rows)
    return rows


def child_devices(n: int) -> dict:
    from jax.sharding import Mesh, NamedSharding
    from jax.sharding import PartitionSpec as P

    d = len(jax.devices())
    Q = poses(n // 8, 8)
    mesh = Mesh(np.array(jax.devices()), ("d",))
    f = make("pca")
    out = {}
    for name, spec in (("batch", P("d")), ("time", P(None, "d"))):
        Qs = jax.device_put(Q, NamedSharding(mesh, spec)) if d > 1 else Q
        first, t = best(dqjax.smooth, Qs, f, reps=2)
        out[f"{name} poses/s"] = n / t
    return out


def section_scale(quick: bool) -> list:
    """Issue 29: weak scaling (poses per device fixed) and strong scaling (one sequence) of
    ``Loess()`` on a trajectory sharded along time over 1-8 simulated devices, each with
    XLA's per-device memory of the compiled ``jit(smooth)`` program; and two processes of
    four devices each (``jax.distributed``) against one process of eight."""
    per = 100_000 if quick else 1_000_000
    strong = 8 * per
    rows = []
    for d in (1, 2, 4, 8):
        flag = f"--xla_force_host_platform_device_count={d}"
        rows.append(
            (
                f"weak, {d} devices x {per:,} poses",
                _child(["scale", str(d * per)], {"XLA_FLAGS": flag}),
            )
        )
    for d in (1, 2, 4, 8):
        flag = f"--xla_force_host_platform_device_count={d}"
        rows.append((f"strong, {strong:,} poses over {d} devices",
                     _child(["scale", str(strong)], {"XLA_FLAGS": flag})))  # fmt: skip
    one = next(r for name, r in rows if name.startswith("strong") and "over 1 " in name)
    eight = next(r for name, r in rows if name.startswith("strong") and "over 8 " in name)
    if "error" not in one and "error" not in eight:
        r = eight["per-device MB"] / one["per-device MB"]
        print(f"  per-device memory, 8 devices / 1 device: {r:.3f} (floor: at most 0.25)")
    rows.append((f"2 processes x 4 devices, {strong:,} poses", _two_processes(strong)))
    show("Loess() sharded along time: weak and strong scaling (simulated CPU devices)", rows)
    return rows


def child_scale(n: int) -> dict:
    """``Loess()`` of ``n`` poses sharded along time over every device: poses/s of the
    concrete call (best of two), XLA's per-device memory (arguments, output and temporaries)
    of ``jit(smooth)``, and the process's peak RSS."""
    from jax.sharding import Mesh, NamedSharding
    from jax.sharding import PartitionSpec as P

    d = len(jax.devices())
    Q = poses(n)
    sh = NamedSharding(Mesh(np.array(jax.devices()), ("d",)), P("d", None))
    Qs = jax.device_put(Q, sh)
    f = filters.Loess()
    _, secs = best(dqjax.smooth, Qs, f, reps=1)
    m = jax.jit(lambda x: dqjax.smooth(x, f, sharding=sh)).lower(Qs).compile().memory_analysis()
    mb = (m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes
          - m.alias_size_in_bytes) / 2**20  # fmt: skip
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    return {"devices": d, "poses/s": n / secs, "per-device MB": mb, "peak RSS GB": peak}


def _two_processes(n: int) -> dict:
    """Two processes of four simulated devices each (``jax.distributed``, a localhost
    coordinator, CPU collectives), one trajectory of ``n`` poses sharded along time over
    all eight: process 0's poses/s and its largest difference from one device."""
    import socket

    with socket.socket() as sock:
        sock.bind(("localhost", 0))
        port = str(sock.getsockname()[1])
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=4",
           "JAX_PLATFORMS": "cpu"}  # fmt: skip
    argv = [sys.executable, os.path.abspath(__file__), "--child", "distributed", str(n), port]
    procs = [subprocess.Popen([*argv, str(k)], env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.DEVNULL, text=True) for k in range(2)]  # fmt: skip
    outs = [p.communicate(timeout=1800)[0] for p in procs]
    if any(p.returncode for p in procs):
        return {"error": outs[0][-800:]}
    return json.loads(outs[0].strip().splitlines()[-1])


def child_distributed(n: int, port: int, pid: int) -> dict:
    """One of :func:`_two_processes`' processes."""
    from jax.sharding import Mesh, NamedSharding
    from jax.sharding import PartitionSpec as P

    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(f"localhost:{port}", num_processes=2, process_id=pid)
    Q = np.asarray(poses(n))
    sh = NamedSharding(Mesh(np.array(jax.devices()), ("d",)), P("d", None))
    Qg = jax.make_array_from_callback(Q.shape, sh, lambda i: Q[i])
    f = filters.Loess()
    _, secs = best(dqjax.smooth, Qg, f, reps=1)
    out = dqjax.smooth(Qg, f)
    k = slice(0, min(n, 20_000))  # one device's result on the first poses, away from the end
    with jax.default_device(jax.local_devices()[0]):
        ref = np.asarray(dqjax.smooth(jnp.asarray(Q[: k.stop + 100]), f))[k]
    first = out.addressable_shards[0]
    lo = first.index[0].start or 0
    got = np.asarray(first.data)[: k.stop - lo] if lo == 0 else None
    diff = float(np.abs(got - ref).max()) if got is not None else float("nan")
    jax.distributed.shutdown()
    return {"devices": len(jax.devices()), "processes": 2, "poses/s": n / secs,
            "max diff to one device": diff}  # fmt: skip


def section_memory(quick: bool, n: int | None) -> list:
    n = n or (1_000_000 if quick else 10_000_000)
    rows = [(f"{n:,} poses, {m}", _child(["memory", str(n), m])) for m in ("loess", "default")]
    show("peak resident memory of one long sequence (a process each)", rows)
    return rows


def child_memory(n: int, method: str) -> dict:
    """Smooth ``n`` poses; the peak RSS, and the result against the same filter run on a
    slice of 8,000 poses around the middle, away from the slice's ends: the chunked result
    against an unchunked one. (The default's slice is smoothed by its chosen Loess, whose
    kernel takes time over each candidate's bandwidth where the choice scaled the times
    instead: the same fit, rounded differently, and a robust fit's discrete steps, a
    degree's fallback or a median's order, can turn on such rounding in a rare window.)"""
    Q = poses(n)
    t = None  # the sample index as time (float32 offsets of 200 Hz seconds would round)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    t0 = time.perf_counter()
    if method == "default":
        out, choice = filters.Auto().choose_and_smooth(Q, t)
        f = choice.filter
    else:
        f = make(method)
        out = dqjax.smooth(Q, f, timestamps=t)
    out = np.asarray(out)
    secs = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    extra = {}
    if method == "default":  # the Loess it chose, alone, on the same poses (issue 29: <= 5x)
        t1 = time.perf_counter()
        np.asarray(dqjax.smooth(Q, f, timestamps=t))
        extra = {"its Loess seconds": time.perf_counter() - t1, "choice": str(choice)}
        extra["ratio to its Loess"] = secs / extra["its Loess seconds"]
    mid, k, edge = n // 2, 4000, 200
    part = np.asarray(dqjax.smooth(Q[mid - k : mid + k], f))
    diff = np.abs(part[edge:-edge] - out[mid - k + edge : mid + k - edge]).max(-1)
    return {
        "peak RSS GB": peak,
        "input GB": n * 32 / 2**30,
        "RSS before GB": base,
        "seconds": secs,
        "poses/s": n / secs,
        "max diff to a slice": float(diff.max()),
        "share > 1e-5": float(np.mean(diff > 1e-5)),
        **extra,
    }


MOVES = {
    "broadcast_in_dim", "reshape", "slice", "gather", "concatenate", "transpose", "squeeze",
    "expand_dims", "dynamic_slice", "dynamic_update_slice", "pad", "convert_element_type",
    "iota", "copy", "copy_p", "bitcast_convert_type", "scatter-add", "scatter_add", "rev",
    "stop_gradient", "optimization_barrier", "select_n", "split",
}  # fmt: skip


def count_flops(jaxpr) -> float:
    """Arithmetic operations of a jaxpr, loops counted by their trip counts (XLA's cost
    analysis counts a loop body once): one per output element of an elementwise op (a
    transcendental is one), the inputs of a reduction, ``2 M N K`` for a matrix product;
    moving data (slices, gathers, broadcasts, selects) counts none."""
    from jax.extend import core as jcore

    def inner(v):
        if isinstance(v, jcore.ClosedJaxpr):
            return v.jaxpr
        return v if isinstance(v, jcore.Jaxpr) else None

    total = 0.0
    for eqn in jaxpr.eqns:
        name = eqn.primitive.name
        subs = [inner(v) for v in eqn.params.values()]
        subs = [j for j in subs if j is not None]
        if name == "cond":
            total += max(count_flops(inner(b)) for b in eqn.params["branches"])
        elif name == "scan":
            total += eqn.params["length"] * count_flops(inner(eqn.params["jaxpr"]))
        elif name == "while":
            raise ValueError("a while loop of unknown trip count")
        elif subs:
            total += count_flops(subs[0])
        elif name in MOVES:
            continue
        elif name == "dot_general":
            (lc, _), _ = eqn.params["dimension_numbers"]
            k = np.prod([eqn.invars[0].aval.shape[i] for i in lc])
            total += 2 * np.prod(eqn.outvars[0].aval.shape) * k
        elif name.startswith(("reduce_", "argmax", "argmin", "cum")):
            total += np.prod(eqn.invars[0].aval.shape)
        else:
            total += sum(np.prod(v.aval.shape) for v in eqn.outvars)
    return float(total)


def section_roofline() -> list:
    """Operations per pose of the smoothing (:func:`count_flops` of its jaxpr under ``jit``,
    one block of 8,192 poses) and the bytes each pose must move at least (its 8 float32
    coordinates in and out, 64 bytes), beside this machine's float32 matmul rate and copy
    bandwidth measured now: the roofline is ``min(peak / flops per pose, bandwidth / bytes
    per pose)``; the achieved rate is the eager block loop's on 100,000 poses."""
    a = jnp.ones((2048, 2048), jnp.float32)
    mm = jax.jit(lambda x: x @ x)
    _, t = best(mm, a, reps=5)
    peak = 2 * 2048**3 / t
    big = jnp.ones((64 * 2**20,), jnp.float32)
    cp = jax.jit(lambda x: x * 1.0001)
    _, t = best(cp, big, reps=5)
    bw = 2 * big.nbytes / t
    rows = [("machine", {"matmul GFLOP/s": peak / 1e9, "copy GB/s": bw / 1e9})]
    n, blk = 100_000, 8192
    Q = poses(n)
    for name in ("pca", "irls", "loess"):
        f = make(name)
        jaxpr = jax.make_jaxpr(lambda q, f=f: dqjax.smooth(q, f))(Q[:blk]).jaxpr
        flops = count_flops(jaxpr) / blk
        byts = 64.0
        attain = min(peak / flops, bw / byts)
        _, t = best(dqjax.smooth, Q, f, reps=2)
        rows.append(
            (
                name,
                {
                    "flops/pose": flops,
                    "bytes/pose": byts,
                    "flops/byte": flops / byts,
                    "roofline poses/s": attain,
                    "achieved poses/s": n / t,
                    "achieved/roofline": (n / t) / attain,
                    "achieved GFLOP/s": flops * n / t / 1e9,
                },
            )
        )
    show("roofline (operations counted in the jaxpr; machine rates measured now)", rows)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sections", default="n,window,iters,batch,grad,devices,scale,roofline,memory")
    ap.add_argument("--memory-n", type=int, default=None)
    ap.add_argument("--out", default=None)
    ap.add_argument("--child", nargs="+", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        kind, *rest = args.child
        if kind == "devices":
            r = child_devices(int(rest[0]))
        elif kind == "scale":
            r = child_scale(int(rest[0]))
        elif kind == "distributed":
            r = child_distributed(int(rest[0]), int(rest[1]), int(rest[2]))
        else:
            r = child_memory(int(rest[0]), rest[1])
        print(json.dumps(r))
        return
    print(f"jax {jax.__version__}, {jax.devices()[0].device_kind}, {os.cpu_count()} CPUs")
    results = {}
    for s in args.sections.split(","):
        if s == "roofline":
            results[s] = section_roofline()
        elif s == "memory":
            results[s] = section_memory(args.quick, args.memory_n)
        else:
            results[s] = globals()[f"section_{s}"](args.quick)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(results, fh, indent=1)


if __name__ == "__main__":
    main()
