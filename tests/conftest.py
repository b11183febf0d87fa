"""Shared test set-up: float64 is enabled so that both dtypes can be exercised; every math
test takes the ``dtype`` fixture and builds its inputs in that dtype (dqjax preserves it).

Compiled kernels go to JAX's persistent compilation cache (``.jax_cache/`` in the
repository, ignored by git; ``$JAX_COMPILATION_CACHE_DIR`` when set), shared by the two
xdist workers and the notebook kernels they start, so that a computation compiled by one
process is loaded by the others. A result never depends on it: an entry is the compiled
program of the same computation, keyed by its HLO, the compile options and the JAX version.
"""

from __future__ import annotations

import os
import pathlib

import jax
import numpy as np
import pytest

from dqjax.tools import compilation
from tests.compile_counts import (  # noqa: F401 (the plugin's hooks)
    pytest_configure,
    pytest_runtest_setup,
    pytest_sessionfinish,
    pytest_terminal_summary,
    pytest_testnodedown,
)

# Compile time is nearly all of the suite's time (its programs are small and compiled once
# each), so XLA's CPU back end generates fusions with its classic emitter
# (dqjax.tools.compilation.fast_compile: 1.0-2x less compile time, measured; the same
# results). A setting of the flag in your own XLA_FLAGS wins. The xdist workers inherit the
# variable from the controller, which sets it; XLA reads it when its backend starts, at the
# first computation, so it may be set after jax is imported. (LLVM optimisation level 0,
# which compiled faster still, is not used: with jaxlib 0.10.2 it computed a wrong gradient,
# 2.4 % off, of a program that level 3 and the eager path compute right.)
compilation.fast_compile()

os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(pathlib.Path(__file__).resolve().parents[1] / ".jax_cache")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update(
    "jax_persistent_cache_min_compile_time_secs",
    float(os.environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"]),
)
jax.config.update("jax_enable_x64", True)

# Tolerances per dtype (absolute, for quantities of order one).
TOL = {np.float32: 5e-5, np.float64: 1e-10}


@pytest.fixture(params=[np.float32, pytest.param(np.float64, marks=pytest.mark.slow)],
                ids=["f32", "f64"])  # fmt: skip
def dtype(request):
    """Each dtype: float32 (dqjax's default) in the quick tier, float64 too in the full
    suite."""
    return request.param


def tol(dtype, scale: float = 1.0) -> float:
    return TOL[dtype] * scale


# A worker's resident memory above which its compiled programs are dropped after a module.
KEEP_BYTES = 3 * 2**30


def _resident_bytes() -> int:
    """This process's resident memory (Linux ``/proc``; 0 where that is not there)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
    except (OSError, ValueError, IndexError):
        return 0


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs():
    """A worker keeps its compiled programs from module to module (a later module that runs
    the same program neither traces nor loads it again) until it holds more than
    ``KEEP_BYTES``; then they are dropped after the module (a worker that kept every one held
    8 GB by the end of the suite), and a later module that needs one loads it from the
    persistent cache."""
    yield
    if _resident_bytes() > KEEP_BYTES:
        jax.clear_caches()
