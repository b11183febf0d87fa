"""Issue 10: per-block settings, tuning on trajectories with their own timestamps (time
matching, RPE/ATE losses), filters in JSON, the tune command. The data-only choice (Auto)
is tested in ``tests/test_auto.py``."""

from __future__ import annotations

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import dualquat as dq
from dqjax import filters, io, metrics, tune
from dqjax.cli import main
from tests.oracles import rpe_oracle, same_pose
from tests.trajectories import curved, truth_and_noisy


def test_match_pairs_nearest_samples_within_the_tolerance():
    rng = np.random.default_rng(0)
    t_ref = np.cumsum(rng.uniform(0.004, 0.006, 400))
    t_est = np.sort(rng.uniform(-0.1, 2.2, 60))
    t_est[5] = t_est[4]  # equal timestamps are fine
    ie, ir = tune.match(t_est, t_ref, 0.002)
    for k, te in enumerate(t_est):  # brute force
        j = int(np.argmin(np.abs(t_ref - te)))
        if abs(t_ref[j] - te) <= 0.002:
            assert k in ie and ir[list(ie).index(k)] == j
        else:
            assert k not in ie
    assert 0 < len(ie) < len(t_est)


def test_rpe_and_ate_terms_match_plain_loops(dtype):
    rng = np.random.default_rng(1)
    ref, est = truth_and_noisy(rng, 30, noise=0.02)
    pr = tune.runs.pairs(np.arange(30) * 0.1, 30, (1, 3), (1.0,))
    got = tune.losses.rpe_terms(jnp.asarray(est[None], dtype), jnp.asarray(ref[None], dtype), pr)
    tol = 1e-4 if dtype == np.float32 else 1e-10
    for name, (i, j) in pr.items():
        a2, t2 = rpe_oracle(est, ref, i, j)
        np.testing.assert_allclose(float(got[f"{name} rotation"]), a2, rtol=tol * 10, atol=tol**2)
        np.testing.assert_allclose(
            float(got[f"{name} translation"]), t2, rtol=tol * 10, atol=tol**2
        )
    # ATE is invariant to a rigid motion of the estimate (its own world frame)
    G = np.asarray(dq.exp(np.array([0.3, -0.2, 0.5, 1.0, -2.0, 0.5])))
    moved = np.asarray(dq.mul(G, est))
    a = float(tune.losses.ate_term(jnp.asarray(est[None], dtype), jnp.asarray(ref[None], dtype)))
    b = float(tune.losses.ate_term(jnp.asarray(moved[None], dtype), jnp.asarray(ref[None], dtype)))
    np.testing.assert_allclose(a, b, rtol=1e-3 if dtype == np.float32 else 1e-9)
    assert a == pytest.approx(metrics.ate(est, ref) ** 2, rel=1e-3 if dtype == np.float32 else 1e-9)


def _runs(rng, lengths=(40, 33), rate=20.0):
    """Estimates at ``rate`` with their own world frame (a rigid offset) and ground truths at
    three times the rate, with their own timestamps and lengths."""
    est, gt = [], []
    for k, n in enumerate(lengths):
        tg = 0.3 * k + np.arange(3 * n + 6) / (3 * rate)
        truth = curved(rng, len(tg), noise=0.0, speed=0.05 / 3)
        te = tg[3:-3:3] + rng.uniform(-5e-4, 5e-4, n)
        G = np.asarray(dq.exp(np.array([0.1, 0.0, -0.2, 0.5, 0.2, 0.0]) * (k + 1)))
        noisy = np.asarray(dq.mul(G, dq.mul(truth[3:-3:3], dq.exp(0.01 * rng.normal(size=(n, 6))))))
        est.append((te, noisy))
        gt.append(io.PoseFile(tg, truth))
    return est, gt


