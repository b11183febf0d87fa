"""The command line: ``dqjax eval`` against a plain NumPy oracle, ``plot``, ``smooth``'s
formats and bandwidth, exit status 2 with a one-line message for each bad input, the input
untouched and no output left after a failure (a run killed during the write included), and
the persistent compilation cache."""

from __future__ import annotations

import json
import os
import pathlib
import shutil
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dqjax import io
from dqjax.cli import main
from dqjax.tools import compilation
from tests import data
from tests.data import needs_data
from tests.jitted import jdq
from tests.oracles import rpe_oracle
from tests.trajectories import curved, truth_and_noisy


def _rt(Q):
    """Rotation matrices (N, 3, 3) and translations (N, 3) of poses (N, 8), plainly."""
    Q = np.asarray(Q, np.float64)
    r, s = Q[:, :4], Q[:, 4:]
    R = Rotation.from_quat(r[:, [1, 2, 3, 0]]).as_matrix()
    # t = 2 s r*, the vector part of the quaternion product
    w1, v1 = s[:, 0], s[:, 1:]
    w2, v2 = r[:, 0], -r[:, 1:]
    v = w1[:, None] * v2 + w2[:, None] * v1 + np.cross(v1, v2)
    return R, 2 * v


def _files(folder, n=80, moved=True, scale=1.0):
    rng = np.random.default_rng(4)
    G, E = truth_and_noisy(rng, n, noise=0.01)
    t = 1403636579.0 + 0.05 * np.arange(n)
    if moved:  # the estimate in its own frame: a rigid motion (and scale) away
        R0 = Rotation.from_rotvec([0.3, -0.2, 0.5])
        R, p = _rt(E)
        p = scale * R0.apply(p) + np.array([1.0, -2.0, 0.5])
        rq = (R0 * Rotation.from_matrix(R)).as_quat()
        E = io.common.dq_from_rt(rq[:, [3, 0, 1, 2]], p)
    folder.mkdir(exist_ok=True)
    est, gt = folder / "est.tum", folder / "gt.tum"
    io.write_tum(est, t, E)
    io.write_tum(gt, t, G)
    return est, gt, io.read_tum(est), io.read_tum(gt)


