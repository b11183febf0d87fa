"""Fleets: padded batches of trajectories of different lengths (``smooth(..., lengths=)``,
``dqjax.smooth_many``), each trajectory against the oracle of its own ``smooth`` call on its
poses alone (a plain loop over the trajectories), for every filter of the registry and the
default, concrete, under ``jit``, ``vmap`` and ``grad``."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import filters
from tests.registry import ENTRIES
from tests.trajectories import curved

TOL = {np.float32: 1e-5, np.float64: 1e-10}
LENGTHS = (23, 40, 30)


def _fleet(dtype, lengths=LENGTHS, pad="nan", seed=0, rate=20.0, noise=0.005):
    """Trajectories of ``lengths`` poses at jittering clocks of their own, and the padded
    batch of them: ``(singles, Q, t)``; the padding is ``pad`` (NaN, zeros, the last pose)."""
    rng = np.random.default_rng(seed)
    N = max(lengths)
    Q = np.zeros((len(lengths), N, 8), dtype)
    t = np.zeros((len(lengths), N))
    singles = []
    for b, n in enumerate(lengths):
        q = curved(rng, n, noise=noise).astype(dtype)
        tt = 100.0 * b + np.cumsum(rng.uniform(0.9, 1.1, n) / (rate * (1 + 0.1 * b)))
        Q[b, :n], t[b, :n] = q, tt
        if pad == "nan":
            Q[b, n:], t[b, n:] = np.nan, np.nan
        elif pad == "last":
            Q[b, n:], t[b, n:] = q[-1], tt[-1]
        singles.append((q, tt))
    return singles, Q, t


def _check(out, Q, lengths):
    """The padded result as NumPy, its shape and padding checked (as it went in)."""
    out = np.asarray(out)
    assert out.shape == Q.shape and out.dtype == Q.dtype
    for b, n in enumerate(lengths):
        assert np.array_equal(out[b, n:], Q[b, n:], equal_nan=True), "padding changed"
    return out


def _singles(filt, singles):
    return [np.asarray(dqjax.smooth(q, filt, timestamps=tt)) for q, tt in singles]


QUICK = [e for e in ENTRIES if e.name in ("loess-dual",)]
SLOW = [pytest.param(e, marks=pytest.mark.slow) for e in ENTRIES if e not in QUICK]


@pytest.mark.parametrize("entry", QUICK + SLOW, ids=repr)
def test_each_trajectory_of_a_padded_batch_is_its_own_smooth(entry):
    """Every filter of the registry (window 7; for the quick three also the options of
    their first oracle-checked configuration: the dual scale, a causal window, the Kalman
    smoother): each trajectory of the padded batch equals its own ``smooth`` within 1e-10,
    its padding (NaN) as it went in. In float64 only: the padding is a matter of shapes and
    masks, the same in either dtype (``test_jit_and_vmap_of_a_padded_batch`` runs both)."""
    dtype = np.float64
    singles, Q, t = _fleet(dtype)
    for opts in ({},) + (entry.options[:1] if entry in QUICK else ()):
        f = entry.build(7, **opts)
        out = _check(dqjax.smooth(Q, f, timestamps=t, lengths=LENGTHS), Q, LENGTHS)
        for b, ref in enumerate(_singles(f, singles)):
            err = np.abs(out[b, : LENGTHS[b]] - ref).max()
            assert err <= TOL[dtype], (entry, opts, b, err)


@pytest.mark.slow
def test_a_window_in_samples_keeps_each_trajectorys_own_clock(dtype):
    """A batch of equal lengths at 20 and 30 Hz: a window in samples (``Loess(9)``,
    ``Kalman``) takes each trajectory's own median step, so each equals its own call (the
    batch's median step before would have widened one kernel and narrowed the other)."""
    rng = np.random.default_rng(3)
    qs = [curved(rng, 60, noise=0.01).astype(dtype) for _ in range(2)]
    ts = [np.arange(60) / 20.0, 5.0 + np.arange(60) / 30.0]
    for f in (filters.Loess(9), filters.Kalman(rts=True)):
        out = np.asarray(dqjax.smooth(np.stack(qs), f, timestamps=np.stack(ts)))
        for b in range(2):
            ref = np.asarray(dqjax.smooth(qs[b], f, timestamps=ts[b]))
            assert np.abs(out[b] - ref).max() <= TOL[dtype], (f, b)


