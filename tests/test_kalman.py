"""The paper's Kalman baseline (:class:`dqjax.filters.Kalman`): it takes the error down and
the RTS smoother further, with finite gradients, and equals a plain per-step loop (float64,
irregular steps, non-default noise)."""

from __future__ import annotations

import logging

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import filters
from dqjax.engine import ragged
from tests.jitted import jdq
from tests.oracles import pose_mats, slow_kalman
from tests.trajectories import curved, geodesic


def _loss(out, truth):
    ang, dist = jdq.distance(out, truth)
    return jnp.mean(ang**2) + jnp.mean(dist**2)


def test_kalman_reduces_error_and_rts_reduces_it_further(dtype):
    rng = np.random.default_rng(7)
    N = 300
    step = np.array([0.01, 0.005, -0.008, 0.02, 0.01, 0.0])
    truth = geodesic(N, step)  # constant velocity
    noisy = np.asarray(jdq.mul(truth, jdq.exp(0.03 * rng.normal(size=(N, 6)))))

    def err(Q):
        ang, dist = jdq.distance(jnp.asarray(Q, np.float64), truth)
        return float(jnp.sqrt(jnp.mean(ang**2))), float(jnp.sqrt(jnp.mean(dist**2)))

    e0 = err(noisy)
    ekf = err(dqjax.smooth(noisy.astype(dtype), filters.Kalman()))
    erts = err(dqjax.smooth(noisy.astype(dtype), filters.Kalman(rts=True)))
    assert ekf[0] < 0.8 * e0[0] and ekf[1] < 0.8 * e0[1], (e0, ekf)
    assert erts[0] < 0.8 * ekf[0] and erts[1] < 0.8 * ekf[1], (ekf, erts)
    g = jax.jit(  # one compilation (eager grad of the scans compiles each part on its own)
        jax.grad(
            lambda Q: _loss(dqjax.smooth(Q, filters.Kalman(rts=True)), jnp.asarray(truth, dtype))
        )
    )(jnp.asarray(noisy, dtype))
    assert np.all(np.isfinite(g))


@pytest.mark.parametrize("rts", [False, True], ids=["filter", "rts"])
def test_kalman_matches_a_plain_per_step_loop(rts):
    """float64, <= 1e-9, with irregular steps (timestamps) and non-default noise."""
    rng = np.random.default_rng(11)
    Q = curved(rng, 40, noise=0.02, speed=0.08)
    t = np.cumsum(rng.uniform(0.5, 1.5, 40))
    noise = dqjax.fits.kalman.KalmanNoise(0.3, 1.5, 0.1, 0.7)
    out = dqjax.smooth(jnp.asarray(Q), filters.Kalman(noise, rts=rts), timestamps=t)
    d = np.diff(t) / np.median(np.diff(t))
    ref = slow_kalman(Q, tuple(noise), np.concatenate([[1.0], d]), rts=rts)
    np.testing.assert_allclose(pose_mats(out), ref, atol=1e-9)


def test_nearby_lengths_share_one_compiled_scan_and_equal_the_loop(caplog):
    """A concrete sequence is padded to ``ragged.scan_length`` (at most 1/16 more poses,
    predicted and not measured): two nearby lengths run one compiled scan, and each equals
    the plain loop (float64, <= 1e-9, the RTS smoother)."""
    for n in range(2, 5000):
        assert n <= ragged.scan_length(n) <= max(32, n + n // 16), n
    rng = np.random.default_rng(12)
    noise = dqjax.fits.kalman.KalmanNoise(0.3, 1.5, 0.1, 0.7)
    f = filters.Kalman(noise, rts=True)
    with caplog.at_level(logging.WARNING), jax.log_compiles(True):
        for n in (1000, 1003):
            Q = curved(rng, n, noise=0.02, speed=0.01)
            t = np.cumsum(rng.uniform(0.5, 1.5, n))
            out = dqjax.smooth(Q, f, timestamps=t)
            d = np.diff(t) / np.median(np.diff(t))
            ref = slow_kalman(Q, tuple(noise), np.concatenate([[1.0], d]), rts=True)
            np.testing.assert_allclose(pose_mats(out), ref, atol=1e-9)
    scans = [r for r in caplog.records if "Compiling jit(kalman_smooth)" in r.getMessage()]
    assert len(scans) <= 1, [r.getMessage()[:80] for r in scans]
