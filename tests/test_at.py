"""``smooth(..., at=)``: the loess curve evaluated at any time, and its body twist, against a
plain per-query loop (tests/oracles.py) and against analytic motion (a screw motion and a
rotation at a constant rate with a straight translation, sampled at irregular times and
queried between the samples)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import filters, io, quat
from tests.data import data_file, needs_data
from tests.jitted import jdq
from tests.oracles import pose_mats, slow_loess
from tests.registry import tier
from tests.trajectories import curved

TOL = {np.float32: 3e-4, np.float64: 1e-9}


def _irregular(rng, n=90, span=9.0):
    """Irregular times over ``[0, span]``: a regular grid, each sample moved by up to 40 % of
    a step (well-posed local quadratics; uniform random times can leave a window nearly
    one-sided, where a degree-2 fit is ill-conditioned in float32)."""
    step = span / (n - 1)
    t = np.arange(n) * step + rng.uniform(-0.4, 0.4, n) * step
    t[0], t[-1] = 0.0, span
    return np.sort(t)


@pytest.mark.parametrize("space,degree,window", [
    ("dual", 1, 9),
    pytest.param("split", 2, 11, marks=pytest.mark.slow),
    pytest.param("dual", 2, 7, marks=pytest.mark.slow),
])  # fmt: skip
def test_at_equals_a_plain_loop(dtype, space, degree, window):
    rng = np.random.default_rng(3)
    t = _irregular(rng)
    Q = np.array(curved(rng, len(t), noise=0.01, speed=0.05))
    Q[17] = np.asarray(jdq.mul(Q[17], jdq.exp(np.full(6, 0.2))))  # an outlier
    tq = np.concatenate([rng.uniform(0, 9, 25), [0.0, 9.0, t[40]]])
    f = filters.Loess(window, degree=degree, space=space)
    got = dqjax.smooth(Q.astype(dtype), f, timestamps=t, at=tq)
    assert got.shape == (len(tq), 8) and got.dtype == dtype
    ref = slow_loess(Q, t, window=window, degree=degree, space=space, at=tq)
    np.testing.assert_allclose(pose_mats(np.asarray(got, np.float64)), ref, atol=TOL[dtype] * 5)


def test_at_the_samples_is_the_smoothed_trajectory(dtype):
    rng = np.random.default_rng(5)
    t = 100.0 + 0.05 * np.arange(70)  # regular: the extra neighbour gets no kernel weight
    Q = curved(rng, 70, noise=0.01).astype(dtype)
    f = filters.Loess(9, degree=2, space="split")
    a = dqjax.smooth(Q, f, timestamps=t, at=t)
    b = dqjax.smooth(Q, f, timestamps=t)
    np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=TOL[dtype])


@pytest.mark.slow
def test_a_screw_motion_and_its_twist(dtype):
    rng = np.random.default_rng(7)
    xi = np.array([0.3, -0.2, 0.4, 0.5, 1.0, -0.3])  # half the body twist
    t = _irregular(rng, 120, 10.0)
    Q = np.asarray(jdq.exp(t[:, None] * xi)).astype(dtype)
    tq = rng.uniform(0, 10, 40)
    for degree in (1, 2):
        S, tw = dqjax.smooth(Q, filters.Loess(9, degree=degree), timestamps=t, at=tq, twist=True)
        ref = np.asarray(jdq.exp(tq[:, None] * xi))
        sign = np.sign(np.sum(np.asarray(S, np.float64) * ref, axis=-1, keepdims=True))
        np.testing.assert_allclose(np.asarray(S) * sign, ref, atol=TOL[dtype] * 3)
        np.testing.assert_allclose(
            np.asarray(tw), np.broadcast_to(2 * xi, tw.shape), atol=TOL[dtype] * 300
        )


def test_split_twist_is_the_body_velocity(dtype):
    rng = np.random.default_rng(8)
    a = np.array([0.2, 0.1, -0.3])  # quat.exp(t a): angular velocity 2a
    v = np.array([1.0, -0.5, 0.25])  # a straight line at constant speed (world frame)
    t = _irregular(rng, 100, 8.0)
    r = np.asarray(quat.exp(t[:, None] * a))
    Q = np.asarray(jdq.from_rt(r, t[:, None] * v + 1.0)).astype(dtype)
    tq = rng.uniform(0, 8, 30)
    S, tw = dqjax.smooth(Q, filters.Loess(9, space="split"), timestamps=t, at=tq, twist=True)
    R = np.asarray(jdq.to_matrix(jnp.asarray(np.asarray(S, np.float64))))[:, :3, :3]
    np.testing.assert_allclose(np.asarray(tw)[:, :3], np.broadcast_to(2 * a, (30, 3)),
                               atol=TOL[dtype] * 300)  # fmt: skip
    body_v = np.einsum("mji,j->mi", R, v)  # R^T v
    np.testing.assert_allclose(np.asarray(tw)[:, 3:], body_v, atol=TOL[dtype] * 300)


@pytest.mark.slow
def test_batch_default_filter_and_gradients():
    rng = np.random.default_rng(9)
    t = _irregular(rng, 80, 8.0)
    Q = np.stack([curved(rng, 80, noise=0.01), curved(rng, 80, noise=0.02)])
    tq = rng.uniform(0, 8, 12)
    f = filters.Loess(9, bandwidth=0.6, max_window=15)
    both = dqjax.smooth(Q, f, timestamps=t, at=tq)
    assert both.shape == (2, 12, 8)
    for b in range(2):
        one = dqjax.smooth(Q[b], f, timestamps=t, at=tq)
        np.testing.assert_allclose(np.asarray(both[b]), np.asarray(one), atol=1e-12)
    # the default filter's path (Auto chooses, then its Loess is evaluated at tq), on a short
    # grid: the full grid compiles a 51-pose kernel, tested in test_filters and test_blend
    auto = dqjax.smooth(Q, filters.Auto(halfwidths=(1.5, 2.0, 3.0)), timestamps=t, at=tq)
    assert auto.shape == (2, 12, 8) and np.all(np.isfinite(np.asarray(auto)))
    # differentiable in the bandwidth and in the query times, also inside jit
    loss = lambda g, s: jnp.sum(dqjax.smooth(Q[0], g, timestamps=t, at=s) ** 2)
    gf, gs = jax.jit(jax.grad(loss, argnums=(0, 1)))(f, jnp.asarray(tq))
    gb = np.asarray(gf.window.bandwidth)
    assert np.all(np.isfinite(gb)) and np.abs(gb).sum() > 0
    assert np.all(np.isfinite(np.asarray(gs)))


def test_bad_queries_are_named():
    rng = np.random.default_rng(1)
    t = np.arange(40) * 0.1
    Q = curved(rng, 40)
    f = filters.Loess(7)
    with pytest.raises(ValueError, match=r"query 1 \(4.5 s\) lies outside .*extrapolate=True"):
        dqjax.smooth(Q, f, timestamps=t, at=[1.0, 4.5])
    held = dqjax.smooth(Q, f, timestamps=t, at=[1.0, 4.5], extrapolate=True)
    assert np.all(np.isfinite(np.asarray(held)))
    with pytest.raises(ValueError, match="NaN"):
        dqjax.smooth(Q, f, timestamps=t, at=[1.0, np.nan])
    with pytest.raises(ValueError, match="needs the samples' timestamps"):
        dqjax.smooth(Q, f, at=[1.0])
    with pytest.raises(ValueError, match="go with at="):
        dqjax.smooth(Q, f, timestamps=t, twist=True)
    with pytest.raises(ValueError, match="fits a curve in time"):
        dqjax.smooth(Q, filters.PCA(7), timestamps=t, at=[1.0])
    with pytest.raises(ValueError, match="not causal"):
        dqjax.smooth(Q, filters.Loess(7, causal=True), timestamps=t, at=[1.0])


@pytest.mark.slow
@needs_data
def test_a_20_hz_ground_truth_resampled_at_200_hz():
    g = io.read_tum(data_file("euroc/MH_01_easy_groundtruth.tum"))
    t, Q = g.t[2000:6000], g.Q[2000:6000]  # 20 s at 200 Hz
    sub = slice(None, None, 10)  # 20 Hz
    f = filters.Loess(7, degree=2, space="split")
    inner = (t > t[sub][1]) & (t < t[sub][-2])
    S = dqjax.smooth(Q[sub], f, timestamps=t[sub], at=t[inner])
    ang, dist = (np.asarray(x) for x in jdq.distance(S, jnp.asarray(Q[inner])))
    # the 200 Hz truth between the 20 Hz samples, to a millimetre and a tenth of a degree
    assert np.sqrt(np.mean(dist**2)) < 1e-3 and np.degrees(np.sqrt(np.mean(ang**2))) < 0.1
    # the nearest 20 Hz sample, what association by timestamp gives, is far worse
    near = np.abs(t[inner][:, None] - t[sub][None]).argmin(axis=1)
    d_near = np.asarray(jdq.distance(jnp.asarray(Q[sub][near]), jnp.asarray(Q[inner]))[1])
    assert np.sqrt(np.mean(d_near**2)) > 5 * np.sqrt(np.mean(dist**2))


def _screw_oracle(xi, t):
    """The poses ``(M, 4, 4)`` of the screw motion ``exp(t 2 xi)`` (``xi`` half the body
    twist, the convention of ``dualquat.log``), by scipy's matrix exponential."""
    from scipy.linalg import expm

    w, v = 2 * xi[:3], 2 * xi[3:]
    A = np.zeros((4, 4))
    A[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    A[:3, 3] = v
    return np.stack([expm(s * A) for s in t])


BLENDS = (0.0, (0.0, 1.0), (1.0, 0.0), 0.5, 1.0)
LOESS_AT = {
    "dual-1": filters.Loess(9),
    "split-2": filters.Loess(11, degree=2, space="split"),
    "dual-5-19": filters.Loess((5, 19), degree=2),
}
CASES = [("default", None, 1.0)] + [(k, f, b) for k, f in LOESS_AT.items() for b in BLENDS]


# the default and the first Loess in the quick tier, every blend
QUICK_AT = ("dual-1",)


@pytest.mark.parametrize(
    "filt,blend", [tier(*c[1:], quick=c[0] in QUICK_AT, id=f"{c[0]}-{c[2]}") for c in CASES]
)
def test_between_samples_a_block_left_alone_is_the_input_interpolated(dtype, filt, blend):
    """An exact screw motion at 400 uniformly random times in 10 s, queried half-way between
    samples: a block left alone (blend 0, or the default leaving it) is the motion itself
    there (the geodesic between the bracketing samples), not the nearest sample (up to 0.04
    units and 2 degrees off here); a smoothed block is within ten times its error at the
    samples or 1 % of the nearest sample's (a split-space fit of the helix is exact nowhere,
    and where samples are far apart its kernel is widened)."""
    rng = np.random.default_rng(11)
    xi = np.array([0.2, -0.1, 0.15, 0.3, 0.1, -0.2])
    t = np.sort(rng.uniform(0, 10, 400))
    Q = np.asarray(jdq.exp(t[:, None] * xi)).astype(dtype)
    tq = (0.5 * (t[1:] + t[:-1]))[5:-5]
    if filt is None:  # the default chooses its own blend
        c = filters.Auto().choose(Q, t)
        left = (not c.rotation.smoothed, not c.translation.smoothed)
    else:
        filt = filt.replace(blend=np.broadcast_to(np.asarray(blend, dtype), (2,)))
        left = tuple(np.broadcast_to(np.asarray(blend), (2,)) == 0)

    def errors(S, times):  # rotation matrix and translation, each block's largest error
        M = np.asarray(jdq.to_matrix(jnp.asarray(np.asarray(S, np.float64))))
        ref = _screw_oracle(xi, times)
        return np.max(np.abs(M[:, :3, :3] - ref[:, :3, :3])), np.max(
            np.abs(M[:, :3, 3] - ref[:, :3, 3])
        )

    at_queries = errors(dqjax.smooth(Q, filt, timestamps=t, at=tq), tq)
    at_samples = errors(dqjax.smooth(Q, filt, timestamps=t), t)
    nearest = np.abs(t[:, None] - tq[None, :]).argmin(axis=0)
    old = errors(Q[nearest], tq)  # what the nearest sample would give
    for b in range(2):
        smoothed = max(10 * at_samples[b], 0.01 * old[b])
        bound = 10 * TOL[dtype] + (0.0 if left[b] else smoothed)
        assert at_queries[b] <= bound, (b, at_queries, at_samples)


def test_nearby_query_counts_share_one_compiled_program():
    """Queries are padded to the engine's length buckets and cut on the host: six query
    counts of one bucket (101-106 queries, 600 poses, ``Loess(19)``) compile at most two
    programs after the first (none where an earlier test compiled them), and each count's
    poses and twist equal those of its queries asked one at a time (the padding changes
    no query's fit)."""
    Q = curved(np.random.default_rng(31), 600, noise=0.01).astype(np.float32)
    t = np.arange(600) * 0.05
    f = filters.Loess(19)
    names = []

    def listener(event, secs, fun_name=None, **kw):
        if event.endswith("backend_compile_duration"):
            names.append(str(fun_name))

    dqjax.smooth(Q, f, timestamps=t, at=np.linspace(1.0, 28.0, 100), twist=True)
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        outs = [dqjax.smooth(Q, f, timestamps=t, at=np.linspace(1.0, 28.0, m), twist=True)
                for m in range(101, 107)]  # fmt: skip
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert len(names) <= 2, names
    S, V = outs[-1]
    assert S.shape == (106, 8) and V.shape == (106, 6) and isinstance(S, jax.Array)
    tq = np.linspace(1.0, 28.0, 106)
    for k in (0, 57, 105):
        s1, v1 = dqjax.smooth(Q, f, timestamps=t, at=tq[k : k + 1], twist=True)
        np.testing.assert_allclose(np.asarray(S[k]), np.asarray(s1[0]), atol=1e-5)
        np.testing.assert_allclose(np.asarray(V[k]), np.asarray(v1[0]), atol=1e-4)


def _concrete_queries():
    Q = curved(np.random.default_rng(32), 120, noise=0.01).astype(np.float32)
    return Q, np.arange(120) * 0.05, np.linspace(0.5, 5.5, 37), filters.Loess(9)


def test_concrete_queries_inside_the_callers_jit_equal_the_eager_call():
    """Concrete timestamps and queries with poses traced by the caller's ``jit``: the eager
    call's poses (the padding to a length bucket is for concrete calls only)."""
    Q, t, tq, f = _concrete_queries()
    eager = np.asarray(dqjax.smooth(Q, f, timestamps=t, at=tq))
    traced = jax.jit(lambda q: dqjax.smooth(q, f, timestamps=t, at=tq))(Q)
    assert traced.shape == (37, 8)
    np.testing.assert_allclose(np.asarray(traced), eager, atol=1e-5)


@pytest.mark.slow
def test_concrete_queries_under_grad_give_a_finite_gradient():
    """The same under ``grad``: a finite, non-zero gradient with respect to the poses."""
    Q, t, tq, f = _concrete_queries()
    g = jax.grad(lambda q: jnp.sum(dqjax.smooth(q, f, timestamps=t, at=tq)[:, 4:] ** 2))(Q)
    assert np.isfinite(np.asarray(g)).all() and np.abs(np.asarray(g)).max() > 0
