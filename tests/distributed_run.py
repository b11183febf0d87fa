"""Run twice by tests/test_distributed.py, as processes 0 and 1 of one JAX program
(``jax.distributed`` with a localhost coordinator and CPU collectives, 4 simulated CPU
devices each): one trajectory sharded along time over all 8 devices, smoothed with
``Loess()``, ``PCA(19)`` and the default, against the same poses smoothed on one device of
this process. ``python -m tests.distributed_run PROCESS_ID PORT``; prints one line per case
and exits non-zero on the first failure."""

from __future__ import annotations

import sys

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding
from jax.sharding import PartitionSpec as P

N = 8 * 256  # poses: 256 per device


def main(pid: int, port: int) -> int:
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(f"localhost:{port}", num_processes=2, process_id=pid,
                               initialization_timeout=120)  # fmt: skip
    import dqjax
    from dqjax import filters
    from tests.trajectories import curved

    assert jax.process_count() == 2 and len(jax.devices()) == 8, jax.devices()
    assert len(jax.local_devices()) == 4, jax.local_devices()
    rng = np.random.default_rng(0)  # the same poses in both processes
    Q = curved(rng, N, noise=0.01, speed=0.01).astype(np.float32)
    t = np.cumsum(rng.uniform(0.045, 0.055, N))
    mesh = Mesh(np.array(jax.devices()), ("d",))
    Qg = jax.make_array_from_callback(Q.shape, NamedSharding(mesh, P("d", None)),
                                      lambda i: Q[i])  # fmt: skip
    for name, filt, times in (("Loess()", filters.Loess(), t), ("PCA(19)", filters.PCA(19), None),
                              ("default", None, t)):  # fmt: skip
        out = dqjax.smooth(Qg, filt, timestamps=times)
        with jax.default_device(jax.local_devices()[0]):
            ref = np.asarray(dqjax.smooth(jnp.asarray(Q), filt, timestamps=times))
        err = max(float(np.abs(np.asarray(s.data) - ref[s.index]).max())
                  for s in out.addressable_shards)  # fmt: skip
        print(f"process {pid} {name}: {err:.1e} from one device, sharded {out.sharding.spec} "
              f"over {len(out.sharding.device_set)} devices", flush=True)  # fmt: skip
        if err > 1e-5 or len(out.sharding.device_set) != 8:
            return 1
    choice = filters.Auto().choose(Qg, t)  # the default's choice, from every process's poses
    print(f"process {pid} the default chose: {choice}", flush=True)
    if not choice.translation.smoothed:
        return 2
    jax.distributed.shutdown()
    return 0


if __name__ == "__main__":
    from tests.compile_counts import count_this_process

    count_this_process()
    sys.exit(main(int(sys.argv[1]), int(sys.argv[2])))
