"""The notebooks run as tests (nbmake, ``--nbmake`` in pyproject's addopts), each in its own
kernel with this folder as the working directory; they are marked slow (deselect with
``-m "not slow"`` while working). The kernels inherit the environment, so they share the
persistent compilation cache of the test suite (tests/conftest.py): ``.jax_cache/``; not its
LLVM optimisation level 0, which is for the suite's small programs (the notebooks run real
workloads, so their kernels compile at XLA's default level)."""

from __future__ import annotations

import os
import pathlib

import pytest

os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(pathlib.Path(__file__).resolve().parents[1] / ".jax_cache")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.3")


O0 = "--xla_backend_optimization_level=0"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_call(item):
    """A notebook's kernel starts without tests/conftest.py's level-0 flag."""
    old = os.environ.get("XLA_FLAGS")
    if item.path.suffix == ".ipynb" and old is not None and O0 in old.split():
        rest = " ".join(f for f in old.split() if f != O0)
        if rest:
            os.environ["XLA_FLAGS"] = rest
        else:
            del os.environ["XLA_FLAGS"]
        try:
            yield
        finally:
            os.environ["XLA_FLAGS"] = old
    else:
        yield


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.suffix == ".ipynb":
            item.add_marker(pytest.mark.slow)
