"""A pytest plugin (loaded by ``tests/conftest.py``) that counts the XLA programs each test
file compiles, checks them against a budget, and prints the table at the end of every run.

What is counted: every program XLA built or loaded from the persistent cache (JAX's
``/jax/core/compile/backend_compile_duration`` event fires for both), so a count does not
depend on the state of ``.jax_cache/`` nor on the machine's load, only on what the tests run:
it is an upper bound when the file runs alone, and lower when an earlier file in the same
worker already compiled some of its programs. The seconds are those of the compilations (or
loads), summed over the xdist workers. Programs compiled by the test scripts that run in a
subprocess of their own (``tests/sharded_run.py``, ``tests/sharded_jit_run.py``,
``tests/distributed_run.py``: :func:`count_this_process`) are added to the file that started
them; notebook kernels and command-line subprocesses are not counted.

The budget (``tests/compile_budget.txt``: a file, its programs, and the reason for the
figure) fails the run when a file compiles more than its budget plus 20 %, naming the file,
its count and its budget; a test file with no budget fails too. ``DQJAX_COMPILE_COUNTS=0``
turns the plugin off; ``DQJAX_COMPILE_REPORT=PATH`` also writes every test's counts, and the
programs by function name, to PATH (JSON): where to look when a budget is exceeded.
"""

from __future__ import annotations

import atexit
import collections
import json
import os
import pathlib
import tempfile
import traceback
from typing import Any

import pytest

COMPILE = "/jax/core/compile/backend_compile_duration"
LOADED = "/jax/compilation_cache/cache_hits"
SLACK = 1.2  # a file may compile 20 % more than its budget
BUDGET = pathlib.Path(__file__).with_name("compile_budget.txt")
CHILD = "DQJAX_COMPILE_COUNTS_CHILD"  # where a subprocess writes its counts

_current = ["(collection)", "(collection)"]  # the test file and the test
_files: dict[str, list[float]] = collections.defaultdict(lambda: [0, 0.0, 0.0])
_tests: dict[str, list[float]] = collections.defaultdict(lambda: [0, 0.0, 0.0])
_merged: dict[str, list[float]] = collections.defaultdict(lambda: [0, 0.0, 0.0])
_merged_tests: dict[str, list[float]] = collections.defaultdict(lambda: [0, 0.0, 0.0])
_names: collections.Counter = collections.Counter()  # programs by function name
_over: list[str] = []
_budget: dict[str, int] = {}
REPORT = os.environ.get("DQJAX_COMPILE_REPORT")  # also where each program came from


def _add(row: list[float], programs: float, seconds: float, loaded: float) -> None:
    row[0] += programs
    row[1] += seconds
    row[2] += loaded


def _timed(event: str, seconds: float, fun_name: str = "?", **_: Any) -> None:
    if event == COMPILE:
        _add(_files[_current[0]], 1, seconds, 0)
        _add(_tests[_current[1]], 1, seconds, 0)
        _names[str(fun_name)] += 1
        if REPORT:
            _names[f"{fun_name} at {_caller()}"] += 1


def _caller() -> str:
    """The innermost frame of dqjax (outside its geometry, which the rest calls) or of the
    tests that led to a compilation."""
    for f in reversed(traceback.extract_stack()):
        name = f.filename
        if "compile_counts" in name or "/geometry/" in name:
            continue
        if "/dqjax/" in name or "/tests/" in name:
            return f"{name.rsplit('/', 2)[-2]}/{name.rsplit('/', 1)[-1]}:{f.lineno}"
    return "?"


def _event(event: str, **_: Any) -> None:
    if event == LOADED:
        _add(_files[_current[0]], 0, 0.0, 1)
        _add(_tests[_current[1]], 0, 0.0, 1)


def _listen() -> None:
    from jax import monitoring

    monitoring.register_event_duration_secs_listener(_timed)
    monitoring.register_event_listener(_event)


def _enabled() -> bool:
    return os.environ.get("DQJAX_COMPILE_COUNTS", "1") != "0"


# --- subprocesses -------------------------------------------------------------------------


def child_env(env: dict[str, str]) -> tuple[dict[str, str], pathlib.Path]:
    """``env`` for a test script run in a subprocess, with the path where the script's
    :func:`count_this_process` writes its counts; hand the path to :func:`take_child`."""
    fd, name = tempfile.mkstemp(prefix="dqjax-counts-", suffix=".json")
    os.close(fd)
    return {**env, CHILD: name}, pathlib.Path(name)


