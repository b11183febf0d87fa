"""Filters saved to JSON and loaded back (:func:`dqjax.filters.save` / ``load``)."""

from __future__ import annotations

import json

import jax
import numpy as np
import pytest

import dqjax
from dqjax import filters
from tests.trajectories import curved


def test_filters_round_trip_through_json(tmp_path):
    fs = [
        filters.Loess((5, 9), degree=(2, 1), blend=(0.2, 1.0), robust_c=(4.0, 5.0)),
        filters.Loess(3, bandwidth=(0.1, 0.3), max_window=11, space="split"),
        filters.IRLS(7, max_window=11, metric=np.eye(6) * 2, placement=0.5),
        filters.Kalman(rts=True),
        filters.Auto(gain=(0.3, 0.05), degrees=(2,)),
    ]
    Q = curved(np.random.default_rng(8), 30, noise=0.01)
    for k, f in enumerate(fs):
        p = tmp_path / f"f{k}.json"
        filters.save(f, p, note="test")
        g = filters.load(p)
        assert type(g) is type(f) and g._aux() == f._aux()
        for a, b in zip(jax.tree_util.tree_leaves(f), jax.tree_util.tree_leaves(g), strict=True):
            np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
        np.testing.assert_array_equal(
            np.asarray(dqjax.smooth(Q, f)), np.asarray(dqjax.smooth(Q, g))
        )
    with pytest.raises(FileExistsError, match="exists"):
        filters.save(fs[0], tmp_path / "f0.json")
    d = json.loads((tmp_path / "f0.json").read_text())
    d["class"] = "Nope"
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(ValueError, match="unknown filter class 'Nope'"):
        filters.load(tmp_path / "bad.json")
    (tmp_path / "bad2.json").write_text("{")
    with pytest.raises(ValueError, match="bad2.json:1: not valid JSON"):
        filters.load(tmp_path / "bad2.json")
