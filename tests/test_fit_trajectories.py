"""Tuning on trajectories of their own lengths and clocks: ``tune.fit`` lowers the RPE, the
start chosen with the truth, and ``dqjax tune`` then ``dqjax smooth --params``."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import filters, io, metrics, tune
from dqjax.cli import main
from tests.jitted import jdq
from tests.oracles import same_pose
from tests.trajectories import curved, timed_runs


@pytest.mark.slow
def test_fit_on_trajectories_of_their_own_lengths_lowers_the_rpe():
    est, gt = timed_runs(np.random.default_rng(4), (60, 45))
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


@pytest.mark.slow
def test_cli_tune_then_smooth_with_the_params(tmp_path, capsys):
    est, gt = timed_runs(np.random.default_rng(9), (70, 60))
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
        est.append(io.PoseFile(te, np.asarray(jdq.mul(truth, jdq.exp(noise)))))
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
    assert float(filt.blend[1]) == 1.0 and np.isclose(float(filt.window.bandwidth[1]), h * step)
