"""The notebooks run as tests (nbmake, ``--nbmake`` in pyproject's addopts), each in its own
kernel with this folder as the working directory; they are marked slow (deselect with
``-m "not slow"`` while working)."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.suffix == ".ipynb":
            item.add_marker(pytest.mark.slow)
