"""Matching and alignment (:mod:`dqjax.geometry.align`), the one implementation under the
evaluation and the losses: Umeyama's solution recovers a known similarity exactly in NumPy
and in JAX (both dtypes), never returns a reflection, and the nearest-time match pairs as a
plain loop does."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from scipy.spatial.transform import Rotation

from dqjax.geometry import align


def test_umeyama_recovers_a_known_similarity_in_numpy_and_jax(dtype):
    rng = np.random.default_rng(0)
    R = Rotation.random(random_state=1).as_matrix()
    s, c = 1.7, np.array([3.0, -2.0, 0.5])
    src = rng.normal(size=(50, 3))
    dst = s * src @ R.T + c
    tol = 2e-5 if dtype == np.float32 else 1e-10
    for x, y in ((src, dst), (jnp.asarray(src, dtype), jnp.asarray(dst, dtype))):
        k, Rk, ck = (np.asarray(v, np.float64) for v in align.umeyama(x, y, scale=True))
        np.testing.assert_allclose(k, s, rtol=tol)
        np.testing.assert_allclose(Rk, R, atol=tol)
        np.testing.assert_allclose(ck, c, atol=10 * tol)
        k1, R1, _ = align.umeyama(x, y)  # rigid: scale 1, the same rotation
        assert float(k1) == 1.0
        np.testing.assert_allclose(np.asarray(R1, np.float64), R, atol=tol)


def test_umeyama_gives_a_rotation_where_the_svd_gives_a_reflection():
    rng = np.random.default_rng(2)
    src = rng.normal(size=(40, 3))
    dst = src * np.array([1.0, 1.0, -1.0])  # a mirror image: the best orthogonal map reflects
    for x, y in ((src, dst), (jnp.asarray(src), jnp.asarray(dst))):
        _, R, _ = align.umeyama(x, y)
        R = np.asarray(R, np.float64)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-5)
        assert np.linalg.det(R) > 0.99


def test_match_is_the_nearest_sample_within_the_tolerance():
    rng = np.random.default_rng(3)
    tg = np.cumsum(rng.uniform(0.004, 0.006, 400))
    te = np.sort(rng.uniform(tg[0] - 0.1, tg[-1] + 0.1, 150))
    ie, ig = align.match(te, tg, 0.003)
    want = [(i, int(np.argmin(np.abs(tg - t)))) for i, t in enumerate(te)
            if np.min(np.abs(tg - t)) <= 0.003]  # fmt: skip
    assert list(zip(ie.tolist(), ig.tolist(), strict=True)) == want


def test_associate_pairs_each_sample_of_the_sparser_side_once():
    """evo's association as a plain loop: over the side with fewer samples (the estimate on a
    tie), the nearest sample of the other within the tolerance. A dense estimate against a
    sparse reference gives one pair per reference sample (``match`` would give more)."""
    rng = np.random.default_rng(4)
    dense = np.cumsum(rng.uniform(0.008, 0.012, 900))  # 100 Hz
    sparse = np.sort(rng.uniform(dense[0], dense[-1], 250))  # some closer together than 10 ms
    for te, tr in ((dense, sparse), (sparse, dense), (sparse, sparse + 0.004)):
        short, long_ = (tr, te) if len(te) > len(tr) else (te, tr)
        loop = [(k, int(np.argmin(np.abs(long_ - t)))) for k, t in enumerate(short)
                if np.min(np.abs(long_ - t)) <= 0.01]  # fmt: skip
        ie, ir = align.associate(te, tr, 0.01)
        got = list(zip(ir.tolist(), ie.tolist(), strict=True) if len(te) > len(tr)
                   else zip(ie.tolist(), ir.tolist(), strict=True))  # fmt: skip
        assert got == loop
    ie, ir = align.associate(dense, sparse, 0.01)
    assert len(set(ir.tolist())) == len(ir) < len(align.match(dense, sparse, 0.01)[0])


def test_consecutive_pairs_start_where_the_last_one_ended():
    """Frames: ``(0, d), (d, 2d), ...`` (evo's consecutive pairs) or every ``i``; seconds: a
    chain from the first sample through the first at or after ``t_i + d``, stepping over a gap
    (a plain loop); a distance, all pairs: each ``i`` with the ``j`` whose path length from
    ``i`` is nearest ``d`` (evo's argmin), kept within a tenth of ``d``."""
    ((i, j),) = align.pairs(None, 10, (3,), (), consecutive=True).values()
    assert list(zip(i, j, strict=True)) == [(0, 3), (3, 6), (6, 9)]
    ((i, j),) = align.pairs(None, 10, (3,), ()).values()
    assert list(zip(i, j, strict=True)) == [(k, k + 3) for k in range(7)]
    rng = np.random.default_rng(5)
    t = np.cumsum(rng.uniform(0.04, 0.06, 300))
    t[150:] += 2.0  # a gap of two seconds
    ((i, j),) = align.pairs(t, len(t), (), (0.5,), consecutive=True).values()
    loop, k = [], 0
    while k < len(t) - 1:
        m = min(int(np.sum(t < t[k] + 0.5)), len(t) - 1)
        if m > k and abs(t[m] - t[k] - 0.5) <= 0.05:
            loop.append((k, m))
            k = m
        else:
            k += 1
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == loop
    p = np.cumsum(rng.normal(size=(400, 3)) * 0.02, axis=0)
    p[100:110] = p[99]  # standing still: equal path lengths
    i, j = align.distance_pairs(p, 0.3, consecutive=False)
    D = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    loop = []
    for k in range(len(p) - 1):
        m = int(np.argmin(np.abs(D[k + 1 :] - D[k] - 0.3))) + k + 1
        if abs(D[m] - D[k] - 0.3) <= 0.03:
            loop.append((k, m))
    assert list(zip(i.tolist(), j.tolist(), strict=True)) == loop
