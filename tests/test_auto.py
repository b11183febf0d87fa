"""The default filter's data-only choice (:class:`dqjax.filters.Auto`): its predicted
one-frame RPE against what the fit does (measured with the ground truth by a plain loop), the
cases it must leave alone (an exact motion, sparse irregular samples), dropped samples, a
batch, the rotation's stronger evidence, and bad settings."""

from __future__ import annotations

import re

import jax
import numpy as np
import pytest

import dqjax
from dqjax import filters, metrics
from dqjax.chooser import risk
from tests.jitted import jdq
from tests.oracles import rpe_oracle
from tests.trajectories import curved, geodesic

STEP = 0.05  # seconds: 20 Hz
SIGMA = np.array([0.002] * 3 + [0.01] * 3)  # tangent noise (rotation, translation)


def _noisy(rng, truth, shared: bool):
    """``truth`` with white tangent noise, or noise that each pose shares with its two
    neighbours before it (a moving average: the increments' noise is then uncorrelated at
    lag one, and the poses' noise is not white)."""
    n = len(truth)
    w = rng.normal(size=(n + 2, 6)) * SIGMA
    e = (w[2:] + w[1:-1] + w[:-2]) / np.sqrt(3) if shared else w[2:]
    return np.asarray(jdq.mul(truth, jdq.exp(e)))


def _measured(noisy, truth, t, degree, bandwidth, dtype):
    """The one-frame RPE ratios (rotation, translation) of a linear (no robust steps)
    split-space Loess, by the plain-loop oracle."""
    f = filters.Loess(3, degree=degree, space="split", bandwidth=bandwidth, max_window=49,
                      iters=0, dtype=dtype)  # fmt: skip
    S = np.asarray(dqjax.smooth(noisy.astype(dtype), f, timestamps=t), np.float64)
    i = np.arange(len(t) - 1)
    a0, t0 = rpe_oracle(noisy, truth, i, i + 1)
    a1, t1 = rpe_oracle(S, truth, i, i + 1)
    return np.sqrt(a1 / a0), np.sqrt(t1 / t0)


@pytest.mark.parametrize("shared", [False, pytest.param(True, marks=pytest.mark.slow)],
                         ids=["white", "shared"])  # fmt: skip
def test_predicted_rpe_is_what_the_fit_does(dtype, shared):
    """Each candidate's predicted one-frame RPE ratio (from the data alone) against the
    ratio the fit gives, measured with the ground truth: within 0.1 where the fit keeps at
    least a seventh of the error (below that the prediction only says "small"), on white
    noise and on noise shared by neighbours."""
    rng = np.random.default_rng(3)
    n = 2000
    truth = curved(rng, n, noise=0.0, speed=0.01)
    noisy = _noisy(rng, truth, shared)
    t = np.arange(n) * STEP
    c = filters.Auto().choose(noisy.astype(dtype), t)
    checked = 0
    for b, blk in enumerate((c.rotation, c.translation)):
        for deg, bw, pred in zip(blk.degrees, blk.bandwidths, blk.scores, strict=True):
            if round(bw / STEP) not in (3, 6, 12):
                continue
            meas = _measured(noisy, truth, t, int(deg), float(bw), dtype)[b]
            if meas > 1 / 7:
                assert abs(pred - meas) < 0.1, (b, deg, bw / STEP, pred, meas)
                checked += 1
            else:
                assert pred < 0.25, (b, deg, bw / STEP, pred, meas)
    assert checked >= 6
    # the choice applied: both blocks smoothed, the RPE well down
    assert c.rotation.smoothed and c.translation.smoothed, str(c)
    out = np.asarray(dqjax.smooth(noisy.astype(dtype), timestamps=t), np.float64)
    i = np.arange(n - 1)
    (a0, t0), (a1, t1) = rpe_oracle(noisy, truth, i, i + 1), rpe_oracle(out, truth, i, i + 1)
    assert a1 < 0.25 * a0 and t1 < 0.25 * t0


