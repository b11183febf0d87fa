"""The notebooks run as tests (nbmake, ``--nbmake`` in pyproject's addopts), each in its own
kernel with this folder as the working directory; they are marked slow (deselect with
``-m "not slow"`` while working). The kernels inherit the environment, so they share the
persistent compilation cache of the test suite (tests/conftest.py): ``.jax_cache/``, and its
``XLA_FLAGS`` (XLA's classic CPU fusion emitter, which compiles faster)."""

from __future__ import annotations

import os
import pathlib

import pytest

os.environ.setdefault(
    "JAX_COMPILATION_CACHE_DIR", str(pathlib.Path(__file__).resolve().parents[1] / ".jax_cache")
)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0")


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.suffix == ".ipynb":
            item.add_marker(pytest.mark.slow)
