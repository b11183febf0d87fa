from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import io, metrics
from dqjax.cli import main
from tests.data import data_file, needs_data
from tests.jitted import jdq
from tests.trajectories import curved


def test_tum_roundtrip_and_no_overwrite(tmp_path):
    Q = curved(np.random.default_rng(0), 30, noise=0.01)
    t = 1403636579.0 + np.arange(30) * 0.05
    path = tmp_path / "a.tum"
    io.write_tum(path, t, Q)
    f = io.read_tum(path)
    np.testing.assert_allclose(f.t, t, atol=1e-6)
    for a, b in zip(f.Q, Q, strict=True):
        assert min(np.abs(a - b).max(), np.abs(a + b).max()) < 1e-8
    before = path.read_text()
    with pytest.raises(FileExistsError, match="exists"):
        io.write_tum(path, t, Q)
    assert path.read_text() == before  # user data untouched
    io.write_tum(path, t, Q, overwrite=True)


@pytest.mark.parametrize(
    "line,match",
    [
        ("1.0 0 0 0 0 0 0", "expected 8 columns"),
        ("1.0 0 0 x 0 0 0 1", "not a number"),
        ("1.0 0 0 nan 0 0 0 1", "NaN"),
        ("1.0 0 0 0 0 0 0 2", "norm"),
        ("0.5 0 0 0 0 0 0 1", "before the previous"),
    ],
)
def test_read_tum_names_the_bad_line(tmp_path, line, match):
    p = tmp_path / "bad.tum"
    p.write_text("# t tx ty tz qx qy qz qw\n0.9 0 0 0 0 0 0 1\n" + line + "\n")
    with pytest.raises(ValueError, match=rf"bad.tum:3: .*{match}|bad.tum:3: {match}"):
        io.read_tum(p)


def test_cli_demo(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = ["demo", "--trajectories", "1", "--n", "120", "--window", "9"]
    assert main(argv + ["--methods", "default,pca"]) == 0
    out = capsys.readouterr().out
    assert "default" in out and "pca" in out and "input" in out and "irls" not in out
    assert "wrote dqjax-demo.png" in out and (tmp_path / "dqjax-demo.png").stat().st_size > 1e4
    assert main(argv + ["--methods", "pca"]) == 0  # one name: the demo's own figure replaced
    assert "wrote dqjax-demo.png" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dqjax-demo.png"]
    assert main(argv + ["--methods", "nope"]) == 2
    assert "unknown ['nope']" in capsys.readouterr().err
    (tmp_path / "dqjax-demo.png").write_bytes(b"\x89PNG a user's own figure")  # not the demo's
    assert main(argv + ["--methods", "pca"]) == 2
    assert "dqjax-demo.png exists and is not a figure of dqjax demo" in capsys.readouterr().err
    assert (tmp_path / "dqjax-demo.png").read_bytes() == b"\x89PNG a user's own figure"
    assert main(argv + ["--methods", "pca", "-o", "mine.png"]) == 0


@needs_data
def test_cli_smooth_a_real_file(tmp_path, capsys):
    src = data_file("euroc/V2_01_easy_vio_stereo_estimate.tum")
    dst = tmp_path / "out.tum"
    assert main(["smooth", str(src), str(dst), "--method", "loess", "--window", "9"]) == 0
    assert len(io.read_tum(dst).t) == len(io.read_tum(src).t)
    assert main(["smooth", str(src), str(dst)]) == 2  # refuses to overwrite
    assert "exists" in capsys.readouterr().err


@pytest.mark.slow
@needs_data
def test_real_ground_truth_with_noise_is_cleaned_and_gaps_are_respected():
    """TUM-VI room1 around its first motion-capture dropout (0.3 s) with noise: the default
    takes the error down, and a loess whose kernel is shorter than the dropout smooths each
    side exactly as it smooths that side alone (no weight crosses the gap)."""
    f = io.read_tum(data_file("tum_vi/room1_groundtruth.tum"))
    gap = int(np.flatnonzero(np.diff(f.t) > 0.2)[0]) + 1  # the first sample after it
    t, Q = f.t[gap - 1500 : gap + 1500], f.Q[gap - 1500 : gap + 1500]
    rng = np.random.default_rng(1)
    noisy = np.asarray(jdq.mul(Q, jdq.exp(0.003 * rng.normal(size=(len(Q), 6)))))
    est = dqjax.smooth(noisy, timestamps=t)
    e0, e1 = metrics.rmse(noisy, Q), metrics.rmse(est, Q)
    assert float(e1.rotation) < 0.7 * float(e0.rotation)
    assert float(e1.translation) < 0.7 * float(e0.translation)
    # ATE after alignment of a rigidly moved copy is ~0
    G = np.asarray(jdq.exp(np.array([0.1, 0.2, -0.3, 1.0, 2.0, 3.0])))
    assert metrics.ate(np.asarray(jdq.mul(G, Q)), Q) < 1e-4
    r = metrics.rpe(jnp.asarray(est), jnp.asarray(Q))
    assert float(r.translation) < float(metrics.rpe(noisy, Q).translation)
    filt = dqjax.filters.Loess(bandwidth=0.1, max_window=41)
    whole = np.asarray(dqjax.smooth(noisy, filt, timestamps=t))
    alone = [np.asarray(dqjax.smooth(noisy[s], filt, timestamps=t[s]))
             for s in (slice(None, 1500), slice(1500, None))]  # fmt: skip
    np.testing.assert_allclose(whole, np.concatenate(alone), atol=1e-12)