def test_exact_motion_is_left_alone_and_noise_is_smoothed(dtype):
    """A screw motion sampled exactly has no noise: both blocks are left as they are (the
    output is the input). Strong white noise on a slow motion: both are smoothed, the error
    drops, and the choice is a Loess that reproduces the output."""
    n = 120
    Q = np.asarray(jdq.exp(np.arange(n)[:, None] * np.array([0.02, 0.01, 0, 0.05, 0, 0.01])))
    Q = Q.astype(dtype)
    t = np.arange(n) * STEP
    c = filters.Auto().choose(Q, t)
    assert not c.rotation.smoothed and not c.translation.smoothed, str(c)
    np.testing.assert_array_equal(np.asarray(dqjax.smooth(Q, timestamps=t)), Q)
    rng = np.random.default_rng(7)
    truth = curved(rng, n, noise=0.0, speed=0.01)
    noisy = np.asarray(jdq.mul(truth, jdq.exp(0.03 * rng.normal(size=(n, 6))))).astype(dtype)
    c = filters.Auto().choose(noisy, t)
    assert c.rotation.smoothed and c.translation.smoothed, str(c)
    assert "smoothed, degree" in str(c) and "predicted one-frame RPE" in str(c)
    out = dqjax.smooth(noisy, timestamps=t)
    e0, e1 = metrics.rmse(noisy, truth), metrics.rmse(out, truth)
    assert float(e1.rotation) < 0.6 * float(e0.rotation)
    assert float(e1.translation) < 0.6 * float(e0.translation)
    again = dqjax.smooth(noisy, c.filter, timestamps=t)
    tol = 1e-5 if dtype == np.float32 else 1e-9
    np.testing.assert_allclose(np.asarray(again), np.asarray(out), atol=tol)
    with pytest.raises(ValueError, match="cannot run inside jit"):
        jax.jit(lambda q: dqjax.smooth(q))(noisy)


def test_sparse_irregular_samples_are_left_alone(dtype):
    """Keyframes 0.1-2.1 s apart (steps that are no whole number of the median step): the
    data cannot support a fit, whatever the noise; the output is the input."""
    rng = np.random.default_rng(4)
    n = 190
    t = np.concatenate([[0.0], np.cumsum(rng.choice(np.arange(2, 43) * 0.05, n - 1))])
    truth = curved(rng, n, noise=0.0, speed=0.05)
    noisy = _noisy(rng, truth, False).astype(dtype)
    c = filters.Auto().choose(noisy, t)
    for blk in (c.rotation, c.translation):
        assert not blk.smoothed and "too few evenly spaced samples" in blk.reason, str(c)
    np.testing.assert_array_equal(np.asarray(dqjax.smooth(noisy, timestamps=t)), noisy)


def test_dropped_samples_keep_the_grid(dtype):
    """A 20 Hz stream with 30 % of its samples dropped is a grid with missing samples: the
    choice still smooths both blocks, and the one-frame RPE of what is left drops."""
    rng = np.random.default_rng(5)
    n = 1500
    truth = curved(rng, n, noise=0.0, speed=0.01)
    noisy = _noisy(rng, truth, False)
    t = np.arange(n) * STEP
    keep = np.sort(rng.choice(n, int(0.7 * n), replace=False))
    Q, T = noisy[keep].astype(dtype), t[keep]
    c = filters.Auto().choose(Q, T)
    assert c.rotation.smoothed and c.translation.smoothed, str(c)
    out = np.asarray(dqjax.smooth(Q, timestamps=T), np.float64)
    i = np.arange(len(keep) - 1)
    (a0, t0) = rpe_oracle(noisy[keep], truth[keep], i, i + 1)
    (a1, t1) = rpe_oracle(out, truth[keep], i, i + 1)
    assert a1 < 0.3 * a0 and t1 < 0.3 * t0


