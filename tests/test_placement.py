"""The placement extension of the paper's filters (``PCA(placement=...)``, ``WPCA``,
``IRLS``): where on the fitted line the window's centre goes."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import filters
from tests.jitted import jdq
from tests.oracles import pose_mats, same_pose, slow_smooth
from tests.registry import tier
from tests.trajectories import curved

PAPER = ["pca", "wpca", "irls"]
CLS = {"pca": filters.PCA, "wpca": filters.WPCA, "irls": filters.IRLS}


# the quick tier: PCA in the dual space and IRLS in the split space (each placement)
LOOPS = [tier(p, s, m, quick=(s, m) in (("dual", "pca"), ("split", "irls")), id=f"{p}-{s}-{m}")
         for p in (1.0, 0.6) for s in ("dual", "split") for m in PAPER]  # fmt: skip


@pytest.mark.parametrize("placement,space,method", LOOPS)
def test_matches_slow_loop(method, space, placement):
    """float64, <= 1e-8: the intercept of a weighted lstsq line through the along-line
    coordinates, truncated windows at both ends included; causal for one case."""
    rng = np.random.default_rng(0)
    Q = curved(rng, 24, noise=0.004)
    for causal in (False, True) if placement == 1.0 else (False,):
        kw = dict(space=space, placement=placement, causal=causal)
        if method == "irls":
            kw["iters"] = 3
        out = dqjax.smooth(jnp.asarray(Q), CLS[method](7, **kw))
        ref = slow_smooth(Q, method=method, window=7, **kw)
        np.testing.assert_allclose(pose_mats(np.asarray(out)), ref, atol=1e-8)


QUICK_PAPER = [pytest.param(m, marks=pytest.mark.slow) for m in ("pca", "wpca")] + ["irls"]


@pytest.mark.parametrize("method", QUICK_PAPER)
def test_geodesic_at_irregular_times_stays_fixed(dtype, method):
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(0.3, 1.7, 30))
    step = np.array([0.03, -0.02, 0.05, 0.1, 0.02, -0.04])
    start = np.asarray(jdq.exp(np.array([0.3, 1.0, -0.2, 2.0, -1.0, 0.5])))
    Q = np.asarray(jdq.mul(start, jdq.exp(t[:, None] * step[None])))
    tol = 5e-5 if dtype == np.float32 else 1e-10
    for causal in (False, True):
        f = CLS[method](9, placement=1.0, causal=causal)
        out = np.asarray(dqjax.smooth(Q.astype(dtype), f, timestamps=t))
        for a, b in zip(out, Q, strict=True):
            assert same_pose(a, b) <= tol


@pytest.mark.slow
@pytest.mark.parametrize("method", ["wpca", "irls"])
def test_centre_outlier_along_the_motion_is_averaged_away(method):
    """The paper's projection keeps a centre's error along the line in full; placement 1
    removes most of it (wPCA keeps more than IRLS: its prior weighs neighbours by their
    distance from the outlying centre itself)."""
    rng = np.random.default_rng(2)
    truth = curved(rng, 41, noise=0.0, speed=0.02)
    noisy = np.array(jdq.mul(truth, jdq.exp(0.001 * rng.normal(size=(41, 6)))))
    # push pose 20 forward along its own motion: the error lies along the fitted line
    ahead = np.asarray(jdq.log(jdq.mul(jdq.inv(truth[20]), truth[26])))
    noisy[20] = np.asarray(jdq.mul(truth[20], jdq.exp(ahead)))
    err = {}
    for pl in (0.0, 1.0):
        out = dqjax.smooth(noisy, CLS[method](15, placement=pl))
        err[pl] = [float(x[20]) for x in jdq.distance(out, truth)]
    raw = [float(x[20]) for x in jdq.distance(noisy, truth)]
    assert err[0.0][0] > 0.5 * raw[0]  # the paper's projection keeps most of it
    assert err[1.0][0] < 0.3 * raw[0] and err[1.0][1] < 0.3 * raw[1], (err, raw)


def test_bad_placement_is_rejected():
    Q = curved(np.random.default_rng(4), 20)
    with pytest.raises(ValueError, match="placement applies to"):
        dqjax.smooth(Q, method="loess", placement=1.0)
    with pytest.raises(ValueError, match="placement must be finite"):
        filters.WPCA(placement=np.nan)
    with pytest.raises(ValueError, match=r"placement must have shape \(\)"):
        filters.IRLS(placement=[1.0, 2.0])
