"""The notebooks are kept in git with their outputs (figures and tables, so that they read on
a repository page without running), and each one is run again by nbmake in the same test
command (``notebooks/conftest.py``; nbmake does not write the outputs back)."""

from __future__ import annotations

import json
import pathlib

import pytest

NOTEBOOKS = sorted((pathlib.Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))
EXPECTED = {
    "01_quickstart",
    "02_reproduce_paper",
    "03_learn_hyperparameters",
    "04_batch_and_real_data",
    "05_covariance",
}


def test_the_notebooks_are_there():
    assert {p.stem for p in NOTEBOOKS} == EXPECTED


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebooks_are_stored_with_their_outputs(path):
    nb = json.loads(path.read_text())
    code = [c for c in nb["cells"] if c["cell_type"] == "code"]
    counts = [c.get("execution_count") for c in code]
    assert all(isinstance(k, int) for k in counts), f"{path.name}: a cell was not run"
    assert counts == sorted(counts), f"{path.name}: cells run out of order"
    outputs = [o for c in code for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.get("output_type") == "error"], f"{path.name}: an error"
    images = [o for o in outputs if "image/png" in o.get("data", {})]
    assert images, f"{path.name}: stored without its figures"


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_has_text_and_code(path):
    nb = json.loads(path.read_text())
    kinds = [c["cell_type"] for c in nb["cells"]]
    assert kinds[0] == "markdown" and "code" in kinds, f"{path.name}: a title, then code"
    assert nb["metadata"]["kernelspec"]["name"] == "python3"