def test_a_camera_clock_that_jitters_is_read_as_even(dtype):
    """A 30 Hz camera without a hardware trigger: every step 0.8-1.25x the median (a third
    more than 10 % off) and a few dropped frames. The choice reads it as an even clock,
    smooths the translation and takes most of its one-frame error off (measured with the
    truth at the jittered times by the plain-loop oracle)."""
    rng = np.random.default_rng(12)
    n = 1500
    dt = (1 / 30) * rng.uniform(0.8, 1.25, n - 1)
    dt[rng.choice(n - 1, 20, replace=False)] *= 2  # dropped frames
    t = np.concatenate([[0.0], np.cumsum(dt)])
    truth = np.asarray(jdq.exp(np.stack([0.3 * np.sin(t), 0.2 * t, 0.1 * np.cos(t),
                                        np.sin(t), 0.5 * t, 0.2 * np.cos(2 * t)], 1)))  # fmt: skip
    noisy = np.asarray(jdq.mul(truth, jdq.exp(rng.normal(size=(n, 6)) * SIGMA))).astype(dtype)
    c = filters.Auto().choose(noisy, t)
    assert c.translation.smoothed, str(c)
    out = np.asarray(dqjax.smooth(noisy, timestamps=t), np.float64)
    i = np.arange(n - 1)
    t0 = rpe_oracle(noisy.astype(np.float64), truth, i, i + 1)[1]
    t1 = rpe_oracle(out, truth, i, i + 1)[1]
    assert t1 < 0.5 * t0, (t1, t0)


def test_rotation_that_vibrates_is_left_alone(dtype, monkeypatch):
    """True vibration (a rotation of a few hundredths of a radian that turns over every six
    samples, as a platform's at the sampling rate) under a little white estimation noise:
    to second-order statistics it is noise, and the fit predicts a large gain, but its
    statistics fit no noise model beside a smooth motion, and its "noise" carries over from
    one step to the next: each alone leaves the rotation alone, and says why. Smoothed all
    the same (both checks off), its one-frame rotation error, measured with the truth by the
    plain-loop oracle, is several times the raw."""
    rng = np.random.default_rng(14)
    n = 1500
    t = np.arange(n) * STEP
    i = np.arange(n)
    amp = 0.01 * (1 + 0.5 * np.sin(2 * np.pi * i / 300))
    vib = np.zeros((n, 6))
    vib[:, 0] = amp * np.sin(2 * np.pi * i / 6 + 1.0)
    vib[:, 1] = amp * np.cos(2 * np.pi * i / 7.8)
    truth = np.asarray(jdq.mul(curved(rng, n, noise=0.0, speed=0.01), jdq.exp(vib)))
    e = rng.normal(size=(n, 6)) * np.array([0.0005] * 3 + [0.01] * 3)
    noisy = np.asarray(jdq.mul(truth, jdq.exp(e)))
    c = filters.Auto().choose(noisy.astype(dtype), t)
    assert not c.rotation.smoothed and "fit no noise" in c.rotation.reason, str(c)
    assert c.translation.smoothed, str(c)
    monkeypatch.setattr(risk, "MISFIT", (np.inf, np.inf))  # each guard alone holds
    c = filters.Auto().choose(noisy.astype(dtype), t)
    assert not c.rotation.smoothed and "correlated from one step" in c.rotation.reason, str(c)
    ungated = filters.Auto(max_lag1=None).choose(noisy.astype(dtype), t)
    assert ungated.rotation.smoothed, str(ungated)
    S = np.asarray(dqjax.smooth(noisy.astype(dtype), ungated.filter, timestamps=t), np.float64)
    j = np.arange(n - 1)
    assert rpe_oracle(S, truth, j, j + 1)[0] > 4 * rpe_oracle(noisy, truth, j, j + 1)[0]