def _json(capsys, argv):
    capsys.readouterr()
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_eval_matches_a_plain_loop(tmp_path, capsys):
    est, gt, e, g = _files(tmp_path, moved=False)
    out = _json(capsys, ["eval", str(est), str(gt), "--align", "none", "--json", "--no-cache"])
    Re, pe = _rt(e.Q)
    Rg, pg = _rt(g.Q)
    d = np.linalg.norm(pe - pg, axis=1)
    assert out["matched"] == len(pe)
    assert out["ate_t"]["rmse"] == pytest.approx(np.sqrt(np.mean(d**2)), rel=1e-9)
    assert out["ate_t"]["max"] == pytest.approx(d.max(), rel=1e-9)
    assert out["ate_t"]["median"] == pytest.approx(np.median(d), rel=1e-9)
    ang = [Rotation.from_matrix(a.T @ b).magnitude() for a, b in zip(Rg, Re, strict=True)]
    assert out["ate_r"]["mean"] == pytest.approx(np.degrees(np.mean(ang)), rel=1e-6)
    # RPE over one frame: (G_i^-1 G_j)^-1 (E_i^-1 E_j), with 4x4 matrices
    M = lambda R, p: np.block([[R, p[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])
    Te = [M(a, b) for a, b in zip(Re, pe, strict=True)]
    Tg = [M(a, b) for a, b in zip(Rg, pg, strict=True)]
    errs = [
        np.linalg.inv(np.linalg.inv(Tg[i]) @ Tg[i + 1]) @ (np.linalg.inv(Te[i]) @ Te[i + 1])
        for i in range(len(Te) - 1)
    ]
    rt = np.array([np.linalg.norm(x[:3, 3]) for x in errs])
    rr = np.array([Rotation.from_matrix(x[:3, :3]).magnitude() for x in errs])
    assert out["rpe_t"]["rmse"] == pytest.approx(np.sqrt(np.mean(rt**2)), rel=1e-4)
    assert out["rpe_r"]["rmse"] == pytest.approx(np.degrees(np.sqrt(np.mean(rr**2))), rel=1e-4)
    assert out["rpe_t"]["n"] == len(errs)


def test_eval_resamples_the_truth_at_the_estimates_times(tmp_path, capsys):
    """A 200 Hz ground truth of a screw motion and a 20 Hz estimate halfway between its
    samples (and beyond its span), displaced by 1 cm: matched to the nearest sample the
    ATE mixes in 2.5 ms of motion; resampled (loess at the estimate's times) it is the 1 cm
    and no rotation."""
    xi = np.array([0.3, 0.2, -0.1, 1.0, -0.5, 0.3])  # 0.75 rad/s, about 2.4 m/s
    t0 = 1403636579.0
    tg = np.arange(400) * 0.005  # 2 s
    te = np.arange(-0.2, 2.3, 0.05) + 0.0025
    pose = lambda t: np.asarray(jdq.exp(t[:, None] * xi))
    shift = np.array([1.0, 0, 0, 0, 0, 0.005, 0, 0])  # 1 cm along x, in the world
    io.write_tum(tmp_path / "gt.tum", t0 + tg, pose(tg))
    io.write_tum(tmp_path / "est.tum", t0 + te, np.asarray(jdq.mul(shift, pose(te))))
    argv = ["eval", str(tmp_path / "est.tum"), str(tmp_path / "gt.tum"), "--align", "none"]
    near = _json(capsys, argv + ["--json"])
    res = _json(capsys, argv + ["--json", "--resample-truth"])
    inside = int(np.sum((te >= 0) & (te <= tg[-1])))
    assert res["matched"] == inside < len(te)
    assert "resampled" in res["association"] and "left out" in res["association"]
    assert res["ate_t"]["max"] == pytest.approx(0.01, abs=1e-6)
    assert res["ate_t"]["rmse"] == pytest.approx(0.01, abs=1e-6)
    assert res["ate_r"]["max"] < 1e-4  # degrees
    assert abs(near["ate_t"]["rmse"] - 0.01) > 1e-3 and near["ate_r"]["rmse"] > 0.05
    assert main(argv + ["--resample-truth", "4"]) == 2
    assert "odd number" in capsys.readouterr().err


def test_eval_alignment_removes_the_frame_and_the_scale(tmp_path, capsys):
    est, gt, *_ = _files(tmp_path, moved=False)
    est2, gt2, *_ = _files(tmp_path / "m")
    for how in ("se3", "origin"):
        base = _json(capsys, ["eval", str(est), str(gt), "--json", "--align", how])
        moved = _json(capsys, ["eval", str(est2), str(gt2), "--json", "--align", how])
        # a rigid motion of the estimate does not change the aligned figures
        for k in ("ate_t", "ate_r", "rpe_t", "rpe_r"):
            assert moved[k]["rmse"] == pytest.approx(base[k]["rmse"], rel=1e-6, abs=1e-9)
    base = _json(capsys, ["eval", str(est), str(gt), "--json", "--align", "se3"])
    # unaligned (the default), the moved estimate is as far off as it was moved
    assert _json(capsys, ["eval", str(est2), str(gt2), "--json"])["ate_t"]["rmse"] > 0.1
    # nor does a scale, with sim3 (and it is recovered)
    est3, gt3, *_ = _files(tmp_path / "s", scale=2.5)
    sim = _json(capsys, ["eval", str(est3), str(gt3), "--json", "--align", "sim3"])
    sim0 = _json(capsys, ["eval", str(est), str(gt), "--json", "--align", "sim3"])
    assert abs(sim0["scale"] - 1) < 0.01  # the noise alone
    assert sim["scale"] == pytest.approx(sim0["scale"] / 2.5, rel=1e-6)
    for k in ("ate_t", "ate_r", "rpe_t", "rpe_r"):
        assert sim[k]["rmse"] == pytest.approx(sim0[k]["rmse"], rel=1e-5, abs=1e-9)
    rigid = _json(capsys, ["eval", str(est3), str(gt3), "--json", "--align", "se3"])
    assert rigid["ate_t"]["rmse"] > 5 * base["ate_t"]["rmse"]
    # the table form and the RPE over seconds
    assert main(["eval", str(est), str(gt), "--delta-seconds", "0.5"]) == 0
    text = capsys.readouterr().out
    assert "aligned: none" in text and "RPE over 0.5 s, consecutive pairs" in text
    rows = [line for line in text.splitlines() if line.startswith(("ATE", "RPE "))]
    assert len(rows) == 4 and len({len(line) for line in rows}) == 1  # the columns line up


def test_plot_writes_the_figures(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    est, gt, *_ = _files(tmp_path)
    fig = tmp_path / "fig.png"
    assert main(["plot", str(est), "--truth", str(gt), "-o", str(fig)]) == 0
    assert fig.stat().st_size > 10_000 and (tmp_path / "fig_errors.png").stat().st_size > 10_000
    assert main(["plot", str(est), "-o", str(fig)]) == 2  # exists
    assert "exists" in capsys.readouterr().err
    assert main(["plot", str(est), "-o", str(est), "--force"]) == 2  # the input
    assert "is the input" in capsys.readouterr().err
    assert io.read_tum(est).Q.shape == (80, 8)


def test_smooth_formats_and_bandwidth(tmp_path, capsys):
    est, _, e, _ = _files(tmp_path, moved=False)
    out = tmp_path / "s.kitti"
    argv = ["smooth", str(est), "-o", str(out), "--out-format", "kitti", "--filter", "loess"]
    assert main(argv + ["--bandwidth", "0.2"]) == 0
    msg = capsys.readouterr()
    assert "bandwidth 0.2 s" in msg.out and "est.tum: tum" in msg.err  # the guess is reported
    k = io.read_kitti(out)
    assert k.Q.shape == e.Q.shape and k.t is None
    for argv2, why in (
        (["smooth", str(est), str(tmp_path / "a.tum"), "--bandwidth", "0.2"], "need --filter"),
        (["smooth", str(est), str(tmp_path / "a.tum"), "--filter", "irls", "--bandwidth", "1"],
         "use --filter loess"),
        (["smooth", str(est)], "give the output"),
        (["smooth", str(est), str(tmp_path / "b.tum"), "-o", str(tmp_path / "a.tum")], "once"),
        (["smooth", "--window"], "expected one argument"),
    ):  # fmt: skip
        assert main(argv2) == 2
        assert why in capsys.readouterr().err
    assert not (tmp_path / "a.tum").exists()


@pytest.mark.slow
def test_smooth_at_the_times_of_another_file(tmp_path, capsys):
    est, gt, e, g = _files(tmp_path, n=60, moved=False)
    times = tmp_path / "times.txt"
    tq = e.t[5] + 0.013 + 0.1 * np.arange(20)
    times.write_text("".join(f"{x:.6f}\n" for x in tq))
    out = tmp_path / "at.tum"
    argv = ["smooth", str(est), str(out), "--filter", "loess", "--window", "7"]
    assert main(argv + ["--at", str(times)]) == 0
    got = io.read_tum(out)
    np.testing.assert_allclose(got.t, tq, atol=1e-6)
    import dqjax
    from dqjax import filters

    ref = dqjax.smooth(e.Q, filters.Loess(7), timestamps=e.t, at=tq)
    ref = np.asarray(ref)
    sign = np.sign(np.sum(got.Q[:, :4] * ref[:, :4], axis=1, keepdims=True))
    np.testing.assert_allclose(got.Q * sign, ref, atol=1e-6)
    # a trajectory's timestamps; outside the span: exit 2 unless --extrapolate
    assert main(argv + ["--at", str(gt), "--force"]) == 0
    assert len(io.read_tum(out).t) == len(g.t)
    far = tmp_path / "far.txt"
    far.write_text(f"{e.t[-1] + 5:.6f}\n")
    capsys.readouterr()
    assert main(argv + ["--at", str(far), "--force"]) == 2
    err = capsys.readouterr().err  # in the command line's words, one line, before any work
    assert err.startswith(f"dqjax: error: --at {far}: times ") and err.count("\n") == 1, err
    assert "reach outside" in err and "pass --extrapolate" in err and "est.tum" in err, err
    assert main(argv + ["--at", str(far), "--force", "--extrapolate"]) == 0


@pytest.mark.parametrize(
    "content,what",
    [
        ("0.0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0\n", "bad.tum:2: "),
        ("0.0 0 0 0 0 0 0 1\n0.1 0 0 x 0 0 0 1\n", "bad.tum:2: "),
        ("0.0 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 3\n", "bad.tum:2: "),
        ("0.2 0 0 0 0 0 0 1\n0.1 0 0 0 0 0 0 1\n", "bad.tum:2: "),
        ("", "bad.tum: no poses"),
    ],
)
def test_bad_input_exit_2_one_line_input_untouched(tmp_path, capsys, content, what):
    bad = tmp_path / "bad.tum"
    bad.write_text(content)
    out = tmp_path / "out.tum"
    for argv in (["smooth", str(bad), str(out)], ["eval", str(bad), str(bad)]):
        capsys.readouterr()
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith("dqjax: error: ") and what in err and err.count("\n") == 1
        assert "Traceback" not in err
    assert bad.read_text() == content and not out.exists()
    assert not [p for p in os.listdir(tmp_path) if p.startswith(".")]  # no temporary left
    with pytest.raises(ValueError):  # --debug: the exception itself
        main(["smooth", str(bad), str(out), "--debug"])


def test_missing_file_and_same_output(tmp_path, capsys):
    assert main(["smooth", str(tmp_path / "none.tum"), str(tmp_path / "o.tum")]) == 2
    assert "none.tum: No such file" in capsys.readouterr().err
    est, *_ = _files(tmp_path)
    before = est.read_text()
    link = tmp_path / "link.tum"
    link.symlink_to(est)
    for target in (est, link):
        assert main(["smooth", str(est), str(target), "--force"]) == 2
        assert "is the input" in capsys.readouterr().err
    assert est.read_text() == before


_KILLED = textwrap.dedent(
    """
    import os, sys, time
    real = os.replace
    def slow(src, dst):  # the data is written, the rename not yet done
        open(sys.argv[1] + ".ready", "w").close()
        time.sleep(60)
        real(src, dst)
    os.replace = slow
    from dqjax.cli import main
    sys.exit(main(["smooth", sys.argv[2], sys.argv[1], "--filter", "loess", "--window", "5",
                   "--force", "--no-cache"]))
    """
)


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM])
def test_a_run_killed_during_the_write_leaves_the_old_output(tmp_path, sig):
    est, *_ = _files(tmp_path)
    out = tmp_path / "out.tum"
    out.write_text("# the user's earlier result\n")
    p = subprocess.Popen([sys.executable, "-c", _KILLED, str(out), str(est)])
    ready = tmp_path / "out.tum.ready"
    deadline = time.time() + 240
    while not ready.exists() and p.poll() is None and time.time() < deadline:
        time.sleep(0.1)
    assert ready.exists(), "the write did not start"
    p.send_signal(sig)
    p.wait(timeout=60)
    assert p.returncode != 0
    assert out.read_text() == "# the user's earlier result\n"  # never a partial file
    left = [q for q in os.listdir(tmp_path) if q.startswith(".")]
    if sig == signal.SIGTERM:  # a terminated run cleans its temporary file up
        assert left == []


def test_fast_compile_adds_only_flags_this_xla_accepts(tmp_path, monkeypatch):
    monkeypatch.setenv("DQJAX_CACHE_DIR", str(tmp_path / "c"))
    # a user's own setting of the flag wins; nothing is added or probed
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert compilation.fast_compile() == []
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
    # a flag XLA does not know would abort the process: it is tried in a subprocess first
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_use_fusion_emitters=true")
    assert compilation.fast_compile(("--xla_no_such_flag=1",)) == []
    assert os.environ["XLA_FLAGS"] == "--xla_cpu_use_fusion_emitters=true"
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith("xla-flags")]  # cached
    # a known one is added (this process's XLA has started already: only the variable)
    monkeypatch.delenv("XLA_FLAGS")
    assert compilation.fast_compile() == list(compilation.FAST_COMPILE_FLAGS)
    assert os.environ["XLA_FLAGS"].split() == list(compilation.FAST_COMPILE_FLAGS)


