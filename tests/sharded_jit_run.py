"""Run by tests/test_sharding.py in a process of its own with 8 simulated CPU devices:
``jax.jit(smooth)`` and ``jax.jit(jax.grad(...))`` of a trajectory sharded along time (and
over a batch and time), for every windowed filter class, against the single-device
``jit`` of the same computation. Three ways of telling the trace where ``Q`` lies: explicit
mesh axes (the sharding in the type), ``sharding=NamedSharding``, ``sharding=PartitionSpec``
under ``jax.set_mesh``. The compiled HLO must hold no ``all-gather`` of as many elements as
the sequence has poses. Prints one line per case; exits non-zero on the first failure."""

from __future__ import annotations

import contextlib
import re
import sys

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import AxisType, NamedSharding
from jax.sharding import PartitionSpec as P

import dqjax
from dqjax import filters
from tests.trajectories import curved

N = 512


def gathers(hlo: str) -> list[int]:
    """The element counts of the results of every ``all-gather`` in an HLO text."""
    out = []
    for shape in re.findall(r"= \(?([a-z0-9]+\[[0-9,]*\])[^=]*? all-gather\(", hlo):
        dims = re.findall(r"\d+", shape.split("[", 1)[1])
        out.append(int(np.prod([int(d) for d in dims])) if dims else 1)
    return out


def main() -> int:
    assert len(jax.devices()) == 8, jax.devices()
    explicit = jax.make_mesh((8,), ("d",), axis_types=(AxisType.Explicit,))
    auto = jax.make_mesh((2, 4), ("b", "n"), axis_types=(AxisType.Auto,) * 2)
    # (filter, timed, dtype, every way of telling the placement, or the explicit axes only)
    f32, f64 = np.float32, np.float64
    # the principal-line fits through WPCA (PCA's path with a prior) and IRLS in float64
    # (its float32 gradient is ill-conditioned on one device too), Loess every way: the
    # placement does not depend on the class or the dtype, the precision on both
    cases = [(filters.WPCA(7), False, f32, False), (filters.IRLS(5), False, f64, False),
             (filters.Loess(9), True, f32, True)]  # fmt: skip
    for filt, timed, dtype, every in cases:
        jax.config.update("jax_enable_x64", dtype == np.float64)
        rng = np.random.default_rng(0)
        Q = np.stack([curved(rng, N, noise=0.01) for _ in range(2)]).astype(dtype)
        times = np.cumsum(rng.uniform(0.8, 1.2, (2, N)), axis=1) if timed else None
        W = jnp.asarray(rng.normal(size=Q.shape).astype(dtype))  # a cotangent
        name = f"{type(filt).__name__} {np.dtype(dtype).name}"

        def jitted(filt=filt, times=times, W=W, **kw):
            def loss(x):
                return jnp.sum(dqjax.smooth(x, filt, timestamps=times, **kw) * W)

            smooth = jax.jit(lambda x: dqjax.smooth(x, filt, timestamps=times, **kw))
            return smooth, jax.jit(jax.grad(loss))

        f1, g1 = jitted()
        ref, gref = np.asarray(f1(jnp.asarray(Q))), np.asarray(g1(jnp.asarray(Q)))
        scale = max(1.0, float(np.abs(gref).max()))
        tol = 1e-5 if dtype == np.float32 else 1e-10
        ways = []
        with jax.set_mesh(explicit):  # the sharding in the type
            ways.append(("explicit axes", jax.device_put(Q, NamedSharding(explicit, P(None, "d"))),
                         {}, explicit))  # fmt: skip
        if every:
            Qa = jax.device_put(Q, NamedSharding(auto, P("b", "n")))
            ways.append(("sharding=NamedSharding", Qa, {"sharding": Qa.sharding}, None))
            ways.append(("sharding=PartitionSpec", Qa, {"sharding": P("b", "n")}, auto))
        for how, Qs, kw, mesh in ways:
            with jax.set_mesh(mesh) if mesh is not None else contextlib.nullcontext():
                f, g = jitted(**kw)
                f, g = f.lower(Qs).compile(), g.lower(Qs).compile()
                sizes, gsizes = gathers(f.as_text()), gathers(g.as_text())
                out, grad = f(Qs), g(Qs)
            err = float(np.abs(np.asarray(out) - ref).max())
            gerr = float(np.abs(np.asarray(grad) - gref).max()) / scale
            big = [s for s in sizes + gsizes if s >= N]
            print(f"{name} {how}: output {err:.1e}, gradient {gerr:.1e} (relative), "
                  f"all-gathers {sizes} / {gsizes}, out {out.sharding.spec}, "
                  f"grad {grad.sharding.spec}")  # fmt: skip
            if big or err > tol or gerr > tol:
                return 1
            if not (out.sharding.is_equivalent_to(Qs.sharding, 3)
                    and grad.sharding.is_equivalent_to(Qs.sharding, 3)):  # fmt: skip
                return 2
        if timed:  # the gradient with respect to the filter's leaves (a psum over devices)

            def by_filter(f, x, times=times, W=W, **kw):
                return jnp.sum(dqjax.smooth(x, f, timestamps=times, **kw) * W)

            want = jax.jit(jax.grad(by_filter))(filt, jnp.asarray(Q))
            with jax.set_mesh(explicit):
                Qe = jax.device_put(Q, NamedSharding(explicit, P(None, "d")))
                got = jax.jit(jax.grad(by_filter))(filt, Qe)
            for a, b in zip(jax.tree.leaves(got), jax.tree.leaves(want), strict=True):
                rel = float(np.abs(np.asarray(a) - np.asarray(b)).max())
                rel /= max(1.0, float(np.abs(np.asarray(b)).max()))
                print(f"{name} filter leaves: {rel:.1e} (relative)")
                if rel > tol:
                    return 4
        if every:  # the control: an auto mesh and no sharding=, the placement unknown
            f, _ = jitted()
            sizes = gathers(f.lower(Qa).compile().as_text())
            print(f"{name} placement unknown: all-gathers {sizes}")
            if not any(s >= N for s in sizes):
                return 3
    return 0


if __name__ == "__main__":
    from tests.compile_counts import count_this_process

    count_this_process()
    sys.exit(main())
