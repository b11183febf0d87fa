"""Poses far from the origin (:mod:`dqjax.engine.frame`): every filter commutes with a change
of the world frame, and float64 input keeps its precision at georeferenced coordinates. The
oracle moves poses with a Hamilton product written here in NumPy."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest

import dqjax
from dqjax import filters
from tests.trajectories import truth_and_noisy

UTM = np.array([4.6e5, 5.4e6, 163.0])  # metres: a georeferenced origin
TURN = np.radians(30.0)  # about the vertical


def _qmul(p, q):
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack([pw * qw - px * qx - py * qy - pz * qz, pw * qx + px * qw + py * qz - pz * qy,
                     pw * qy - px * qz + py * qw + pz * qx, pw * qz + px * qy - py * qx + pz * qw],
                    -1)  # fmt: skip


def _conj(q):
    return q * np.array([1.0, -1, -1, -1])


def _rt(Q):
    """Rotation (unit quaternion, w >= 0) and position ``t = 2 s r*`` of poses (N, 8)."""
    r = Q[..., :4] / np.linalg.norm(Q[..., :4], axis=-1, keepdims=True)
    return r * np.where(r[..., :1] < 0, -1, 1), 2 * _qmul(Q[..., 4:], _conj(Q[..., :4]))[..., 1:]


def _moved(Q):
    """Poses (N, 8) moved by the world-frame change ``x -> Rz x + UTM``, in float64."""
    r, t = _rt(np.asarray(Q, np.float64))
    rz = np.array([np.cos(TURN / 2), 0.0, 0.0, np.sin(TURN / 2)])
    r2 = _qmul(np.broadcast_to(rz, r.shape), r)
    tq = np.concatenate([np.zeros(t.shape[:-1] + (1,)), t], -1)
    t2 = _qmul(_qmul(np.broadcast_to(rz, r.shape), tq), _conj(np.broadcast_to(rz, r.shape)))
    t2 = t2[..., 1:] + UTM
    s2 = 0.5 * _qmul(np.concatenate([np.zeros(t2.shape[:-1] + (1,)), t2], -1), r2)
    return np.concatenate([r2, s2], -1)


def _gap(A, B):
    """Largest position distance and rotation angle (degrees) between poses A and B."""
    ra, ta = _rt(np.asarray(A, np.float64))
    rb, tb = _rt(np.asarray(B, np.float64))
    d = _qmul(_conj(ra), rb)
    ang = 2 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))
    return float(np.max(np.linalg.norm(ta - tb, axis=-1))), float(np.degrees(np.max(ang)))


FILTERS = {
    "default": None,
    "loess": filters.Loess(19),
    "pca": filters.PCA(11),
    "wpca split": filters.WPCA(11, space="split"),
    "irls": filters.IRLS(11),
    "kalman rts": filters.Kalman(rts=True),
}


@pytest.mark.parametrize("name", list(FILTERS))
def test_every_filter_commutes_with_a_far_world_frame(name):
    """x64 (the suite's setting): a trajectory moved 5.4e6 m away and turned, smoothed,
    equals the one smoothed at the origin, then moved, within 1e-6 m (the floor)."""
    rng = np.random.default_rng(5)
    _, noisy = truth_and_noisy(rng, 300, noise=0.01, speed=0.05)
    t = np.arange(300) * 0.05
    f = FILTERS[name]
    at_origin = np.asarray(dqjax.smooth(noisy, f, timestamps=t), np.float64)
    far = np.asarray(dqjax.smooth(_moved(noisy), f, timestamps=t), np.float64)
    metres, degrees = _gap(far, _moved(at_origin))
    assert metres < 1e-6 and degrees < 1e-6, (metres, degrees)


@pytest.mark.slow  # quick tier: a secondary property (issue 55)
def test_float64_input_keeps_its_precision_without_x64():
    """With JAX in float32 (a fresh process, x64 off): float64 poses at UTM coordinates come
    back as float64 NumPy, within 1e-4 m and 1e-4 degrees of the same poses smoothed at
    the origin and moved (the default and a Loess, and ``dqjax smooth`` from file to file,
    the file's decimals kept), where float32 alone moves them by decimetres; an exact motion
    the default leaves alone comes back as it went in, to the bit; and a float32 array that
    far out gets a warning naming the remedy."""
    code = textwrap.dedent(
        """
        import warnings, numpy as np, dqjax, jax
        from dqjax import filters
        from tests.test_frame import _moved, _gap
        from tests.trajectories import truth_and_noisy
        assert not jax.config.jax_enable_x64
        rng = np.random.default_rng(5)
        _, noisy = truth_and_noisy(rng, 300, noise=0.01, speed=0.05)
        t = np.arange(300) * 0.05
        for f in (None, filters.Loess(19)):
            far = dqjax.smooth(_moved(noisy), f, timestamps=t)
            assert isinstance(far, np.ndarray) and far.dtype == np.float64, type(far)
            print(*_gap(far, _moved(np.asarray(dqjax.smooth(noisy, f, timestamps=t)))))
        import os, tempfile
        from dqjax import io
        from dqjax.cli import main
        d = tempfile.mkdtemp()
        io.write(os.path.join(d, "far.tum"), t, _moved(noisy))
        assert main(["smooth", os.path.join(d, "far.tum"), os.path.join(d, "out.tum")]) == 0
        out = io.read(os.path.join(d, "out.tum"))
        print(*_gap(out.Q, _moved(np.asarray(dqjax.smooth(noisy, timestamps=t)))))
        from dqjax import dualquat as dq
        exact = _moved(np.asarray(dq.exp(np.arange(300)[:, None] * np.array([0.01, 0, 0.02, 0.05,
                                                                         0, 0.01]))))
        print(int(np.array_equal(dqjax.smooth(exact, timestamps=t), exact)))
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            dqjax.smooth(_moved(noisy).astype(np.float32), filters.Loess(19), timestamps=t,
                         normalize=True)
        print(sum("float64 NumPy array" in str(x.message) for x in w))
        """
    )
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "JAX_ENABLE_X64": "0", "PYTHONPATH": root}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, cwd=root, timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    lines = [x for x in out.stdout.split("\n") if x.strip()]
    for line in (lines[0], lines[1], lines[-3]):  # the default, a Loess, the command line
        metres, degrees = map(float, line.split())
        assert metres < 1e-4 and degrees < 1e-4, line
    assert lines[-2] == "1"  # an exact motion far out, which the default leaves: the input
    assert int(lines[-1]) == 1


def test_float32_far_from_the_origin_is_warned_about():
    """A float32 array whose coordinates round coarser than its motion: one warning that
    names the remedy; the same poses near the origin: none."""
    rng = np.random.default_rng(6)
    _, noisy = truth_and_noisy(rng, 100, noise=0.01, speed=0.05)
    with pytest.warns(UserWarning, match="float64 NumPy array"):
        dqjax.smooth(_moved(noisy).astype(np.float32), filters.Loess(11), normalize=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        dqjax.smooth(noisy.astype(np.float32), filters.Loess(11), normalize=True)


@pytest.mark.slow
def test_a_jitted_closure_over_a_long_jax_array_is_checked_and_runs():
    """``jit`` of a function of the filter that closes over a float32 ``jax.Array`` of
    70,000 poses (more than the stretch the precision check reads): it runs and gives the
    eager call's poses; far from the origin the check still warns."""
    import jax

    rng = np.random.default_rng(7)
    _, noisy = truth_and_noisy(rng, 70_000, noise=0.01, speed=0.05)
    Q = jax.numpy.asarray(noisy.astype(np.float32))
    f = filters.Loess(5)
    got = np.asarray(jax.jit(lambda g: dqjax.smooth(Q, g))(f))
    np.testing.assert_allclose(got, np.asarray(dqjax.smooth(Q, f)), atol=1e-3)  # float32, ~100 out
    far = jax.numpy.asarray(_moved(noisy[:2000]).astype(np.float32))
    with pytest.warns(UserWarning, match="float64 NumPy array"):
        jax.jit(lambda g: dqjax.smooth(far, g, normalize=True))(f)