@pytest.mark.parametrize("pad", [pytest.param("zeros", marks=pytest.mark.slow), "last"])
def test_the_padding_value_never_reaches_a_valid_pose(pad):
    """NaN, zeros or copies of the last pose as padding: the same valid output, bit for bit,
    for a bandwidth in seconds and a window in samples."""
    _, Qn, tn = _fleet(np.float32, pad="nan")
    _, Qp, tp = _fleet(np.float32, pad=pad)
    for f in (filters.Loess(bandwidth=0.2, max_window=9), filters.IRLS(7, iters=3)):
        a = np.asarray(dqjax.smooth(Qn, f, timestamps=tn, lengths=LENGTHS))
        b = np.asarray(dqjax.smooth(Qp, f, timestamps=tp, lengths=LENGTHS))
        for k, n in enumerate(LENGTHS):
            assert np.array_equal(a[k, :n], b[k, :n]), (f, pad, k)
            assert np.array_equal(b[k, n:], Qp[k, n:])


@pytest.mark.slow
def test_jit_and_vmap_of_a_padded_batch(dtype):
    """``jit`` with traced lengths and timestamps, and ``vmap`` over the trajectories (each
    call a trajectory with its length): the concrete padded call's result."""
    singles, Q, t = _fleet(dtype)
    t = t - np.nan_to_num(t[:, :1])  # offsets: traced timestamps are in Q's dtype
    lens = jnp.asarray(LENGTHS)
    tq = jnp.asarray(t, dtype)
    scale = 10.0 if dtype == np.float32 else 1.0  # float32 timestamps of the traced calls
    for f in (filters.Loess(bandwidth=0.25, max_window=9, degree=2), filters.Kalman(rts=True)):
        want = np.asarray(dqjax.smooth(Q, f, timestamps=t, lengths=LENGTHS))
        run = lambda q, tt, n, f=f: dqjax.smooth(q, f, timestamps=tt, lengths=n)
        got, per = jax.jit(run)(Q, tq, lens), jax.vmap(run)(Q, tq, lens)
        for out in (got, per):
            out = np.asarray(out)
            assert np.array_equal(np.isnan(out), np.isnan(Q)), f
            assert np.nanmax(np.abs(out - want)) <= TOL[dtype] * scale, f


GRADS = [
    lambda d: filters.Loess(bandwidth=(0.3, 0.2), max_window=9, blend=(0.9, 0.8), dtype=d),
    pytest.param(lambda d: filters.WPCA(filters.Soft(5, max_window=9, dtype=d), dtype=d),
                 marks=pytest.mark.slow, id="wpca-soft"),
    pytest.param(lambda d: filters.Kalman(rts=True, dtype=d), marks=pytest.mark.slow,
                 id="kalman-rts"),
]  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("build", GRADS)
def test_the_gradient_of_a_padded_batch_is_the_sum_of_the_single_gradients(build, dtype):
    """``grad`` with respect to a filter's leaves (a learnable bandwidth pair and the blend,
    a soft window, the Kalman noise) of a loss over the valid poses: the sum of each
    trajectory's own gradient within 1e-4 relative, finite with NaN padding (both dtypes:
    NaN padding under ``grad`` is where a float32 gradient would first turn NaN)."""
    lengths = LENGTHS[:2]  # two single programs to compile, beside the batch's
    singles, Q, t = _fleet(dtype, lengths=lengths)
    t = t - np.nan_to_num(t[:, :1])
    f = build(dtype)
    lens = jnp.asarray(lengths)

    def batch_loss(f):
        S = dqjax.smooth(jnp.asarray(Q), f, timestamps=jnp.asarray(t, dtype), lengths=lens)
        ok = (jnp.arange(Q.shape[1]) < lens[:, None])[..., None]
        return jnp.sum(jnp.where(ok, (S - jnp.nan_to_num(jnp.asarray(Q))) ** 2, 0.0))

    def one_loss(f, q, tt):
        return jnp.sum((dqjax.smooth(q, f, timestamps=tt) - q) ** 2)

    gb = jax.jit(jax.grad(batch_loss))(f)
    one = jax.jit(jax.grad(one_loss))  # a compilation per length, not per operation
    gs = [one(f, jnp.asarray(q), jnp.asarray(tt - tt[0], dtype)) for q, tt in singles]
    total = jax.tree.map(lambda *x: sum(x), *gs)
    for name, a, b in zip(f.leaf_names, jax.tree.leaves(gb), jax.tree.leaves(total), strict=True):
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        assert np.all(np.isfinite(a)), name
        if np.abs(b).max() > 1e-6:
            rel = np.abs(a - b).max() / np.abs(b).max()
            assert rel <= 1e-4, (name, a, b)


