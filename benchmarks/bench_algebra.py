"""dualquat.exp / log / mul on 1,000,000 poses (float32, jit, CPU) beside jaxlie's SE3.

Run: ``python benchmarks/bench_algebra.py [--n 1000000]`` (needs the ``bench`` extra).
Prints throughput (poses per second) and dqjax/jaxlie ratios measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import sys

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from _timing import best_time  # noqa: E402

from dqjax import dualquat  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    import jaxlie

    rng = np.random.default_rng(0)
    n = args.n
    xi = rng.normal(size=(n, 6)).astype(np.float32)
    xi[:, :3] *= 0.5
    xi = jnp.asarray(xi)
    Q = jax.jit(dualquat.exp)(xi)
    Q2 = jnp.roll(Q, 1, axis=0)
    # jaxlie tangent is (v, omega), full se(3) coordinates: translation first.
    tw = jnp.concatenate([2 * xi[:, 3:], 2 * xi[:, :3]], axis=-1)
    T = jax.jit(jax.vmap(jaxlie.SE3.exp))(tw)
    T2 = jax.tree_util.tree_map(lambda a: jnp.roll(a, 1, axis=0), T)

    cases = {
        "exp": (jax.jit(dualquat.exp), (xi,), jax.jit(jax.vmap(jaxlie.SE3.exp)), (tw,)),
        "log": (
            jax.jit(dualquat.log),
            (Q,),
            jax.jit(jax.vmap(lambda t: t.log())),
            (T,),
        ),
        "mul": (
            jax.jit(dualquat.mul),
            (Q, Q2),
            jax.jit(jax.vmap(lambda a, b: a @ b)),
            (T, T2),
        ),
    }
    print(f"backend={jax.default_backend()} devices={jax.devices()} n={n} dtype=float32")
    print(f"{'op':<5} {'dqjax poses/s':>15} {'jaxlie poses/s':>15} {'ratio':>7}")
    for name, (f, fa, g, ga) in cases.items():
        t_dq = best_time(f, *fa, repeat=args.repeat)
        t_jl = best_time(g, *ga, repeat=args.repeat)
        print(f"{name:<5} {n / t_dq:15.3e} {n / t_jl:15.3e} {t_jl / t_dq:7.2f}x")


if __name__ == "__main__":
    main()
