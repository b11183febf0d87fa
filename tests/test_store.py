"""Filters saved to JSON and loaded back (:func:`dqjax.filters.save` / ``load``)."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import pytest

import dqjax
from dqjax import filters
from dqjax.filters import store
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


V1 = Path(__file__).parent / "data" / "filters_v1"


@pytest.mark.parametrize("name", sorted(p.stem for p in V1.glob("*.json")))
def test_version_1_files_load_and_smooth_to_the_same_poses(name):
    """Files that filter format version 1 wrote (``tests/data/filters_v1``: one per class and
    window kind, saved with the poses they smoothed then, before the window became an
    object) load and smooth to the same poses, with timestamps and without."""
    assert json.loads((V1 / f"{name}.json").read_text())["version"] == 1
    e = np.load(V1 / "expected.npz")
    f = filters.load(V1 / f"{name}.json")
    for timed, t in (("timed", e["t"]), ("untimed", None)):
        out = np.asarray(dqjax.smooth(e["Q"], f, timestamps=t))
        np.testing.assert_allclose(out, e[f"{name}_{timed}"], rtol=0, atol=1e-6)
    g = store.from_dict(store.to_dict(f))  # and round trip as version 2
    assert store.to_dict(g)["version"] == 2 and g._aux() == f._aux()


def test_version_1_window_fields_become_one_window_object():
    kinds = {
        "loess_pair": (filters.Fixed, {"sizes": (5, 9)}),
        "loess_soft": (filters.Soft, {"max_window": 13, "tau": 0.25}),
        "loess_tuned": (filters.Seconds, {"max_window": 11}),
        "irls_bandwidth": (filters.Seconds, {"max_window": None}),
    }
    for name, (cls, static) in kinds.items():
        w = filters.load(V1 / f"{name}.json").window
        assert type(w) is cls and {n: getattr(w, n) for n in static} == static
    d = json.loads((V1 / "loess_soft.json").read_text())
    del d["leaves"]["h"]
    with pytest.raises(ValueError, match="version 1 Loess needs the leaf 'h'"):
        store.from_dict(d, "old.json")