@pytest.mark.parametrize("kind", ["rpe", "ate"])
def test_real_data_loss_gradients_are_finite_and_match_finite_differences(dtype, kind):
    """Trajectories of their own lengths and timestamps, matched by time: the gradient of the
    loss with respect to every leaf is finite in both dtypes; in float64 it matches central
    differences."""
    est, gt = _runs(np.random.default_rng(2), (16, 13))
    runs = tune.runs.runs_from(est, gt, 0.002, (1,), (0.2,))
    f = filters.Loess(
        3,
        degree=(2, 1),
        space="split",
        bandwidth=(0.12, 0.2),
        max_window=7,
        blend=(0.6, 0.9),
        dtype=dtype,
    )
    raws = [tune.loop._raw_terms(r, kind, dtype) for r in runs]
    runs = [r._replace(Q=r.Q.astype(dtype)) for r in runs]

    def loss(f):
        return sum(tune.run_loss(f, r, kind, 1.0, raw=w) for r, w in zip(runs, raws, strict=True))

    g = jax.jit(jax.grad(loss))(f)
    loss = jax.jit(loss)
    for name in f.leaf_names:
        assert np.all(np.isfinite(np.asarray(getattr(g, name)))), name
    if dtype != np.float64:
        return
    rng = np.random.default_rng(3)
    for name in ("bandwidth", "blend", "log_robust"):
        x = np.asarray(getattr(f, name))
        u = rng.normal(size=x.shape)
        step = lambda s, x=x, u=u, name=name: float(loss(f.replace(**{name: x + s * u})))
        fd = (step(1e-6) - step(-1e-6)) / 2e-6
        np.testing.assert_allclose(
            float(np.sum(np.asarray(getattr(g, name)) * u)), fd, rtol=1e-5, atol=1e-9, err_msg=name
        )
        assert abs(fd) > 1e-8, name


@pytest.mark.slow
def test_fit_on_trajectories_of_their_own_lengths_lowers_the_rpe():
    est, gt = _runs(np.random.default_rng(4), (60, 45))
    # 20 Hz: a half-width of 0.15 s holds 5 samples, more than degree 2's 3 coefficients (at
    # 0.1 s it holds 3, which the quadratic interpolates: the filter is then the identity,
    # and its loss flat in the bandwidth)
    start = filters.Loess(
        3, degree=2, space="split", bandwidth=(0.15, 0.15), max_window=9, blend=(0.5, 0.5)
    )
    res = tune.fit(start, est, gt, steps=4, progress=False, match_tol=0.002)
    assert res.history[0] == pytest.approx(
        float(
            sum(
                tune.run_loss(start, r, "rpe", 1.0, raw=tune.loop._raw_terms(r, "rpe", jnp.float64))
                for r in tune.runs.runs_from(est, gt, 0.002, (1,), (1.0,))
            )
            / 2
        ),
        rel=1e-6,
    )
    assert res.history[-1] < res.history[0] < 1.5
    assert np.all((np.asarray(res.filter.blend) >= 0) & (np.asarray(res.filter.blend) <= 1))
    with pytest.raises(ValueError, match="2 estimates but 1 ground truths"):
        tune.fit(start, est, gt[:1], steps=1, progress=False)
    with pytest.raises(ValueError, match="samples within"):
        tune.fit(start, est, [(g.t + 100.0, g.Q) for g in gt], steps=1, progress=False)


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
        np.testing.assert_allclose(dq.translation(rot), dq.translation(Q), atol=tol_of(dtype))
    with pytest.raises(ValueError, match=r"blend must be within \[0, 1\]"):
        filters.Loess(blend=1.5)
    with pytest.raises(ValueError, match="pair"):
        filters.Loess(blend=(0.1, 0.2, 0.3))
    with pytest.raises(ValueError, match="a bandwidth per block is Loess's"):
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


