"""Where the real-data tests find ``../shared/data`` (EuRoC, TUM-VI; see its README).

The folder is ``$DQJAX_DATA`` when set, else ``shared/data`` beside the repository. A test
that reads it is marked :data:`needs_data`: without the folder it is skipped with a reason
that says how to get it, except under CI (``CI`` set), where it runs and a missing file
fails it, so that CI can never pass by skipping.
"""

from __future__ import annotations

import os
import pathlib

import pytest

DATA = pathlib.Path(
    os.environ.get("DQJAX_DATA", pathlib.Path(__file__).resolve().parents[2] / "shared" / "data")
)
WHERE = "put the shared data folder at ../shared/data beside the repository or set DQJAX_DATA"

needs_data = pytest.mark.skipif(
    not DATA.is_dir() and not os.environ.get("CI"),
    reason=f"real-data folder {DATA} not found: {WHERE}",
)


def data_file(rel: str) -> pathlib.Path:
    """The real-data file ``rel`` (e.g. ``euroc/MH_01_easy_groundtruth.tum``)."""
    p = DATA / rel
    assert p.exists(), f"real-data file {p} not found: {WHERE}"
    return p
