"""A pytest plugin (loaded by ``tests/conftest.py``) that counts XLA compilations per test
file and prints, at the end of the run, the files that compiled most: how many programs were
compiled or loaded, the seconds that took, and how many came from the persistent cache.
Counted in every xdist worker (``jax.monitoring``'s compile events) and summed by the
controller, so the table covers the whole suite. ``DQJAX_COMPILE_COUNTS=0`` turns it off.
"""

from __future__ import annotations

import collections
import json
import os
from typing import Any

import pytest

COMPILE = "/jax/core/compile/backend_compile_duration"
LOADED = "/jax/compilation_cache/cache_hits"
SHOWN = 12  # files in the table

_current = ["(collection)"]
_counts: dict[str, list[float]] = collections.defaultdict(lambda: [0, 0.0, 0.0])
_merged: dict[str, list[float]] = collections.defaultdict(lambda: [0, 0.0, 0.0])


def _timed(event: str, seconds: float, **_: Any) -> None:
    if event == COMPILE:
        row = _counts[_current[0]]
        row[0] += 1
        row[1] += seconds


def _event(event: str, **_: Any) -> None:
    if event == LOADED:
        _counts[_current[0]][2] += 1


def _enabled(config: pytest.Config) -> bool:
    return os.environ.get("DQJAX_COMPILE_COUNTS", "1") != "0"


def pytest_configure(config: pytest.Config) -> None:
    if not _enabled(config):
        return
    from jax import monitoring

    monitoring.register_event_duration_secs_listener(_timed)
    monitoring.register_event_listener(_event)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item: pytest.Item) -> None:
    _current[0] = item.location[0]


def pytest_sessionfinish(session: pytest.Session) -> None:
    """A worker hands its counts to the controller (``workeroutput``)."""
    out = getattr(session.config, "workeroutput", None)
    if out is not None:
        out["dqjax_compile_counts"] = json.dumps(dict(_counts))


def pytest_testnodedown(node: Any, error: Any) -> None:
    """The controller sums each worker's counts."""
    raw = getattr(node, "workeroutput", {}).get("dqjax_compile_counts")
    for name, row in json.loads(raw or "{}").items():
        acc = _merged[name]
        for k in range(3):
            acc[k] += row[k]


def pytest_terminal_summary(terminalreporter: Any, config: pytest.Config) -> None:
    if not _enabled(config) or getattr(config, "workeroutput", None) is not None:
        return
    rows = _merged if _merged else _counts
    if not rows:
        return
    total = [sum(r[k] for r in rows.values()) for k in range(3)]
    tr = terminalreporter
    tr.section("XLA compilations per test file")
    tr.write_line(f"{'file':<44} {'programs':>8} {'seconds':>8} {'from cache':>10}")
    for name, r in sorted(rows.items(), key=lambda kv: -kv[1][1])[:SHOWN]:
        tr.write_line(f"{name:<44} {int(r[0]):>8} {r[1]:>8.1f} {int(r[2]):>10}")
    tr.write_line(f"{'all ' + str(len(rows)) + ' files':<44} {int(total[0]):>8} "
                  f"{total[1]:>8.1f} {int(total[2]):>10}")  # fmt: skip