def test_motion_that_oscillates_at_the_kernels_scale_is_left_alone(dtype, monkeypatch):
    """A position that sways at up to 1 Hz, sampled at 10 Hz (a gait's bounce, a platform's
    sway: periods of 10 to 200 samples) under a little estimation noise: the increments'
    statistics fit no noise model beside a smooth motion, so the default leaves both blocks
    as they are and says why. Without that check (``risk.MISFIT`` out of reach), the fit
    reads the sway as noise and its one-frame translation error, measured with the truth
    by the plain-loop oracle, is several times the raw."""
    rng = np.random.default_rng(21)
    n, step = 1500, 0.1
    t = np.arange(n) * step
    f = rng.uniform(0.05, 1.0, (12, 3))
    ph = rng.uniform(0, 2 * np.pi, (12, 3))
    p = np.sum(0.3 / (1 + 5 * f) * np.sin(2 * np.pi * f * t[:, None, None] + ph), 1)
    r = np.asarray(jdq.exp(np.concatenate([0.2 * np.sin(0.3 * t)[:, None] * np.array([1, 0.5, 0.2]),
                                          np.zeros((n, 3))], 1)))[:, :4]  # fmt: skip
    truth = np.asarray(jdq.from_rt(r, p))
    noisy = np.asarray(jdq.from_rt(r, p + 0.004 * rng.normal(size=(n, 3)))).astype(dtype)
    c = filters.Auto().choose(noisy, t)
    assert not c.translation.smoothed and "fit no noise" in c.translation.reason, str(c)
    np.testing.assert_array_equal(np.asarray(dqjax.smooth(noisy, timestamps=t)), noisy)
    monkeypatch.setattr(risk, "MISFIT", (np.inf, np.inf))
    ungated = filters.Auto(min_rate=None).choose(noisy, t)  # 10 Hz: chosen at any rate
    assert ungated.translation.smoothed, str(ungated)
    S = np.asarray(dqjax.smooth(noisy, ungated.filter, timestamps=t), np.float64)
    j = np.arange(n - 1)
    raw = rpe_oracle(noisy.astype(np.float64), truth, j, j + 1)[1]
    assert rpe_oracle(S, truth, j, j + 1)[1] > 4 * raw


def test_a_batch_is_chosen_as_each_trajectory_alone(dtype):
    """Trajectories of a batch, with their own time steps: the same choices and output as
    each alone (one an exact motion, left as it is)."""
    rng = np.random.default_rng(11)
    n = 150
    t = np.arange(n) * STEP
    exact = np.asarray(jdq.exp(np.arange(n)[:, None] * np.array([0.02, 0.01, 0, 0.05, 0, 0.01])))
    Qs = [_noisy(rng, curved(rng, n, noise=0.0, speed=0.01), k == 1) for k in range(3)] + [exact]
    Qs = [q.astype(dtype) for q in Qs]
    ts = [t, 1.25 * t, 0.5 * t, t]  # 20, 16 and 40 Hz: each chosen for
    alone = [filters.Auto().choose_and_smooth(q, s) for q, s in zip(Qs, ts, strict=True)]
    out, choices = filters.Auto().choose_and_smooth(np.stack(Qs), np.stack(ts))
    assert [str(c) for c in choices] == [str(c) for _, c in alone]
    assert not choices[3].translation.smoothed and choices[0].translation.smoothed
    for b, (o, _) in enumerate(alone):
        np.testing.assert_array_equal(np.asarray(out[b]), np.asarray(o))


def test_a_batch_runs_one_engine_call_per_distinct_choice(dtype, monkeypatch):
    """Trajectories that get the same choice are smoothed in one engine call (three copies
    of one noisy run), one left alone in none; each output is that trajectory smoothed
    alone."""
    from dqjax.engine import blocks

    rng = np.random.default_rng(12)
    n = 150
    t = np.arange(n) * STEP
    exact = np.asarray(jdq.exp(np.arange(n)[:, None] * np.array([0.02, 0.01, 0, 0.05, 0, 0.01])))
    noisy = _noisy(rng, curved(rng, n, noise=0.0, speed=0.01), False)
    Qs = np.stack([noisy, noisy, exact, noisy]).astype(dtype)
    alone = [filters.Auto().choose_and_smooth(q, t) for q in Qs]
    calls = []
    run = blocks.run
    monkeypatch.setattr(blocks, "run", lambda *a, **k: calls.append(a[0].shape) or run(*a, **k))
    out, choices = filters.Auto().choose_and_smooth(Qs, np.stack([t] * 4))
    assert calls == [(3, n, 8)], calls  # the three copies together; the exact one left alone
    assert choices[0].translation.smoothed and choices[2].unchanged
    for b, (o, _) in enumerate(alone):
        np.testing.assert_array_equal(np.asarray(out[b]), np.asarray(o))


