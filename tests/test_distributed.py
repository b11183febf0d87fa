"""Two processes of one JAX program (``jax.distributed``, a localhost coordinator, CPU
collectives, 4 simulated CPU devices each) smooth one trajectory sharded along time over
all 8 devices as one device would (tests/distributed_run.py): the path to many GPUs on many
hosts."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from tests import compile_counts

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("localhost", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_two_processes_smooth_one_trajectory_as_one_device():
    env = dict(os.environ)
    env["XLA_FLAGS"] = (
        env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=4"
    ).strip()
    env["JAX_PLATFORMS"] = "cpu"
    env["PYTHONPATH"] = str(ROOT) + os.pathsep + env.get("PYTHONPATH", "")
    port = str(_free_port())
    files = [compile_counts.child_env(env)[1] for _ in range(2)]  # each process's counts
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "tests.distributed_run", str(k), port],
            cwd=ROOT,
            env={**env, compile_counts.CHILD: str(files[k])},
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )  # fmt: skip
        for k in range(2)
    ]
    outs = []
    try:
        for p in procs:
            outs.append(p.communicate(timeout=600)[0])
    finally:
        for p in procs:
            p.kill()
        for path in files:  # their programs count for this file
            compile_counts.take_child(path)
    print("\n".join(outs))
    for k, (p, out) in enumerate(zip(procs, outs, strict=True)):
        assert p.returncode == 0, f"process {k}:\n{out[-3000:]}"
        for name in ("Loess()", "PCA(19)", "default"):
            assert f"process {k} {name}:" in out, out