def count_this_process() -> None:
    """Called first by a test script that runs in its own process: counts its programs and
    writes them, at exit, where ``child_env`` said (nothing when it was not set)."""
    path = os.environ.get(CHILD)
    if not path:
        return
    _listen()
    atexit.register(lambda: pathlib.Path(path).write_text(json.dumps(_files["(collection)"])))


def take_child(path: pathlib.Path) -> None:
    """Adds a subprocess's counts (:func:`count_this_process`) to the current test file."""
    try:
        row = json.loads(path.read_text() or "[0, 0, 0]")
    finally:
        path.unlink(missing_ok=True)
    _add(_files[_current[0]], *row)
    _add(_tests[_current[1]], *row)


# --- the budget ---------------------------------------------------------------------------


def read_budget(path: pathlib.Path = BUDGET) -> dict[str, int]:
    """The budget table: ``FILE PROGRAMS  # reason`` a line; blank and ``#`` lines skipped."""
    out = {}
    for k, line in enumerate(path.read_text().splitlines(), 1):
        text = line.split("#", 1)[0].strip()
        if not text:
            continue
        name, _, n = text.rpartition(" ")
        if not name.strip() or not n.isdigit():
            raise ValueError(f"{path}:{k}: expected 'FILE PROGRAMS  # reason', got {line!r}")
        out[name.strip()] = int(n)
    return out


def over_budget(rows: dict[str, list[float]], budget: dict[str, int]) -> list[str]:
    """One line for each test file that compiled more than its budget plus 20 %, or that has
    no budget (the collection's programs count as the file ``(collection)``)."""
    out = []
    for name, r in sorted(rows.items()):
        n = int(r[0])
        if name not in budget:
            if n:
                out.append(f"{name}: {n} programs and no budget in {BUDGET.name}")
        elif n > SLACK * budget[name]:
            out.append(
                f"{name}: {n} programs, over its budget of {budget[name]} (+20 %) in "
                f"{BUDGET.name}: compile fewer programs, or raise the budget with the reason"
            )
    return out


# --- pytest's hooks -----------------------------------------------------------------------


def pytest_configure(config: pytest.Config) -> None:
    if _enabled():
        _listen()


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    _current[0] = item.location[0]
    _current[1] = item.nodeid


def pytest_sessionfinish(session: pytest.Session) -> None:
    """A worker hands its counts to the controller (``workeroutput``); the controller (or a
    run without workers) checks the budget and fails the run where a file is over it."""
    if not _enabled():
        return
    out = getattr(session.config, "workeroutput", None)
    if out is not None:
        out["dqjax_compile_counts"] = json.dumps([dict(_files), dict(_tests), dict(_names)])
        return
    rows, tests = (_merged, _merged_tests) if _merged else (_files, _tests)
    if REPORT:
        names = dict(_names.most_common())
        pathlib.Path(REPORT).write_text(
            json.dumps({"files": rows, "tests": tests, "names": names}, indent=1)
        )
    _budget.update(read_budget())
    _over[:] = over_budget(rows, _budget)
    if _over and session.exitstatus == pytest.ExitCode.OK:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_testnodedown(node: Any, error: Any) -> None:
    """The controller sums each worker's counts."""
    raw = getattr(node, "workeroutput", {}).get("dqjax_compile_counts")
    files, tests, names = json.loads(raw or "[{}, {}, {}]")
    for into, rows in ((_merged, files), (_merged_tests, tests)):
        for name, row in rows.items():
            _add(into[name], *row)
    _names.update(names)


def pytest_terminal_summary(terminalreporter: Any, config: pytest.Config) -> None:
    if not _enabled() or getattr(config, "workeroutput", None) is not None:
        return
    rows = _merged if _merged else _files
    if not rows:
        return
    budget = _budget or read_budget()
    total = [sum(r[k] for r in rows.values()) for k in range(3)]
    tr = terminalreporter
    tr.section("XLA programs per test file (compiled or loaded)")
    tr.write_line(f"{'file':<40} {'programs':>8} {'budget':>7} {'seconds':>8} {'from cache':>10}")
    for name, r in sorted(rows.items(), key=lambda kv: -kv[1][0]):
        tr.write_line(f"{name:<40} {int(r[0]):>8} {budget.get(name, '-'):>7} {r[1]:>8.1f} "
                      f"{int(r[2]):>10}")  # fmt: skip
    tr.write_line(f"{'all ' + str(len(rows)) + ' files':<40} {int(total[0]):>8} "
                  f"{sum(budget.values()):>7} {total[1]:>8.1f} {int(total[2]):>10}")  # fmt: skip
    for line in _over:
        tr.write_line(f"COMPILE BUDGET: {line}", red=True, bold=True)
