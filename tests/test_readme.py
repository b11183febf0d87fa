"""Every Python example in README.md runs as written."""

from __future__ import annotations

import os
import pathlib
import re

import pytest

from tests.data import DATA, WHERE

README = pathlib.Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_has_examples():
    assert BLOCKS, "README.md has no ```python examples"


@pytest.mark.slow
@pytest.mark.parametrize("i", range(len(BLOCKS)))
def test_readme_example_runs(i, capsys):
    code = BLOCKS[i]
    if "../shared/data" in code:  # the real-data example: the rule of tests/data.py
        if not DATA.is_dir() and not os.environ.get("CI"):
            pytest.skip(f"real-data folder {DATA} not found: {WHERE}")
        code = code.replace("../shared/data", str(DATA))
    exec(compile(code, f"README.md example {i + 1}", "exec"), {"__name__": "readme"})
    assert capsys.readouterr().out.strip(), "the example prints its result"


def test_readme_is_a_guide_with_its_picture():
    text = README.read_text()
    assert len(text.splitlines()) <= 260, "README.md is a user's guide: history goes to benchmarks/"
    pictures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert pictures, "README.md shows its picture near the top"
    assert text.index(pictures[0]) < len(text) // 5
    for p in pictures:
        assert (README.parent / p).is_file(), f"README.md's picture {p} is missing"
    heads = [h for h in re.findall(r"^## (.+)$", text, flags=re.M)]
    assert heads == [
        "Install and the two commands",
        "Using it",
        "Reproducing the paper",
        "Beside the peers",
        "Where to find the rest",
    ]
