"""Filters saved to JSON and loaded back (:func:`dqjax.filters.save` / ``load``)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import jax
import numpy as np
import pytest

import dqjax
from dqjax import filters
from dqjax.filters import store
from tests.registry import tier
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
    for k, f in enumerate([filters.Auto(min_rate=None), filters.Auto(min_rate=8.0)]):
        filters.save(f, tmp_path / f"auto{k}.json")
        assert filters.load(tmp_path / f"auto{k}.json").min_rate == f.min_rate
    # a file written before the setting: the filter it described, chosen at any rate
    assert filters.load(V1 / "auto.json").min_rate is None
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


QUICK_V1 = ("auto", "kalman", "pca")  # the quick tier's files; the suite: all


@pytest.mark.parametrize("name", [tier(p.stem, quick=p.stem in QUICK_V1, id=p.stem)
                                  for p in sorted(V1.glob("*.json"))])  # fmt: skip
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


FUZZED = [
    filters.Loess((5, 9), degree=(2, 1), blend=(0.2, 1.0)),
    filters.Loess(3, bandwidth=0.2, max_window=11, metric=np.eye(6)),
    filters.PCA(7),
    filters.WPCA(filters.Soft(5, max_window=9)),
    filters.IRLS(7, iters=2),
    filters.Kalman(rts=True),
    filters.Auto(),
]
# wrong types, out of range, not finite, huge, empty: each value tried in every field
MUTATIONS = ["evil", None, True, -1, 0, 2, 0.5, 1e9, 10**9, float("nan"), [], [1.0, "x"], {}]


def _fields(d, path=()):
    """Every field of a stored description: ``(path, value)``, windows included."""
    for part in ("static", "leaves"):
        for k, v in d[part].items():
            if isinstance(v, dict) and "class" in v:
                yield from _fields(v, (*path, part, k))
            elif isinstance(v, dict):  # a leaf: its value (and its dtype)
                yield (*path, part, k, "value"), v["value"]
                yield (*path, part, k, "dtype"), v["dtype"]
            else:
                yield (*path, part, k), v


def _set(d, path, value):
    d = json.loads(json.dumps(d))
    node = d
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return d


@pytest.mark.slow
def test_a_filter_file_is_input_every_setting_checked(tmp_path):
    """Every field of every filter class (its settings, leaves and window) given a wrong
    type, a value out of range, NaN, a huge count or an unknown name: refused in one line
    that names the field, within 5 s; or, where the value is valid, loaded as the filter
    that the Python API builds with it (``replace``), smoothing a trajectory to the same
    poses."""
    Q = curved(np.random.default_rng(3), 40, noise=0.01)
    t = np.arange(40) * 0.05
    accepted = {}
    for k, f in enumerate(FUZZED):
        d = store.to_dict(f)
        cases = [(p, m) for p, _ in _fields(d) for m in MUTATIONS]
        cases += [(("static", "evil"), 1), (("leaves", "evil"), None)]
        for path, value in cases:
            bad = _set(d, path, value)
            t0 = time.perf_counter()
            try:
                g = store.from_dict(bad, "f.json")
            except ValueError as e:
                msg = str(e)
                assert time.perf_counter() - t0 < 5
                assert "\n" not in msg and msg.startswith("f.json: "), msg
                field = path[-2] if path[-1] in ("value", "dtype") else path[-1]
                assert field in msg, (path, value, msg)
                continue
            # valid: the filter the Python API gives with the same stored value
            if path[-1] == "dtype":
                assert value in ("float16", "float32", "float64")
                continue
            want = store.from_dict(json.loads(json.dumps(d)))
            *outer, name = [p for p in path if p not in ("static", "leaves", "value")]
            val = tuple(value) if isinstance(value, list) else value
            if path[-1] == "value":
                val = np.asarray(value, np.dtype(d_leaf(d, path)["dtype"]))
            if outer:
                want = want.replace(**{outer[0]: getattr(want, outer[0]).replace(**{name: val})})
            else:
                want = want.replace(**{name: val})
            assert g._aux() == want._aux() and type(g.window if outer else g) is type(
                want.window if outer else want
            )
            for a, b in zip(jax.tree_util.tree_leaves(g), jax.tree_util.tree_leaves(want),
                            strict=True):  # fmt: skip
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
            accepted[(k, path)] = (g, value)
    for (_, path), (g, value) in accepted.items():  # the last valid value of each field
        args = (Q,) if isinstance(g, filters.Auto) else (Q, g)
        got = np.asarray(dqjax.smooth(*args, timestamps=t))
        assert np.all(np.isfinite(got)), (type(g).__name__, path, value)
    assert len(accepted) > 10


def d_leaf(d, path):
    node = d
    for p in path[:-1]:
        node = node[p]
    return node


def test_a_traced_filter_is_refused_by_save(tmp_path):
    """Inside a trace a filter's leaves hold no values to write: ``save`` says so (no file
    is written) instead of writing a tracer's repr."""
    p = tmp_path / "f.json"

    def inside(robust):
        filters.save(filters.Loess(9).replace(log_robust=robust), p)
        return robust

    f = filters.Loess(9)
    with pytest.raises(ValueError, match="holds traced values; save it outside jit"):
        jax.jit(inside)(f.log_robust)
    assert not p.exists()