def test_rotation_needs_the_stronger_evidence(dtype):
    """A fast-turning rotation under a little noise: smoothing is predicted to keep more
    than half of its one-frame error, so the default leaves it (rotation needs a predicted
    gain of a half) and a lower ``gain`` smooths it."""
    rng = np.random.default_rng(8)
    n = 1500
    truth = curved(rng, n, noise=0.0, speed=0.2)
    e = rng.normal(size=(n, 6)) * np.array([0.002] * 3 + [0.01] * 3)
    noisy = np.asarray(jdq.mul(truth, jdq.exp(e))).astype(dtype)
    t = np.arange(n) * STEP
    c = filters.Auto().choose(noisy, t)
    best = float(np.nanmin(c.rotation.scores))
    assert 0.5 < best < 0.95, str(c)
    assert not c.rotation.smoothed and c.translation.smoothed, str(c)
    c2 = filters.Auto(gain=(0.0, 0.01)).choose(noisy, t)
    assert c2.rotation.smoothed, str(c2)


@pytest.mark.parametrize(
    "kw, msg",
    [
        (dict(halfwidths=(1.0, 2.0)), "halfwidths must be increasing numbers above 1"),
        (dict(halfwidths=(3.0, 2.0)), "halfwidths must be increasing"),
        (dict(degrees=(2, 2)), "degrees must be distinct"),
        (dict(degrees=(3,)), "degree"),
        (dict(gain=(1.0, 0.0)), "gain must be within"),
        (dict(max_lag1=(2.0, None)), "max_lag1 must be a correlation"),
        (dict(min_rate=0.0), "min_rate must be a rate in Hz above 0"),
        (dict(min_rate="15"), "min_rate must be a rate in Hz above 0"),
    ],
)
def test_bad_settings_are_refused(kw, msg):
    with pytest.raises(ValueError, match=msg):
        filters.Auto(**kw)


def test_a_sequence_sampled_below_the_checked_rates_is_left_alone_and_said(dtype):
    """Below ``min_rate`` (15 Hz) a timed sequence is left as it is, the choice's reason and
    a warning say why and what to do; the same poses at 20 Hz, or without timestamps, or
    with ``min_rate=None``, are chosen for as before (the strong noise of the test above:
    smoothed). In a batch, only the slow trajectory is left alone."""
    n = 120
    rng = np.random.default_rng(7)
    truth = curved(rng, n, noise=0.0, speed=0.01)
    noisy = np.asarray(jdq.mul(truth, jdq.exp(0.03 * rng.normal(size=(n, 6))))).astype(dtype)
    slow = np.arange(n) * 0.2  # 5 Hz
    with pytest.warns(UserWarning, match=r"left it as it is: sampled at 5 Hz, below the 15 Hz"):
        c = filters.Auto().choose(noisy, slow)
    assert c.unchanged and "below the 15 Hz" in c.translation.reason, str(c)
    assert np.isfinite(c.translation.scores).any()  # the evidence is still there to read
    with pytest.warns(UserWarning, match=r"Auto\(min_rate=None\)"):
        out = dqjax.smooth(noisy, timestamps=slow)
    np.testing.assert_array_equal(np.asarray(out), noisy)
    for chosen in (filters.Auto().choose(noisy, np.arange(n) * STEP),
                   filters.Auto().choose(noisy),
                   filters.Auto(min_rate=None).choose(noisy, slow),
                   filters.Auto(min_rate=4.0).choose(noisy, slow)):  # fmt: skip
        assert chosen.translation.smoothed, str(chosen)
    both = np.stack([noisy, noisy])
    times = np.stack([np.arange(n) * STEP, slow])
    with pytest.warns(UserWarning, match="1 of its 2 trajectories"):
        cs = filters.Auto().choose(both, times)
    assert cs[0].translation.smoothed and cs[1].unchanged


def test_too_few_poses_are_refused():
    Q = np.asarray(jdq.exp(np.zeros((6, 6))))
    with pytest.raises(ValueError, match="too few to choose"):
        filters.Auto().choose(Q, np.arange(6) * STEP)


