"""One registry of the filters: every shared property test (tests/test_filters.py) runs over
each entry, as jaxlie's ``general_group_test`` runs over every group.

An entry says how to build the filter at a window (and options), its independent oracle (a
plain per-window loop or per-step loop from tests/oracles.py, float64), and which of the
shared properties hold for it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from dqjax import filters
from tests.oracles import slow_kalman, slow_loess, slow_smooth


@dataclasses.dataclass(frozen=True)
class Entry:
    name: str
    build: Callable[..., filters.Filter]  # build(window, **options)
    oracle: Callable[..., np.ndarray]  # oracle(Q, window, t=None, **options) -> (N, 4, 4)
    windowed: bool = True  # a window filter (geodesic fixed point, left invariance)
    options: tuple[dict[str, Any], ...] = ()  # extra oracle-checked configurations

    def __repr__(self) -> str:
        return self.name


def _line(cls: type, method: str, space: str, **extra: Any) -> Entry:
    # IRLS at 3 reweighting steps by default here: the plain-loop oracle's time grows with
    # the steps (one oracle configuration keeps the default 10)
    base = {"iters": 3} if method == "irls" else {}
    return Entry(
        f"{method}-{space}",
        lambda w, **kw: cls(w, space=space, **{**base, **kw}),
        lambda Q, w, t=None, **kw: slow_smooth(Q, method, space, w, **{**base, **kw}),
        **extra,
    )


def _c(kw: dict[str, Any]) -> dict[str, Any]:
    """The oracle calls the robust cut-off ``c``."""
    return {("c" if k == "robust_c" else k): v for k, v in kw.items()}


_METRIC = np.diag([2.0, 1.0, 3.0, 0.5, 1.0, 2.0]) + 0.1
_RICH = ({"metric": _METRIC, "scale": 0.7}, {"causal": True})
_IRLS = ({"metric": _METRIC, "scale": 0.7, "iters": 10}, {"causal": True}, {"delta": 1e-2})

ENTRIES = [
    _line(filters.PCA, "pca", "dual", options=({"scale": 0.7}, {"causal": True})),
    _line(filters.PCA, "pca", "split", options=({"causal": True},)),
    _line(filters.WPCA, "wpca", "dual", options=_RICH),
    _line(filters.WPCA, "wpca", "split", options=_RICH),
    _line(filters.IRLS, "irls", "dual", options=_IRLS),
    _line(filters.IRLS, "irls", "split", options=_IRLS[:2]),
    Entry(
        "loess-dual",
        lambda w, **kw: filters.Loess(w, **kw),
        lambda Q, w, t=None, **kw: slow_loess(Q, t, w, **_c(kw)),
        options=(
            {"degree": 2},
            {"causal": True},
            {"scale": 0.5, "iters": 1, "degree": (2, 0), "blend": (0.3, 0.8)},
            {"robust_c": (3.0, 5.0), "bandwidth": (2.5, 4.0), "max_window": 9},
        ),
    ),
    Entry(
        "loess-split",
        lambda w, **kw: filters.Loess(w, space="split", **kw),
        lambda Q, w, t=None, **kw: slow_loess(Q, t, w, space="split", **_c(kw)),
        options=({"degree": (1, 2), "blend": (1.0, 0.0), "leave_out": True},),
    ),
    Entry(
        "kalman",
        lambda w, **kw: filters.Kalman(**kw),
        lambda Q, w, t=None, **kw: slow_kalman(Q, rts=kw.get("rts", False)),
        windowed=False,
        options=({"rts": True},),
    ),
]
WINDOWED = [e for e in ENTRIES if e.windowed]

QUICK = ("pca-split", "irls-split", "loess-split", "kalman")
"""The entries the quick tier (``-m "not slow"``) checks the shared properties on: each kind
of fit (principal line, its robust refit, local polynomial, Kalman), in the split space, the
cheaper to compile (the quick tier checks the dual space through every entry's oracle test
and the fleet's tests); the full suite checks every entry."""


def tier(*values: Any, quick: bool, id: str) -> Any:
    """One ``parametrize`` case, marked slow unless ``quick`` (in the quick tier)."""
    return pytest.param(*values, id=id, marks=[] if quick else [pytest.mark.slow])


def each(entries: list[Entry], quick: tuple[str, ...] = QUICK) -> list[Any]:
    """``entries`` as ``parametrize`` values, those outside ``quick`` (:data:`QUICK`, or
    fewer for a heavy property) marked slow."""
    return [tier(e, quick=e.name in quick, id=e.name) for e in entries]
