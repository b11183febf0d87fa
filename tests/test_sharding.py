"""Smoothing sharded arrays where they lie (dqjax.engine.sharded): on 8 simulated CPU devices,
in a process of its own (the device count is fixed when JAX starts), against the
single-device result, outside and inside ``jit`` (the scripts tests/sharded_run.py and
tests/sharded_jit_run.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests import compile_counts

ROOT = Path(__file__).resolve().parents[1]


def _eight_devices(module: str) -> subprocess.CompletedProcess:
    """``python -m MODULE`` with 8 simulated CPU devices."""
    env = dict(os.environ)
    env["XLA_FLAGS"] = (
        env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=8"
    ).strip()
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    env, counts = compile_counts.child_env(env)
    run = subprocess.run(
        [sys.executable, "-m", module],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    compile_counts.take_child(counts)  # its programs count for this file
    print(run.stdout)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    return run


@pytest.mark.slow
def test_sharded_inside_jit_and_grad_gathers_nothing():
    """``jit(smooth)`` and ``jit(grad)`` of a time-sharded input: ``Loess`` with the
    placement known three ways, ``WPCA`` (float32) and ``IRLS`` (float64) by explicit axes
    (the principal-line fits; PCA is WPCA without its prior, and the placement depends on
    neither the class nor the dtype): equal to the single-device ``jit`` (float32 within
    1e-5, float64 1e-10), sharded as the input, the gradient with respect to a filter's
    leaves too, and no ``all-gather`` of the sequence in the HLO (while the control, the
    placement unknown, has one)."""
    run = _eight_devices("tests.sharded_jit_run")
    assert run.stdout.count("all-gathers [] / []") == 5 and "placement unknown" in run.stdout
    assert "Loess float32 filter leaves" in run.stdout


@pytest.mark.slow
def test_sharded_over_batch_time_and_both_equals_one_device():
    run = _eight_devices("tests.sharded_run")
    assert run.stdout.count("timed=") == 14 and "short shards" in run.stdout, run.stdout
    assert run.stdout.count("explicit axes") == 3, run.stdout
    assert run.stdout.count("lengths=") == 6, run.stdout


def test_a_sharding_that_cannot_be_used_is_an_error():
    """``sharding=`` a ``PartitionSpec`` with no mesh set, or something else than a
    sharding: an error that says what to pass."""
    import numpy as np
    from jax.sharding import PartitionSpec

    import dqjax
    from dqjax import filters
    from tests.trajectories import curved

    Q = curved(np.random.default_rng(0), 40).astype(np.float32)
    with pytest.raises(ValueError, match="no mesh is set: pass a NamedSharding"):
        dqjax.smooth(Q, filters.PCA(5), sharding=PartitionSpec(None, "t"))
    with pytest.raises(TypeError, match="must be a NamedSharding or a PartitionSpec"):
        dqjax.smooth(Q, filters.PCA(5), sharding="t")
