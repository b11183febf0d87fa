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