@pytest.mark.slow
def test_the_default_chooses_for_each_trajectory_from_its_own_poses():
    """``smooth(Q, lengths=)`` with the default: each trajectory its own choice and its own
    poses (the report a list of the single calls' choices), as smoothed alone."""
    singles, Q, t = _fleet(np.float64, lengths=(300, 180, 240), noise=0.01)
    out, reps = dqjax.smooth(Q, timestamps=t, lengths=(300, 180, 240), report=True)
    out = np.asarray(out)
    assert any(not r.unchanged for r in reps)
    for b, (q, tt) in enumerate(singles):
        ref, rep = dqjax.smooth(q, timestamps=tt, report=True)
        assert str(rep) == str(reps[b])
        assert np.abs(out[b, : len(q)] - np.asarray(ref)).max() <= 1e-10
        assert np.isnan(out[b, len(q) :]).all()


def test_smooth_many_is_a_loop_of_single_calls():
    """``smooth_many`` of a list of trajectories of different lengths (two length buckets):
    each result its own ``smooth``'s, in the list's order, of its own length."""
    singles, _, _ = _fleet(np.float32, lengths=(23, 90, 40, 70, 31))
    qs, ts = [q for q, _ in singles], [tt for _, tt in singles]
    f = filters.Loess(bandwidth=0.2, max_window=9)
    out = dqjax.smooth_many(qs, f, timestamps=ts)
    assert [o.shape for o in out] == [q.shape for q in qs]
    for o, ref in zip(out, _singles(f, singles), strict=True):
        assert np.abs(np.asarray(o) - ref).max() <= TOL[np.float32]
    assert dqjax.fleet.buckets([23, 90, 40, 70, 31]) == [[1, 3], [2], [0, 4]]


def test_bad_lengths_are_errors_that_name_the_problem():
    _, Q, t = _fleet(np.float32)
    cases = [
        (dict(lengths=(23, 40)), "lengths must have the batch shape (3,)"),
        (dict(lengths=(23, 41, 30)), "lengths[1] = 41 is above N = 40"),
        (dict(lengths=(1, 40, 30)), "lengths[0] = 1 is below 2 poses"),
        (dict(lengths=(23.5, 40, 30)), "whole numbers"),
        (dict(lengths=LENGTHS, at=np.array([[0.1]] * 3)), "not with at="),
    ]
    for kw, msg in cases:
        with pytest.raises(ValueError) as e:
            dqjax.smooth(Q, filters.Loess(7), timestamps=t, **kw)
        assert msg in str(e.value), (kw, str(e.value))
    with pytest.raises(ValueError, match=r"window 25 is longer than the sequence \(N = 23"):
        dqjax.smooth(Q, filters.Loess(25), timestamps=t, lengths=LENGTHS)
    with pytest.raises(ValueError, match="list of"):
        dqjax.smooth_many(Q)
    with pytest.raises(ValueError, match=r"trajectory 1 must have shape \(N, 8\)"):
        dqjax.smooth_many([Q[0, :23], Q[1, :40, :4]])


@pytest.mark.slow
def test_tuning_on_runs_of_their_own_lengths_is_the_run_by_run_fit():
    """``tune.fit`` on three runs of their own lengths (two length buckets, smoothed as two
    padded batches): the same loss at every step as a plain optax loop over the runs, each
    smoothed alone (``tune.run_loss``)."""
    import optax

    from dqjax import tune
    from tests.trajectories import timed_runs

    est, gt = timed_runs(np.random.default_rng(5), (40, 20, 36))
    start = filters.Loess(3, degree=2, space="split", bandwidth=(0.15, 0.15), max_window=9,
                          blend=(0.5, 0.5))  # fmt: skip
    res = tune.fit(start, est, gt, steps=2, progress=False, match_tol=0.002)
    runs = tune.runs.runs_from(est, gt, 0.002, (1,), (1.0,))
    assert len(tune.runs.packs(runs)) == 2
    raws = [tune.loop._raw_terms(r, "rpe", jnp.float64) for r in runs]

    def total(f):
        vals = [tune.run_loss(f, r, "rpe", raw=w) for r, w in zip(runs, raws, strict=True)]
        return sum(vals) / len(vals)

    f, opt = start, optax.adam(tune.LEARNING_RATE)
    state, hist = opt.init(f), []
    step = jax.jit(jax.value_and_grad(total))
    for _ in range(2):
        val, g = step(f)
        updates, state = opt.update(g, state, f)
        f = optax.apply_updates(f, updates).project()
        hist.append(float(val))
    hist.append(float(step(f)[0]))
    np.testing.assert_allclose(res.history, hist, rtol=1e-6)