@pytest.mark.slow
def test_cli_tune_then_smooth_with_the_params(tmp_path, capsys):
    est, gt = _runs(np.random.default_rng(9), (70, 60))
    paths = []
    for k, ((te, Qe), g) in enumerate(zip(est, gt, strict=True)):
        pe, pg = tmp_path / f"e{k}.tum", tmp_path / f"g{k}.tum"
        io.write_tum(pe, te, Qe)
        io.write_tum(pg, g.t, g.Q)
        paths.append((str(pe), str(pg)))
    out = tmp_path / "tuned.json"
    start = tmp_path / "start.json"  # a small filter: the test is of the command, not of Auto
    small = filters.Loess(3, degree=2, space="split", bandwidth=(0.1, 0.1), max_window=5,
                          blend=(0.5, 1.0), iters=1)  # fmt: skip
    filters.save(small, start)
    argv = ["tune", paths[0][0], paths[1][0], "--truth", paths[0][1], paths[1][1],
            "-o", str(out), "--steps", "1", "--quiet", "--tol", "0.002",
            "--start", str(start)]  # fmt: skip
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "loss" in text and "RPE1 rot" in text and "ratio" in text
    f = filters.load(out)
    assert isinstance(f, filters.Loess)
    assert main(argv) == 2  # refuses to overwrite
    assert "exists" in capsys.readouterr().err
    assert (
        main(
            [
                "tune",
                paths[0][0],
                "--truth",
                paths[0][1],
                paths[1][1],
                "-o",
                str(tmp_path / "x.json"),
            ]
        )
        == 2
    )
    assert "one --truth per estimate" in capsys.readouterr().err
    dst = tmp_path / "out.tum"
    assert main(["smooth", paths[0][0], str(dst), "--params", str(out)]) == 0
    te, Qe = est[0]
    ref = np.asarray(dqjax.smooth(io.read_tum(paths[0][0]).Q, f, timestamps=te))
    got = io.read_tum(dst)
    assert max(same_pose(a, b) for a, b in zip(got.Q, ref, strict=True)) < 1e-6
    # the default: one pass gives the result and reports the choice
    capsys.readouterr()
    assert main(["smooth", paths[0][0], str(tmp_path / "auto.tum")]) == 0
    assert "default: rotation:" in capsys.readouterr().out
    ref = np.asarray(dqjax.smooth(io.read_tum(paths[0][0]).Q, timestamps=te))
    got = io.read_tum(tmp_path / "auto.tum")
    assert max(same_pose(a, b) for a, b in zip(got.Q, ref, strict=True)) < 1e-6


@pytest.mark.slow
def test_tuning_starts_from_each_block_chosen_with_the_truth():
    """``tune.start.from_truth`` picks, per block, the candidate of its grid with the lowest
    mean RPE ratio (computed here plainly, candidate by candidate), and leaves a block alone
    when no candidate beats the raw estimate: here the rotation, which is exact."""
    from dqjax.tune import start

    rng = np.random.default_rng(12)
    est, gt = [], []
    for k, n in enumerate((120, 100)):
        te = 0.2 * k + np.arange(n) / 20.0
        truth = curved(rng, n, noise=0.0)
        noise = np.zeros((n, 6))
        noise[:, 3:] = 0.01 * rng.normal(size=(n, 3))  # translation noise only
        est.append(io.PoseFile(te, np.asarray(dq.mul(truth, dq.exp(noise)))))
        gt.append(io.PoseFile(te, truth))
    hw = (1.5, 3.0, 6.0)
    filt, (rot, tr) = start.from_truth(est, gt, halfwidths=hw, degrees=(1, 2))
    assert not rot.smoothed and float(filt.blend[0]) == 0.0
    # the median step as from_truth takes it (a kernel edge on a sample is sensitive to it)
    step = float(np.median(np.concatenate([np.diff(e.t) for e in est])))
    scores = {}
    for degree in (1, 2):
        for h in hw:
            f = filters.Loess(3, degree=degree, space="split", bandwidth=h * step,
                              blend=(0.0, 1.0), max_window=2 * 7 + 1)  # fmt: skip
            ratios = []
            for e, g in zip(est, gt, strict=True):
                raw = metrics.evaluate(e.t, e.Q, g.t, g.Q)
                out = metrics.evaluate(
                    e.t, np.asarray(dqjax.smooth(e.Q, f, timestamps=e.t)), g.t, g.Q
                )
                ratios += [out.rpe1_t / raw.rpe1_t, out.rpe1s_t / raw.rpe1s_t]
            scores[(degree, h)] = np.mean(ratios)
    (d, h), s = min(scores.items(), key=lambda kv: kv[1])
    assert tr.smoothed and (tr.degree, tr.halfwidth) == (d, h)
    np.testing.assert_allclose(tr.score, s, rtol=1e-6)
    assert float(filt.blend[1]) == 1.0 and np.isclose(float(filt.bandwidth[1]), h * step)