@pytest.mark.slow
def test_the_persistent_compilation_cache(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("DQJAX_CACHE_DIR", str(tmp_path / "c"))
    assert compilation.cache_dir() == str(tmp_path / "c")
    monkeypatch.setenv("DQJAX_NO_CACHE", "1")
    assert compilation.cache_dir() is None
    monkeypatch.delenv("DQJAX_NO_CACHE")
    monkeypatch.delenv("DQJAX_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "x"))
    assert compilation.cache_dir() == os.path.join(str(tmp_path / "x"), "dqjax", "jax")
    # a second process finds the first one's kernels
    est, *_ = _files(tmp_path)
    env = dict(os.environ, DQJAX_CACHE_DIR=str(tmp_path / "c"))
    env.pop("XDG_CACHE_HOME")
    run = lambda k: subprocess.run(
        [sys.executable, "-m", "dqjax.cli", "smooth", str(est), str(tmp_path / f"{k}.tum"),
         "--filter", "irls", "--window", "5"],
        env=env, capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    first = run(1)
    assert first.returncode == 0, first.stderr
    entries = os.listdir(tmp_path / "c")
    assert entries, "nothing was cached"
    assert run(2).returncode == 0
    assert io.read_tum(tmp_path / "1.tum").Q.tolist() == io.read_tum(tmp_path / "2.tum").Q.tolist()


def test_help_is_plain_words_and_every_command_is_listed(capsys):
    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    for cmd in ("demo", "smooth", "eval", "plot", "tune", "topics"):
        assert f"dqjax {cmd}" in out
    for markup in ("``", ":func:", ":mod:", ":class:"):
        assert markup not in out, f"--help shows reStructuredText markup {markup!r}"


def test_import_and_eval_start_no_jax(tmp_path):
    """``import dqjax`` imports no JAX (and so compiles nothing); ``dqjax eval`` runs on
    NumPy alone and prints the same figures as in a process that has JAX loaded."""
    est, gt, *_ = _files(tmp_path / "f")
    code = textwrap.dedent(
        f"""
        import sys
        import dqjax
        assert "jax" not in sys.modules, "import dqjax imported jax"
        from dqjax.cli import main
        assert main(["eval", {str(est)!r}, {str(gt)!r}, "--json"]) == 0
        assert "jax" not in sys.modules, "dqjax eval imported jax"
        """
    )
    env = {k: v for k, v in os.environ.items() if k != "JAX_PLATFORMS"}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
    with_jax = subprocess.run(
        [sys.executable, "-c", "import jax, sys; from dqjax.cli import main; "
         f"sys.exit(main(['eval', {str(est)!r}, {str(gt)!r}, '--json']))"],
        capture_output=True, text=True, env=env,
    )  # fmt: skip
    assert with_jax.returncode == 0, with_jax.stderr
    assert json.loads(r.stdout) == json.loads(with_jax.stdout)


def test_tune_table_names_runs_apart(tmp_path):
    from dqjax.cli.common import labels

    same = [
        f"../shared/data/euroc/MH_04_difficult_vislam_realtime_run{k}_estimate.tum"
        for k in range(5)
    ]
    assert labels(same) == [os.path.basename(p) for p in same]
    twins = [os.path.join(d, "run", "est.tum") for d in "ab"] + ["c.tum"]
    assert labels(twins) == twins  # the folders that tell the two apart
    assert len(set(labels(["x/e.tum", "y/e.tum"]))) == 2


def test_version_and_the_command_alone(capsys):
    """``--version`` names the installed version; ``dqjax`` alone prints the help (every
    command) and exits 2, as a missing command."""
    from importlib.metadata import version

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"dqjax {version('dqjax')}"
    assert main([]) == 2
    out = capsys.readouterr().out
    assert all(f"dqjax {cmd}" in out for cmd in ("smooth", "eval", "plot", "tune", "topics"))


def test_a_closed_pipe_is_no_error(tmp_path, capsys, monkeypatch):
    """``dqjax eval ... | head -1``: the reader closes the pipe after the first line; the
    command stops quietly with status 0 (no ``Broken pipe`` message)."""
    est, gt, _, _ = _files(tmp_path)

    class Pipe:
        lines = 0

        def write(self, s):
            if self.lines >= 1:
                raise BrokenPipeError(32, "Broken pipe")
            self.lines += s.count("\n")
            return len(s)

        def flush(self):
            pass

        def fileno(self):
            raise OSError("not a file")

    monkeypatch.setattr(sys, "stdout", Pipe())
    assert main(["eval", str(est), str(gt)]) == 0
    assert "Broken pipe" not in capsys.readouterr().err


def test_outputs_are_made_with_the_users_umask(tmp_path):
    """A smoothed file and a figure are created as ``open`` would create them: mode 0666
    less the umask (not the 0600 of a private temporary file)."""
    est, gt, _, _ = _files(tmp_path)
    old = os.umask(0o022)
    try:
        assert main(["smooth", str(est), str(tmp_path / "s.tum"), "--filter", "loess",
                     "--window", "9", "--quiet"]) == 0  # fmt: skip
        assert main(["plot", str(est), "-o", str(tmp_path / "f.png")]) == 0
    finally:
        os.umask(old)
    for name in ("s.tum", "f.png"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o644, name


def test_bad_options_and_outputs_are_refused_before_any_work(tmp_path, capsys, monkeypatch):
    """A window that is no odd number of 3 or more, an output in a missing folder, an
    existing folder as output and a recording's name as the output of a trajectory file
    (it was written as TUM text into OUT.bag): status 2, one line, and nothing read (the
    reader is never called)."""
    est, *_ = _files(tmp_path)
    (tmp_path / "dir").mkdir()
    calls = []
    monkeypatch.setattr(io, "read", lambda *a, **k: calls.append(a))
    for argv, msg in [
        (["smooth", str(est), str(tmp_path / "o.tum"), "--filter", "irls", "--window", "0"],
         "--window must be an odd number of poses, 3 or more; got 0"),
        (["smooth", str(est), str(tmp_path / "o.tum"), "--filter", "loess", "--window", "4"],
         "got 4"),
        (["smooth", str(est), str(tmp_path / "nope" / "o.tum")], "nope does not exist"),
        (["smooth", str(est), str(tmp_path / "dir")], "is a folder; name a file"),
        (["smooth", str(est), str(tmp_path / "o.bag")], "o.bag names a recording, but"),
        (["smooth", str(est), str(tmp_path / "o.mcap")], "is a trajectory file: a recording"),
        (["plot", str(est), "-o", str(tmp_path / "nope" / "f.png")], "does not exist"),
        (["eval", str(est), str(est), "--tol", "-1"], "--tol must be positive, got -1.0"),
        (["eval", str(est), str(est), "--delta", "0"], "--delta must be positive, got 0"),
        (["tune", str(est), "--truth", str(est), "-o", str(tmp_path / "f.json"), "--steps", "0"],
         "--steps must be positive"),
    ]:  # fmt: skip
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert msg in err and err.count("\n") == 1, err
    assert not calls


def test_a_trajectory_the_default_leaves_alone_is_copied(tmp_path, capsys):
    """An exact screw motion, written with a comment and signs as given: the default smooths
    neither block, so the output is the input byte for byte, and the command says so."""
    n = 120
    Q = np.array(jdq.exp(np.arange(n)[:, None] * np.array([0.01, 0.0, 0.02, 0.05, 0.0, 0.01])))
    Q[::3] *= -1  # the double cover: signs a writer would change
    src = tmp_path / "exact.tum"
    io.write_tum(src, 100.0 + 0.05 * np.arange(n), Q)
    src.write_text("# a comment the output keeps\n" + src.read_text())
    capsys.readouterr()
    assert main(["smooth", str(src), str(tmp_path / "out.tum"), "--quiet"]) == 0
    assert (tmp_path / "out.tum").read_bytes() == src.read_bytes()
    assert f"left the {n} poses as they are" in capsys.readouterr().out


def test_duplicate_timestamps_are_counted_and_csv_is_written_as_csv(tmp_path, capsys):
    """Two poses at the time of the one before: a warning with their count. A header-less
    comma file read as TUM and written to ``out.csv``: CSV with named columns, read back
    as CSV with the same poses."""
    est, _, e, _ = _files(tmp_path)
    rows = est.read_text().splitlines()
    t = [r.split()[0] for r in rows if not r.startswith("#")]
    data = [r for r in rows if not r.startswith("#")]
    data[5] = " ".join([t[4]] + data[5].split()[1:])
    data[9] = " ".join([t[8]] + data[9].split()[1:])
    comma = tmp_path / "comma.txt"
    comma.write_text("\n".join(",".join(r.split()) for r in data) + "\n")
    capsys.readouterr()
    out = tmp_path / "out.csv"
    assert main(["smooth", str(comma), str(out), "--filter", "loess", "--window", "5",
                 "--quiet"]) == 0  # fmt: skip
    assert "2 duplicate timestamps" in capsys.readouterr().err
    back = io.read(out)
    assert back.format == "csv" and len(back.Q) == len(data)


def test_smooth_writes_a_file_back_as_it_came(tmp_path, capsys):
    """Issue 56: a space-separated file with a one-line header (read as CSV: the header names
    its columns) and comments, smoothed by the command line: the output has the input's
    header, separator, column order (``qw`` last), stamps as written and comments where they
    stood; only the pose fields are new."""
    est, _, e, _ = _files(tmp_path)
    data = [r for r in est.read_text().splitlines() if not r.startswith("#")]
    text = ["# from a phone", "time tx ty tz qx qy qz qw", *data[:30], "# a pause", *data[30:]]
    src = tmp_path / "phone.txt"
    src.write_text("\n".join(text) + "\n")
    out = tmp_path / "smoothed.txt"
    assert main(["smooth", str(src), str(out), "--filter", "loess", "--window", "5",
                 "--quiet"]) == 0  # fmt: skip
    got = out.read_text().splitlines()
    assert len(got) == len(text)
    for a, b in zip(text, got, strict=True):
        if a.startswith(("#", "time")):
            assert a == b
        else:
            assert len(b.split(" ")) == 8 and b.split(" ")[0] == a.split(" ")[0], (a, b)
    back = io.read(out)
    assert back.format == "csv" and back.layout.slots == io.tum.SLOTS
    assert not np.allclose(back.Q, e.Q, atol=1e-4)  # (smoothed)


def test_every_argument_has_help_with_its_default():
    """Every positional and option of every command has a help line, and one whose default
    is a value (not none or off) names it."""
    import argparse

    from dqjax.cli import parser

    sub = next(a for a in parser()._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, sp in sub.choices.items():
        for a in sp._actions:
            shown = a.default not in (None, False, argparse.SUPPRESS)
            if not a.help or (shown and str(a.default) not in a.help):
                missing.append(f"{name} {a.option_strings or a.dest}")
    assert not missing, missing


def test_kitti_times_follow_one_naming_rule_found_by_every_command(tmp_path, capsys):
    """``io.times_path``: OUT's name with its extension replaced by ``.times.txt``. A KITTI
    output gets it whether ``--out-format kitti`` says so or the input is KITTI with times;
    ``smooth``, ``eval`` and the others find it beside a KITTI input without ``--times``."""
    est, gt, e, g = _files(tmp_path)
    out = tmp_path / "lo.kitti"
    assert main(["smooth", str(est), "-o", str(out), "--out-format", "kitti", "--filter",
                 "loess", "--window", "5", "--quiet"]) == 0  # fmt: skip
    times = tmp_path / "lo.times.txt"
    assert io.times_path(out) == str(times) and times.is_file()
    capsys.readouterr()
    # found beside it: smoothing the KITTI file again keeps its times, and writes them too
    again = tmp_path / "again.txt"
    assert main(["smooth", str(out), str(again), "--filter", "loess", "--window", "5",
                 "--quiet"]) == 0  # fmt: skip
    assert f"its times from {times}" in capsys.readouterr().err
    np.testing.assert_allclose(io.read(again, "kitti", times=tmp_path / "again.times.txt").t,
                               e.t, rtol=0, atol=1e-9)  # fmt: skip
    # and dqjax eval matches it by time against the TUM truth
    r = _json(capsys, ["eval", str(out), str(gt), "--json"])
    assert "associated within" in r["association"] and r["matched"] == len(e.t)


def test_kitti_output_keeps_its_times_beside_it(tmp_path, capsys):
    """``--out-format kitti`` writes the times file beside the poses (a KITTI file holds no
    times), refused before any work where it exists; read back, the times are the input's."""
    est, _, e, _ = _files(tmp_path)
    out = tmp_path / "poses.txt"
    argv = ["smooth", str(est), str(out), "--out-format", "kitti", "--filter", "loess",
            "--window", "5", "--quiet"]  # fmt: skip
    capsys.readouterr()
    assert main(argv) == 0
    times = tmp_path / "poses.times.txt"
    assert f"its times in {times}" in capsys.readouterr().out
    back = io.read(out, "kitti", times=times)
    np.testing.assert_allclose(back.t, e.t, rtol=0, atol=1e-9)
    out.unlink()
    assert main(argv) == 2 and "poses.times.txt exists" in capsys.readouterr().err
    assert not out.exists()


def _evo(tool, fmt, gt, est, *extra):
    """``evo_ape``/``evo_rpe`` on the files with ``extra`` flags: the RMSE, mean, median and
    max of its statistic, at full precision (from its saved results), and its count."""
    import io as _io
    import tempfile
    import zipfile

    res = pathlib.Path(tempfile.mkdtemp()) / f"{est.stem}_{tool}.zip"  # never beside the data
    subprocess.run([shutil.which(tool), fmt, str(gt), str(est), *extra, "--save_results",
                    str(res), "--no_warnings"], check=True, capture_output=True, text=True,
                   timeout=300)  # fmt: skip
    with zipfile.ZipFile(res) as z:
        stats = json.loads(z.read("stats.json"))
        n = len(np.load(_io.BytesIO(z.read("error_array.npy"))))
    return stats["rmse"], stats["mean"], stats["median"], stats["max"], n


def _ours(s):
    return s["rmse"], s["mean"], s["median"], s["max"], s["n"]


# each case: dqjax eval's options, the figure, evo's tool and options, and whether the
# estimate and the truth swap places (a dense "estimate" against a sparse reference)
EVO_CASES = {
    "ape_unaligned": ([], "ate_t", "evo_ape", [], False),
    "ape_se3": (["--align", "se3"], "ate_t", "evo_ape", ["-a"], False),
    "ape_sim3_rotation": (
        ["--align", "sim3"],
        "ate_r",
        "evo_ape",
        ["-as", "-r", "angle_deg"],
        False,
    ),
    "ape_origin": (["--align", "origin"], "ate_t", "evo_ape", ["--align_origin"], False),
    "rpe_10_consecutive": (["--delta", "10"], "rpe_t", "evo_rpe", ["--delta", "10"], False),
    "rpe_10_all_pairs": (
        ["--delta", "10", "--all-pairs"],
        "rpe_t",
        "evo_rpe",
        ["--delta", "10", "--all_pairs"],
        False,
    ),
    "rpe_rotation": (
        ["--delta", "3"],
        "rpe_r",
        "evo_rpe",
        ["--delta", "3", "-r", "angle_deg"],
        False,
    ),
    "rpe_distance": (
        ["--delta-distance", "0.5"],
        "rpe_t",
        "evo_rpe",
        ["--delta", "0.5", "--delta_unit", "m"],
        False,
    ),
    "rpe_distance_reference": (
        ["--delta-distance", "0.5", "--pairs-from-reference"],
        "rpe_t",
        "evo_rpe",
        ["--delta", "0.5", "--delta_unit", "m", "--pairs_from_reference"],
        False,
    ),
    "rpe_distance_all_pairs": (
        ["--delta-distance", "0.5", "--all-pairs"],
        "rpe_t",
        "evo_rpe",
        ["--delta", "0.5", "--delta_unit", "m", "--all_pairs"],
        False,
    ),
    "dense_estimate": (["--align", "se3"], "ate_t", "evo_ape", ["-a"], True),
}


@pytest.fixture(scope="module")
def evo_pairs(tmp_path_factory):
    """Two pairs of TUM files: a synthetic one (a 100 Hz truth, a 30 Hz estimate with a
    jittering clock, 5-15 ms off; in its own frame) and, with the shared data, TUM RGB-D
    fr2/desk's ORB-SLAM2 run and its 100 Hz truth (evo's own test files)."""
    folder = tmp_path_factory.mktemp("evo")
    rng = np.random.default_rng(9)
    G, E = truth_and_noisy(rng, 1500, noise=0.01, speed=0.01)
    tg = 1305031102.0 + np.arange(1500) / 100
    keep = np.arange(0, 1500, 3)
    te = tg[keep] + rng.uniform(-0.012, 0.012, len(keep))
    R0 = Rotation.from_rotvec([0.3, -0.2, 0.5])  # the estimate's own frame
    R, p = _rt(E[keep])
    rq = (R0 * Rotation.from_matrix(R)).as_quat()
    Em = io.common.dq_from_rt(rq[:, [3, 0, 1, 2]], 1.3 * R0.apply(p) + [1.0, -2.0, 0.5])
    out = {"synthetic": (folder / "est.tum", folder / "gt.tum")}
    io.write_tum(out["synthetic"][0], te, Em)
    io.write_tum(out["synthetic"][1], tg, G)
    if data.DATA.is_dir() or os.environ.get("CI"):
        est = folder / "orb.tum"
        est.write_bytes(data.data_file("tum_rgbd/freiburg2_desk_orbslam_estimate.tum").read_bytes())
        out["tum_rgbd"] = (est, data.data_file("tum_rgbd/freiburg2_desk_groundtruth.tum"))
    return out


@pytest.mark.skipif(shutil.which("evo_ape") is None, reason="evo is not installed (the dev extra)")
@pytest.mark.parametrize("pair", ["synthetic", pytest.param("tum_rgbd", marks=pytest.mark.slow)])
@pytest.mark.parametrize("case", list(EVO_CASES))
def test_eval_gives_evos_numbers(evo_pairs, capsys, pair, case):
    """``dqjax eval EST GT`` and ``evo_ape`` / ``evo_rpe`` 1.38 with the same options (each
    with its defaults where none is given): the same RMSE, mean, median and max within 1e-4
    relative and the same count, for the alignments (none, se3, sim3, origin), the RPE's
    consecutive and all pairs over frames and a distance (along either path), the rotation
    figures, and a dense estimate against a sparse reference (evo's association counts each
    reference sample once: the truth of fr2/desk against its ORB run)."""
    if pair not in evo_pairs:
        pytest.skip(f"real-data folder {data.DATA} not found: {data.WHERE}")
    est, gt = evo_pairs[pair]
    ours, key, tool, theirs, swap = EVO_CASES[case]
    if swap:
        est, gt = gt, est
    r = _json(capsys, ["eval", str(est), str(gt), "--json", *ours])
    want = _evo(tool, "tum", gt, est, *theirs)
    np.testing.assert_allclose(_ours(r[key])[:4], want[:4], rtol=1e-4)
    assert r[key]["n"] == want[4]
    if swap:  # one pair per sample of the sparser side
        assert r["matched"] == want[4] <= len(io.read(gt).t) < len(io.read(est).t)


@pytest.mark.skipif(shutil.which("evo_ape") is None, reason="evo is not installed (the dev extra)")
@needs_data
def test_eval_of_a_recordings_topics_as_evo_associates_them(capsys):
    """The shared MCAP's ``/odom`` (dense) against its ``/amcl_pose`` (sparse) within 0.05 s:
    the pairs and the APE of evo's own association and metric (its Python API on the poses
    dqjax read: evo reads MCAP only with ``rosbags``), and ``dqjax eval``'s."""
    from evo.core import metrics as evo_metrics
    from evo.core import sync
    from evo.core.trajectory import PoseTrajectory3D

    bag = data.data_file("ros/nav2_turtlebot.mcap")
    r = _json(capsys, ["eval", f"{bag}:/odom", f"{bag}:/amcl_pose", "--tol", "0.05", "--json"])
    trajs = []
    for topic in ("/amcl_pose", "/odom"):
        tr = io.read_bag(bag, topic).poses
        R, p = _rt(tr.Q)
        q = Rotation.from_matrix(R).as_quat()[:, [3, 0, 1, 2]]
        trajs.append(PoseTrajectory3D(positions_xyz=p, orientations_quat_wxyz=q,
                                      timestamps=np.asarray(tr.t)))  # fmt: skip
    ref, est = sync.associate_trajectories(*trajs, max_diff=0.05)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    st = ape.get_all_statistics()
    assert r["matched"] == ref.num_poses
    want = (st["rmse"], st["mean"], st["median"], st["max"], ref.num_poses)
    np.testing.assert_allclose(_ours(r["ate_t"])[:4], want[:4], rtol=1e-4)


KITTI00 = data.DATA / "kitti"


@pytest.mark.skipif(shutil.which("evo_ape") is None, reason="evo is not installed (the dev extra)")
@pytest.mark.parametrize("pair", ["synthetic", "kitti00"])
def test_kitti_files_by_index_and_the_rpe_over_a_distance_as_evo(tmp_path, capsys, pair):
    """KITTI files without times: compared pose by pose, as evo does; the APE (no alignment,
    evo's default for KITTI; and rigid) and the RPE over consecutive pairs a distance of the
    path apart (``evo_rpe kitti GT EST --delta D --delta_unit m``; KITTI's 10 m on KITTI 00)
    equal evo's within 1e-4 relative (evo takes the pairs along the estimate's path), on a
    synthetic pair and on evo's KITTI 00 files (``KITTI_00_gt.txt``, ``KITTI_00_ORB.txt``
    in the data folder's ``kitti/``, an optional set: skipped with the reason where it is
    not there). Different lengths without times: refused."""
    if pair == "kitti00":
        gt, est = KITTI00 / "KITTI_00_gt.txt", KITTI00 / "KITTI_00_ORB.txt"
        if not (gt.is_file() and est.is_file()):
            pytest.skip(f"evo's KITTI 00 files are not in {KITTI00} (an optional data set)")
        G, E, D = io.read(gt, "kitti").Q, io.read(est, "kitti").Q, 10.0
    else:
        rng = np.random.default_rng(10)
        G, E = truth_and_noisy(rng, 600, noise=0.01, speed=0.02)
        gt, est = tmp_path / "gt.txt", tmp_path / "est.txt"
        io.write(gt, None, G, "kitti")
        io.write(est, None, E, "kitti")
        step = float(np.median(np.linalg.norm(np.diff(_rt(G)[1], axis=0), axis=1)))
        D = round(40 * step, 3)  # some forty steps of the path
    for ours, theirs in [
        (["--align", "none"], ("evo_ape", [])),
        (["--align", "se3"], ("evo_ape", ["-a"])),
        (["--delta-distance", str(D)], ("evo_rpe", ["--delta", str(D), "--delta_unit", "m"])),
    ]:
        capsys.readouterr()
        assert main(["eval", str(est), str(gt), "--format", "kitti", "--truth-format", "kitti",
                     "--json", *ours]) == 0  # fmt: skip
        r = json.loads(capsys.readouterr().out)
        assert r["matched"] == len(E) and "by index" in r["association"]
        s = r["rpe_t"] if theirs[0] == "evo_rpe" else r["ate_t"]
        want = _evo(theirs[0], "kitti", gt, est, *theirs[1])
        np.testing.assert_allclose(_ours(s)[:4], want[:4], rtol=1e-4)
        assert s["n"] == want[4]
    if pair == "kitti00":
        return
    short = tmp_path / "short.txt"
    io.write(short, None, E[:500], "kitti")
    assert main(["eval", str(short), str(gt), "--format", "kitti", "--truth-format", "kitti"]) == 2
    assert "EST has 500 poses and GT 600" in capsys.readouterr().err


@pytest.mark.slow
def test_kitti_files_plot_and_tune_by_index(tmp_path, capsys):
    """``plot`` and ``tune`` take KITTI files without times as ``eval`` does: pose ``k``
    with pose ``k`` (the tuned bandwidths then in samples, as ``smooth`` reads such a file),
    or with their times files; one file timed and its pair not, or a times file too few,
    is refused in one line before any work."""
    rng = np.random.default_rng(11)
    G, E = truth_and_noisy(rng, 300, noise=0.01, speed=0.02)
    gt, est = tmp_path / "gt.txt", tmp_path / "est.txt"
    io.write(gt, None, G, "kitti")
    io.write(est, None, E, "kitti")
    times = tmp_path / "times.txt"
    times.write_text("".join(f"{0.1 * k:.6f}\n" for k in range(300)))
    fig = tmp_path / "fig.png"
    assert main(["plot", str(est), "--truth", str(gt), "-o", str(fig)]) == 0
    assert fig.stat().st_size > 1e4 and (tmp_path / "fig_errors.png").stat().st_size > 1e4
    fig2 = tmp_path / "fig2.png"
    assert main(["plot", str(est), "--truth", str(gt), "-o", str(fig2), "--times", str(times),
                 "--truth-times", str(times)]) == 0  # fmt: skip
    capsys.readouterr()
    assert main(["plot", str(est), "--truth", str(gt), "-o", str(tmp_path / "f3.png"),
                 "--times", str(times)]) == 2  # fmt: skip
    assert "gt.txt has no timestamps and its pair has" in capsys.readouterr().err
    assert not (tmp_path / "f3.png").exists()
    out = tmp_path / "tuned.json"
    assert main(["tune", str(est), "--truth", str(gt), "-o", str(out), "--steps", "3",
                 "--quiet"]) == 0  # fmt: skip
    text = capsys.readouterr().out
    assert "poses compared by index, bandwidths in samples" in text
    smoothed = tmp_path / "s.txt"
    assert main(["smooth", str(est), str(smoothed), "--params", str(out)]) == 0
    S = io.read(smoothed, "kitti").Q
    i = np.arange(299)
    assert rpe_oracle(S, G, i, i + 1)[1] < 0.5 * rpe_oracle(E, G, i, i + 1)[1]
    assert main(["tune", str(est), "--truth", str(gt), "-o", str(tmp_path / "t2.json"),
                 "--times", str(times), str(times)]) == 2  # fmt: skip
    assert "--times: 2 times files for 1 files" in capsys.readouterr().err


def test_each_bad_file_is_named_with_what_to_do(tmp_path, capsys, monkeypatch):
    """Files a new user gave, named as they gave them (relative to the folder they are in):
    exit 2 and one line that names the file, the problem and the remedy: a binary file, an
    empty one, one pose, timestamps all equal, a KITTI times file short of its poses, a
    recording that is not there and a folder that is no ROS 2 bag."""
    monkeypatch.chdir(tmp_path)
    pathlib.Path("bin.tum").write_bytes(bytes(range(128, 256)) * 8)
    pathlib.Path("empty.tum").write_text("# only a comment\n")
    pathlib.Path("one.tum").write_text("1.0 0 0 0 0 0 0 1\n")
    pathlib.Path("same.tum").write_text("".join(f"5.0 {0.1 * i} 0 0 0 0 0 1\n" for i in range(20)))
    row = lambda z: f"1 0 0 0 0 1 0 0 0 0 1 {z}\n"
    pathlib.Path("k.txt").write_text("".join(row(0.1 * i) for i in range(50)))
    pathlib.Path("k_times.txt").write_text("".join(f"{0.1 * i}\n" for i in range(10)))
    pathlib.Path("adir").mkdir()
    cases = [
        (["smooth", "bin.tum", "o.tum"], "bin.tum: not a text file (byte 0 is not UTF-8): give"),
        (["smooth", "empty.tum", "o.tum"], "empty.tum: no poses (an empty file, or only comments)"),
        (["smooth", "one.tum", "o.tum"], "one.tum: 1 pose; the default filter chooses from at "
         "least 7: give a longer trajectory (or name a filter"),
        (["smooth", "same.tum", "o.tum"], "same.tum: its 20 timestamps are all equal (5 s), so "
         "they span no time: give the poses' own times, or --no-timestamps"),
        (["smooth", "k.txt", "o.txt", "--times", "k_times.txt"], "k_times.txt: 10 times for 50 "
         "poses: give the times file of these poses"),
        (["topics", "nope.bag"], "nope.bag: no such file or folder (a recording"),
        (["topics", "adir"], "adir: a folder without metadata.yaml, so not a ROS 2 bag: name"),
    ]  # fmt: skip
    for argv, want in cases:
        capsys.readouterr()
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert err.endswith("\n") and want in err.splitlines()[-1], (argv, err)
        assert err.splitlines()[-1].startswith("dqjax: error: "), err
    assert not any(pathlib.Path(p).exists() for p in ("o.tum", "o.txt"))


def test_bad_input_is_refused_in_one_line_before_any_work(tmp_path, capsys):
    """Each bad setting or input of ``dqjax smooth``: exit 2, one line that names the input
    and the problem, nothing else printed (not the input's format first) and no output."""
    est, *_ = _files(tmp_path)
    one = tmp_path / "one.tum"
    one.write_text("\n".join(est.read_text().splitlines()[:2]) + "\n")  # its header, a pose
    short = tmp_path / "short.tum"
    short.write_text("\n".join(est.read_text().splitlines()[:4]) + "\n")
    bad_json = tmp_path / "bad.json"
    bad_json.write_text('{"format": "dqjax.filter", "version": 2, "class": "Loess"}')
    out = tmp_path / "out.tum"
    cases = [
        (["--params", str(tmp_path / "nope.json")], "nope.json: No such file"),
        (["--params", str(bad_json)], "bad.json: Loess settings must be"),
        (["--filter", "loess", "--bandwidth", "-1"], "--bandwidth must be positive"),
    ]
    for extra, want in cases:
        capsys.readouterr()
        assert main(["smooth", str(est), str(out), *extra]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and want in err and not out.exists(), (extra, err)
    few = "short.tum: 3 poses; the default filter chooses from at least 7"
    for path, want in ((one, "one.tum: 1 pose; smoothing needs at least 2"), (short, few)):
        extra = ["--filter", "loess", "--window", "3"] if path is one else []
        capsys.readouterr()
        assert main(["smooth", str(path), str(out), *extra]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and want in err and not out.exists(), err


def test_a_stream_of_another_format_says_so_once(tmp_path, capsys):
    """``dqjax stream`` on a KITTI file, a CSV file with its header and a comma-separated
    EuRoC-like file: exit 2 with one line that names the file, its first data line and
    the format it looks like (it warned once a line, thousands of times, then failed)."""
    rows = "".join("1 0 0 0 0 1 0 0 0 0 1 %g\n" % (0.1 * i) for i in range(300))
    (tmp_path / "k.txt").write_text("# a KITTI file\n" + rows)
    (tmp_path / "h.csv").write_text("t,x,y,z,qw,qx,qy,qz\n1,0,0,0,1,0,0,0\n")
    (tmp_path / "e.csv").write_text("".join(f"{i},0,0,0,1,0,0,0,0,0,0\n" for i in range(9)))
    for name, line, kind in (("k.txt", 2, "12 numbers, a KITTI row"),
                             ("h.csv", 1, "a header line (a CSV file?)"),
                             ("e.csv", 1, "11 comma-separated numbers")):  # fmt: skip
        capsys.readouterr()
        assert main(["stream", str(tmp_path / name), "--lag", "0.2"]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and f"{name}:{line}: {kind}" in err, err
        assert "dqjax stream reads TUM lines" in err


def test_nanosecond_stamps_are_said_and_kept(tmp_path, capsys):
    """``dqjax smooth`` of a TUM file with epoch nanosecond stamps: it says so, smooths over
    seconds (a bandwidth of a fraction of a second, not 1e8 s) and writes the stamps back
    as they were."""
    rng = np.random.default_rng(2)
    n = 200
    Q = curved(rng, n, noise=0.01)
    ns = 1_400_000_000_000_000_000 + 50_000_000 * np.arange(n, dtype=np.int64)
    io.write_tum(tmp_path / "s.tum", ns / 1e9, Q)
    lines = (tmp_path / "s.tum").read_text().splitlines()
    body = [ln for ln in lines if not ln.startswith("#")]
    (tmp_path / "ns.tum").write_text("".join(f"{k} {' '.join(ln.split()[1:])}\n"
                                             for k, ln in zip(ns, body, strict=True)))  # fmt: skip
    capsys.readouterr()
    assert main(["smooth", str(tmp_path / "ns.tum"), str(tmp_path / "out.tum"), "--quiet"]) == 0
    cap = capsys.readouterr()
    assert "its timestamps are nanoseconds (the first 1400000000000000000)" in cap.err
    out = [ln.split()[0] for ln in (tmp_path / "out.tum").read_text().splitlines()
           if not ln.startswith("#")]  # fmt: skip
    assert out == [str(k) for k in ns]
    assert "e+08 s" not in cap.out and "e+07 s" not in cap.out, cap.out


@pytest.mark.skipif(shutil.which("evo_res") is None, reason="evo is not installed (the dev extra)")
def test_results_files_are_read_by_evo_res(tmp_path, capsys):
    """``dqjax eval EST1 EST2 EST3 --truth GT --save-results DIR``: one table, a row each,
    whose figures are each estimate's own ``dqjax eval EST GT``; the three results files,
    read by ``evo_res`` itself (its table saved as CSV), give the same RMSE, mean, median
    and max (1e-9) and evo's std, min and sse of the same errors; a results file that
    exists is refused before any work, and replaced with --force."""
    rng = np.random.default_rng(9)
    G, _ = truth_and_noisy(rng, 120, noise=0.01)
    t = 1403636579.0 + 0.05 * np.arange(120)
    io.write_tum(tmp_path / "gt.tum", t, G)
    names = ["a", "b", "c"]
    for k, name in enumerate(names):
        _, E = truth_and_noisy(np.random.default_rng(20 + k), 120, noise=0.005 * (k + 1))
        io.write_tum(tmp_path / f"{name}.tum", t, E)
    ests = [str(tmp_path / f"{n}.tum") for n in names]
    res = tmp_path / "res"
    args = ["eval", *ests, "--truth", str(tmp_path / "gt.tum"), "--align", "se3"]
    both = _json(capsys, [*args, "--json", "--save-results", str(res)])
    capsys.readouterr()
    assert main(args) == 0
    table = capsys.readouterr().out.splitlines()
    for name, row in zip(names, both["estimates"], strict=True):
        one = _json(capsys, ["eval", str(tmp_path / f"{name}.tum"), str(tmp_path / "gt.tum"),
                             "--align", "se3", "--json"])  # fmt: skip
        assert row["ate_t"] == one["ate_t"] and row["rpe_r"] == one["rpe_r"]
        line = next(ln for ln in table if ln.startswith(f"{name} "))
        assert f"{one['ate_t']['rmse']:.6g}" in line and f"{one['rpe_t']['rmse']:.6g}" in line
    out = subprocess.run(["evo_res", *sorted(str(p) for p in res.glob("*.zip")), "--no_warnings",
                          "--save_table", str(tmp_path / "t.csv")], capture_output=True,
                         text=True)  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = (tmp_path / "t.csv").read_text().splitlines()
    cols = rows[0].split(",")
    for name, row in zip(names, both["estimates"], strict=True):
        vals = dict(zip(cols[1:], map(float, next(r for r in rows if r.startswith(f"{name},"))
                                      .split(",")[1:]), strict=True))  # fmt: skip
        for k in ("rmse", "mean", "median", "max"):
            assert abs(vals[k] - row["ate_t"][k]) <= 1e-9, (name, k)
        assert abs(vals["std"] - row["ate_t"]["std"]) <= 1e-9
        n = row["matched"]
        assert abs(vals["sse"] - n * row["ate_t"]["rmse"] ** 2) <= 1e-9 * max(1, vals["sse"])
    assert f"{both['estimates'][0]['ate_t']['rmse']:.6f}"[:8] in out.stdout + out.stderr
    capsys.readouterr()
    assert main([*args, "--save-results", str(res)]) == 2
    assert "a.zip exists; pass --force" in capsys.readouterr().err
    assert main([*args, "--save-results", str(res), "--force"]) == 0
