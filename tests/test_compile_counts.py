"""The compile budget (tests/compile_counts.py, tests/compile_budget.txt): a file over its
budget plus 20 %, or without one, is named; the budget file lists real test files."""

from __future__ import annotations

import pathlib

import pytest

from tests import compile_counts as cc

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_a_file_over_its_budget_or_without_one_is_named():
    budget = {"tests/a.py": 100, "tests/b.py": 10}
    rows = {"tests/a.py": [120, 1.0, 0], "tests/b.py": [13, 1.0, 0], "tests/c.py": [1, 0.1, 0],
            "tests/d.py": [0, 0.0, 0]}  # fmt: skip
    over = cc.over_budget(rows, budget)
    assert len(over) == 2, over
    assert over[0].startswith("tests/b.py: 13 programs, over its budget of 10")
    assert over[1].startswith("tests/c.py: 1 programs and no budget")
    assert cc.over_budget({"tests/a.py": [121, 1.0, 0]}, budget)  # 21 % over
    assert not cc.over_budget({"tests/a.py": [120, 1.0, 0]}, budget)  # 20 % is allowed


def test_the_budget_file_reads_and_names_its_bad_lines(tmp_path):
    path = tmp_path / "budget.txt"
    path.write_text("# a comment\n\ntests/x.py 12  # why\n(collection) 3\n")
    assert cc.read_budget(path) == {"tests/x.py": 12, "(collection)": 3}
    path.write_text("tests/x.py twelve\n")
    with pytest.raises(ValueError, match=r"budget.txt:1: expected 'FILE PROGRAMS"):
        cc.read_budget(path)


def test_every_budgeted_file_exists():
    for name in cc.read_budget():
        assert name == "(collection)" or (ROOT / name).is_file(), name


def test_a_subprocess_counts_are_added_to_the_current_file(tmp_path, monkeypatch):
    """``take_child`` adds what a script's ``count_this_process`` wrote, and removes it."""
    monkeypatch.setattr(cc, "_current", ["tests/z.py", "tests/z.py::t"])
    env, path = cc.child_env({})
    assert env[cc.CHILD] == str(path)
    path.write_text("[7, 1.5, 2]")
    before = list(cc._files["tests/z.py"])
    cc.take_child(path)
    assert [a - b for a, b in zip(cc._files["tests/z.py"], before, strict=True)] == [7, 1.5, 2]
    assert not path.exists()
    cc._files.pop("tests/z.py")
    cc._tests.pop("tests/z.py::t")