@pytest.mark.parametrize("h, degree", [(4.0, 1), (6.0, 2)])
def test_leave_one_out_fit_with_missing_samples_is_weighted_least_squares(dtype, h, degree):
    """The white-noise branch's leave-one-out fit of gridded poses with missing samples,
    against weighted least squares written as a plain loop."""
    from dqjax.chooser import risk

    rng = np.random.default_rng(0)
    size = 60
    X = rng.normal(size=(size, 3)).astype(dtype).astype(np.float64)
    M = (rng.uniform(size=size) > 0.3).astype(np.float64)
    fit, good = risk._local_fit(X, M, h, degree)
    J = int(np.ceil(h)) - 1
    checked = 0
    for i in range(size):
        js = [j for j in range(-J, J + 1) if j and 0 <= i + j < size and M[i + j] > 0]
        if len(js) <= degree + 1:
            continue
        w = np.sqrt([(1 - abs(j / h) ** 3) ** 3 for j in js])
        A = np.stack([np.asarray(js, np.float64) ** p for p in range(degree + 1)], 1)
        beta = np.linalg.lstsq(A * w[:, None], X[[i + j for j in js]] * w[:, None], rcond=None)[0]
        assert good[i]
        np.testing.assert_allclose(fit[i], beta[0], atol=1e-9)
        checked += 1
    assert checked > size // 2


def test_a_long_sequence_is_read_in_stretches(dtype, monkeypatch):
    """Past ``SAMPLED`` poses the choice reads ``STRETCHES`` stretches spread evenly over the
    sequence, and only those are brought to the host: its evidence is exactly that of the
    stretches given as one trajectory whose timestamps break between them, and on a
    stationary sequence it chooses what the whole sequence's evidence chooses (or a
    candidate as good by it)."""
    from dqjax.chooser import stretches
    from dqjax.filters import auto

    rng = np.random.default_rng(11)
    n = 12_000
    truth = geodesic(n, [0.004, 0.002, 0.001, 0.02, 0.01, 0.0])  # a helix: stationary
    noisy = _noisy(rng, truth, True).astype(dtype)
    t = STEP * np.arange(n)
    whole = filters.Auto().choose(noisy, t)
    monkeypatch.setattr(stretches, "SAMPLED", 4096)
    fetched = []
    host = auto._host
    monkeypatch.setattr(auto, "_host", lambda Q, idx: fetched.append(idx) or host(Q, idx))
    part = filters.Auto().choose(noisy, t)
    (idx,) = fetched
    starts = np.flatnonzero(np.diff(idx) != 1) + 1
    assert len(idx) == 4096 and len(starts) == stretches.STRETCHES - 1
    assert idx[0] == 0 and idx[-1] == n - 1 and (np.diff(idx) >= 1).all()
    steps = np.diff(t[idx])
    steps[starts - 1] = 0.5 * STEP  # between stretches a half step: no whole step, a break
    joined = np.concatenate([[0.0], np.cumsum(steps)])
    oracle = filters.Auto().choose(noisy[idx], joined)
    for a, b, c in zip((part.rotation, part.translation), (oracle.rotation, oracle.translation),
                       (whole.rotation, whole.translation), strict=True):  # fmt: skip
        np.testing.assert_allclose(a.scores, b.scores, rtol=1e-9, atol=1e-12)
        # the stretches choose what the whole sequence would, or a candidate as good by its
        # evidence: within a standard error of its best (the choice is the best of the
        # highest degree within one) and 0.02 (the risk is flat near its least)
        assert a.smoothed == c.smoothed
        k = np.flatnonzero((c.degrees == a.degree) & np.isclose(c.bandwidths, a.bandwidth))
        best = int(np.nanargmin(c.scores))
        assert c.scores[k[0]] <= c.scores[best] + c.se[best] + 0.02, (a, c)
        np.testing.assert_allclose(a.scores, c.scores, atol=0.1)


def test_evidence_without_a_standard_error_leaves_the_block_alone():
    """Where no part of the sequence on its own can score the best candidate (its standard
    error is ``nan``), the decision leaves the block alone and says why, whatever the
    prediction; it never smooths on a comparison with ``nan``."""
    from dqjax.chooser import decide

    cands = [(1, 4.0), (2, 8.0)]
    ev = risk.Evidence(cands, np.array([0.3, 0.2]), np.array([0.05, np.nan]), False,
                       np.full(2, np.nan), 0.01, "", 0.0)  # fmt: skip
    b = decide.decide(ev, 0.05, 0.01)
    assert not b.smoothed and "its standard error unknown" in b.reason
    ev = ev._replace(se=np.array([0.05, 0.04]))
    assert decide.decide(ev, 0.05, 0.01).smoothed  # the same evidence with its error: smoothed


