"""Run by tests/test_sharding.py in a process of its own with 8 simulated CPU devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=8``, which must be set before JAX
starts): smoothing arrays sharded over the batch axis, the time axis, or both, against the
single-device result of the same data, in float32 and float64. Prints one line per case and
exits non-zero on the first failure."""

from __future__ import annotations

import sys

import jax
import numpy as np
from jax.sharding import AxisType, Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

import dqjax
from dqjax import filters
from tests.trajectories import curved


def main() -> int:
    assert len(jax.devices()) == 8, jax.devices()
    rng = np.random.default_rng(0)
    Q64 = np.stack([curved(rng, 256, noise=0.01) for _ in range(8)])
    t = np.cumsum(rng.uniform(0.8, 1.2, (8, 256)), axis=1)
    line = Mesh(np.array(jax.devices()), ("d",))
    grid = Mesh(np.array(jax.devices()).reshape(2, 4), ("b", "n"))
    batch, time, both = (line, P("d")), (line, P(None, "d")), (grid, P("b", "n"))
    # (dtype, filter, placements, with timestamps); the default reaches 25 poses (32 a shard)
    cases = [
        (np.float32, filters.PCA(7), (batch, time, both), False),
        (np.float32, filters.IRLS(5), (batch, time), False),
        (np.float32, filters.Loess(9), (batch, time, both), True),
        (np.float32, None, (batch, time), True),
        (np.float64, filters.PCA(7), (time, both), False),
        (np.float64, filters.Loess(9), (batch, time), True),
    ]
    for dtype, filt, places, timed in cases:
        jax.config.update("jax_enable_x64", dtype == np.float64)
        atol = 2e-5 if dtype == np.float32 else 1e-12
        Q = Q64.astype(dtype)
        times = t if timed else None
        ref = np.asarray(dqjax.smooth(Q, filt, timestamps=times))
        for mesh, spec in places:
            Qs = jax.device_put(Q, NamedSharding(mesh, spec))
            # no implicit copy of the sharded poses to the host (the default's bookkeeping
            # fetches its scores and errors explicitly; the explicit fetch below is the test's)
            with jax.transfer_guard_device_to_host("disallow"):
                out = dqjax.smooth(Qs, filt, timestamps=times)
            err = float(np.abs(np.asarray(out) - ref).max())
            name = type(filt).__name__ if filt else "default"
            print(f"{np.dtype(dtype).name} {name} {spec} timed={timed}: {err:.1e}, "
                  f"{out.sharding.spec}")  # fmt: skip
            if out.dtype != dtype or err > atol:
                return 1
            if not out.sharding.is_equivalent_to(Qs.sharding, Q.ndim):
                return 2
    # a mesh with explicit axes (jax.make_mesh's default), set by jax.set_mesh: the default,
    # a windowed filter and the Kalman scan (run with the time axis whole on each device)
    jax.config.update("jax_enable_x64", False)
    Q = Q64.astype(np.float32)
    explicit = jax.make_mesh((2, 4), ("b", "n"), axis_types=(AxisType.Explicit,) * 2)
    for filt in (None, filters.Loess(9), filters.Kalman()):
        ref = np.asarray(dqjax.smooth(Q, filt, timestamps=t))
        with jax.set_mesh(explicit):
            Qs = jax.device_put(Q, NamedSharding(explicit, P("b", "n")))
            out = dqjax.smooth(Qs, filt, timestamps=t)
        err = float(np.abs(np.asarray(out) - ref).max())
        name = type(filt).__name__ if filt else "default"
        print(f"explicit axes {name}: {err:.1e}, {out.sharding.spec}")
        if err > 2e-5 or not out.sharding.is_equivalent_to(Qs.sharding, Q.ndim):
            return 4
    # a padded batch of trajectories of different lengths (lengths=), sharded over the batch
    # and over both axes: as on one device, and the padding (NaN) as it went in
    lens = np.array([256, 200, 131, 250, 90, 256, 177, 60])
    Qp, tp = Q64.astype(np.float32), t.copy()
    for b, n in enumerate(lens):
        Qp[b, n:], tp[b, n:] = np.nan, np.nan
    for filt in (filters.Loess(9), filters.PCA(7), filters.Kalman(rts=True)):
        ref = np.asarray(dqjax.smooth(Qp, filt, timestamps=tp, lengths=lens))
        for mesh, spec in (batch, both):
            Qs = jax.device_put(Qp, NamedSharding(mesh, spec))
            out = np.asarray(dqjax.smooth(Qs, filt, timestamps=tp, lengths=lens))
            err = float(np.nanmax(np.abs(out - ref)))
            print(f"lengths= {type(filt).__name__} {spec}: {err:.1e}")
            if err > 2e-5 or not np.array_equal(np.isnan(out), np.isnan(Qp)):
                return 5
    # a shard along time shorter than the window's reach is an error that says so
    Qs = jax.device_put(Q64[:1, :40], NamedSharding(line, P(None, "d")))
    try:
        dqjax.smooth(Qs, filters.PCA(13))
    except ValueError as e:
        assert "shards along time holds 5 poses" in str(e), e
        print("short shards:", e)
    else:
        return 3
    return 0


if __name__ == "__main__":
    from tests.compile_counts import count_this_process

    count_this_process()
    sys.exit(main())
