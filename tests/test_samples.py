"""The real sample shipped inside the package (:mod:`dqjax.samples`): what it holds, that it
is the excerpt it says it is (against the full files, where the data folder is there), its
licence beside it, and ``dqjax demo --real`` on it."""

from __future__ import annotations

import numpy as np
import pytest

import dqjax
from dqjax import io, metrics, samples
from dqjax.cli import main
from dqjax.geometry.align import match
from tests.data import data_file, needs_data


def test_the_sample_is_a_real_estimate_and_its_truth():
    s = samples.load()
    for f in (s.estimate, s.truth):
        assert f.Q.shape == (1347, 8) and np.all(np.diff(f.t) > 0)
        np.testing.assert_allclose(np.linalg.norm(f.Q[:, :4], axis=1), 1.0, atol=1e-8)
    assert 60 < s.estimate.t[-1] - s.estimate.t[0] < 70  # 67 s at 20 Hz
    ie, ig = match(s.estimate.t, s.truth.t)
    assert len(ie) == 1347 and len(np.unique(ig)) == 1347  # every pose has its own truth
    r = metrics.report(s.estimate.t, s.estimate.Q, s.truth.t, s.truth.Q, align="se3")
    assert 0.05 < r.ate_t.rmse < 0.5 and 0.002 < r.rpe_t.rmse < 0.05  # metres: a real run
    assert samples.path("mh04", "truth") == s.truth_path
    with pytest.raises(ValueError, match="no sample named 'kitti'"):
        samples.load("kitti")
    with pytest.raises(ValueError, match="which must be"):
        samples.path("mh04", "both")


def test_the_sample_carries_its_source_and_licence():
    text = samples.about()
    for words in ("MIT License", "Zichao Zhang", "rpg_trajectory_evaluation",
                  "The EuRoC micro aerial vehicle", "Burri"):  # fmt: skip
        assert words in text, words


@needs_data
def test_the_sample_is_the_excerpt_it_says():
    """Against the files it was cut from: the same poses (to the digits written), and the
    same figures as against the full 200 Hz ground truth."""
    s = samples.load()
    est = io.read_tum(data_file("euroc/MH_04_difficult_vislam_realtime_run0_estimate.tum"))
    gt = io.read_tum(data_file("euroc/MH_04_difficult_groundtruth.tum"))
    np.testing.assert_allclose(s.estimate.t, est.t, atol=1e-6, rtol=0)
    np.testing.assert_allclose(s.estimate.Q, est.Q, atol=1e-6)
    a = metrics.report(s.estimate.t, s.estimate.Q, s.truth.t, s.truth.Q)
    b = metrics.report(est.t, est.Q, gt.t, gt.Q)
    for x, y in ((a.ate_t, b.ate_t), (a.rpe_t, b.rpe_t), (a.rpe_r, b.rpe_r)):
        np.testing.assert_allclose([x.rmse, x.median], [y.rmse, y.median], rtol=1e-5)


@pytest.mark.slow
def test_demo_real(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["demo", "--real", "--methods", "default,loess", "--window", "9"]) == 0
    out = capsys.readouterr().out
    assert "EuRoC MH_04" in out and "wrote dqjax-demo-real.png" in out
    rows = {line.split()[0] + line.split()[1]: line.split() for line in out.splitlines()
            if line.startswith(("default", "loess"))}  # fmt: skip
    default = [float(x) for x in rows["defaultsplit"][2:7]]
    # the default on the real sample: translation's one-frame RPE well down, nothing raised
    assert default[1] < 0.85 and max(default) <= 1.01, default
    S = np.asarray(dqjax.smooth(samples.load().estimate.Q, timestamps=samples.load().estimate.t))
    s = samples.load()
    r0 = metrics.report(s.estimate.t, s.estimate.Q, s.truth.t, s.truth.Q).rpe_t.rmse
    r1 = metrics.report(s.estimate.t, S, s.truth.t, s.truth.Q).rpe_t.rmse
    assert abs(default[1] - r1 / r0) < 2e-3  # the printed ratio is the measured one
    assert (tmp_path / "dqjax-demo-real.png").stat().st_size > 1e4