@pytest.mark.parametrize("lag", [0, pytest.param(2, marks=pytest.mark.slow)])
def test_predicted_rpe_of_a_fixed_lag_stream_is_what_it_does(dtype, lag):
    """``choose(lag=)``: each candidate scored as a fixed-lag stream runs it (the fit sees
    ``lag`` samples after its centre) against the ratio that stream gives, measured with
    the ground truth; within 0.1 as in the batch test."""
    from dqjax.online import Stream

    rng = np.random.default_rng(4)
    n = 1200
    truth = curved(rng, n, noise=0.0, speed=0.01)
    noisy = _noisy(rng, truth, False).astype(dtype)
    t = (np.arange(n) * STEP).astype(dtype)
    c = filters.Auto().choose(noisy, t, lag=lag)
    batch = filters.Auto().choose(noisy, t)
    i = np.arange(n - 1)
    a0, t0 = rpe_oracle(noisy, truth, i, i + 1)
    checked = 0
    for deg, bw, pred in zip(c.translation.degrees, c.translation.bandwidths,
                             c.translation.scores, strict=True):  # fmt: skip
        if round(bw / STEP) not in (3, 6) or (lag == 0 and deg == 2):
            continue
        f = filters.Loess(3, degree=int(deg), space="split", bandwidth=float(bw), max_window=25,
                          iters=0, dtype=dtype)  # fmt: skip
        stream = Stream(f, lag=lag)
        state, out = jax.jit(stream.push_many)(stream.init(dtype), t, noisy)
        S = np.zeros_like(noisy)
        r = np.asarray(out.ready)
        S[np.asarray(out.index)[r]] = np.asarray(out.q)[r]
        o = jax.jit(stream.flush)(state)
        S[np.asarray(o.index)[np.asarray(o.ready)]] = np.asarray(o.q)[np.asarray(o.ready)]
        meas = np.sqrt(rpe_oracle(S.astype(np.float64), truth, i, i + 1)[1] / t0)
        assert abs(pred - meas) < 0.1, (deg, bw / STEP, pred, meas)
        checked += 1
    assert checked >= 2
    # a shorter lag can only see less: its best predicted ratio is no better than the batch's
    assert np.nanmin(c.translation.scores) >= np.nanmin(batch.translation.scores) - 1e-9
    del a0


def test_the_default_stream_warms_up_then_smooths(dtype):
    """``Stream(lag=)``: the first ``WARMUP`` poses out unchanged as they arrive, every
    pose out exactly once, and the one-frame RPE well down on white noise; an exact motion
    comes out as it went in."""
    from dqjax import online

    rng = np.random.default_rng(5)
    n = 700
    truth = curved(rng, n, noise=0.0, speed=0.01)
    noisy = _noisy(rng, truth, False).astype(dtype)
    t = (np.arange(n) * STEP).astype(dtype)
    s = online.Stream(lag=4)
    state = s.init(dtype)
    seen = {}
    for j in range(0, n, 50):  # pushes of 50 and of one
        if j == 100:
            for k in range(100, 150):
                state, o = s.push(state, t[k], noisy[k])
                for i, q in zip(o.index[o.ready], o.q[o.ready], strict=True):
                    seen[int(i)] = (k, q)
            continue
        state, o = s.push_many(state, t[j : j + 50], noisy[j : j + 50])
        for i, q in zip(o.index[o.ready], o.q[o.ready], strict=True):
            assert int(i) not in seen
            seen[int(i)] = (j, q)
    o = s.flush(state)
    for i, q in zip(o.index[o.ready], o.q[o.ready], strict=True):
        seen[int(i)] = (n, q)
    assert sorted(seen) == list(range(n))
    for i in range(online.WARMUP):
        np.testing.assert_array_equal(seen[i][1], noisy[i])
    assert seen[120][0] == 120  # pushed one at a time: out on arrival during the warm-up
    S = np.stack([seen[i][1] for i in range(n)]).astype(np.float64)
    i = np.arange(n - 1)
    assert rpe_oracle(S, truth, i, i + 1)[1] < 0.5 * rpe_oracle(noisy, truth, i, i + 1)[1]
    exact = truth.astype(dtype)
    out = online.Stream(None, lag=2).push_many(online.Stream(None, lag=2).init(dtype), t, exact)[1]
    r = out.ready
    np.testing.assert_allclose(out.q[r], exact[out.index[r]], atol=10 * np.finfo(dtype).eps)


