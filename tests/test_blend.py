"""Per-block settings: the blend moves along the geodesic (zero leaves the block as it is),
and a window per block is a bandwidth per block."""

from __future__ import annotations

import numpy as np
import pytest

import dqjax
from dqjax import filters
from tests.jitted import jdq
from tests.oracles import same_pose
from tests.trajectories import curved


def test_blend_moves_along_the_geodesic_and_zero_leaves_the_block(dtype):
    Q = curved(np.random.default_rng(5), 30, noise=0.02).astype(dtype)
    for space in ("dual", "split"):
        full = np.asarray(dqjax.smooth(Q, filters.Loess(7, space=space)))
        none = np.asarray(dqjax.smooth(Q, filters.Loess(7, space=space, blend=0.0)))
        assert max(same_pose(a, b) for a, b in zip(none, Q, strict=True)) < tol_of(dtype)
        rot = np.asarray(dqjax.smooth(Q, filters.Loess(7, space=space, blend=(1.0, 0.0))))
        # rotation from the fit, translation from the input
        np.testing.assert_allclose(
            np.abs(np.sum(rot[:, :4] * full[:, :4], -1)), 1, atol=tol_of(dtype)
        )
        np.testing.assert_allclose(jdq.translation(rot), jdq.translation(Q), atol=tol_of(dtype))
    with pytest.raises(ValueError, match=r"blend must be within \[0, 1\]"):
        filters.Loess(blend=1.5)
    with pytest.raises(ValueError, match="pair"):
        filters.Loess(blend=(0.1, 0.2, 0.3))
    with pytest.raises(ValueError, match="per block is Loess's"):
        filters.IRLS(bandwidth=(0.1, 0.2))


def tol_of(dtype):
    return 2e-5 if dtype == np.float32 else 1e-10


def test_a_window_per_block_is_a_bandwidth_per_block():
    Q = curved(np.random.default_rng(6), 40, noise=0.01)
    a = np.asarray(dqjax.smooth(Q, filters.Loess((5, 9), degree=(2, 1))))
    b = np.asarray(dqjax.smooth(Q, filters.Loess(9, degree=(2, 1), bandwidth=(3.0, 5.0))))
    np.testing.assert_allclose(a, b, atol=1e-12)
    with pytest.raises(ValueError, match="learn a bandwidth per block"):
        filters.Loess((5, 9), max_window=11)