def test_the_default_streams_warm_up_ends_after_ten_seconds_where_that_is_sooner():
    """At 5 Hz the warm-up ends after 10 s (51 poses, not 128): those pass through on
    arrival, the next waits for its lag; at 1 Hz it takes its least, 32 poses. (Below 15 Hz
    the choice then leaves the stream as it is, and says so.)"""
    from dqjax import online

    rng = np.random.default_rng(7)
    noisy = _noisy(rng, curved(rng, 120, noise=0.0, speed=0.05), False).astype(np.float32)
    for step, first in ((0.2, 51), (1.0, online.default.WARMUP_MIN)):
        t = (np.arange(120) * step).astype(np.float32)
        s = online.Stream(lag=4)
        state, on_arrival = s.init(np.float32), []
        with pytest.warns(UserWarning, match="below the 15 Hz"):  # then left as they are
            for k in range(120):
                state, o = s.push(state, t[k], noisy[k])
                if o.ready.any() and int(o.index[o.ready][-1]) == k:
                    on_arrival.append(k)
        assert on_arrival == list(range(first)), (step, on_arrival[-3:])
        assert state.first == first


def test_the_default_stream_at_lag_zero_passes_poses_through(dtype):
    """At a lag of 0 the default's fits would extrapolate (``dqjax.online.default``): every
    pose out on arrival, as it came in, past the warm-up too."""
    from dqjax import online

    rng = np.random.default_rng(6)
    noisy = _noisy(rng, curved(rng, 300, noise=0.0, speed=0.01), False).astype(dtype)
    t = (np.arange(300) * STEP).astype(dtype)
    s = online.Stream(None, lag=0)
    state, out = s.push_many(s.init(dtype), t, noisy)
    assert out.ready.all() and list(out.index) == list(range(300))
    np.testing.assert_array_equal(out.q, noisy)
    assert not s.flush(state).ready.any()


def test_the_choice_says_its_units_and_when_the_evidence_is_weak():
    """The summary's bandwidths carry their unit (seconds with timestamps, samples without);
    a best prediction whose standard error is a quarter of the raw or more is weak evidence:
    "not enough evidence" where the block is left alone, the bound it smoothed on where it is
    smoothed, not a ratio of 0.00 that looks like a promise."""
    from dqjax.chooser import decide

    cands = [(1, 4.0), (2, 8.0)]
    ev = risk.Evidence(cands, np.array([0.3, 0.001]), np.array([0.05, 0.53]), False,
                       np.full(2, np.nan), 0.01, "", 0.0)  # fmt: skip
    b = decide.decide(ev, 0.05, 0.01)  # smoothed on its bound, 0.53
    assert b.smoothed and b.reason.startswith("weak evidence: predicted one-frame RPE at most "
                                              "0.53 of the raw"), b.reason  # fmt: skip
    b = decide.decide(ev._replace(ratios=np.array([1.3, 0.7])), 0.05, 0.01)
    assert not b.smoothed and b.reason.startswith("not enough evidence"), b.reason
    ev = ev._replace(se=np.array([0.05, 0.1]), ratios=np.array([1.3, 0.95]))
    assert "not below 0.99" in decide.decide(ev, 0.05, 0.01).reason  # a confident "no gain"
    Q = curved(np.random.default_rng(5), 300, noise=0.01)
    said = str(filters.Auto().choose(Q, np.arange(300) * 0.05))
    assert len(re.findall(r"smoothed, degree \d, bandwidth [0-9.]+ s \(", said)) == 2, said
    said = str(filters.Auto().choose(Q))
    assert len(re.findall(r"bandwidth [0-9.]+ samples \(", said)) == 2, said
