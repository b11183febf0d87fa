from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from scipy.linalg import expm, logm

from dqjax import dualquat as dq
from dqjax import manifold
from tests import trajectories
from tests.conftest import tol
from tests.jitted import jdq
from tests.oracles import (
    dq_exp_series,
    dq_from_matrix,
    random_poses,
    same_pose,
    se3_exp_half,
    se3_log_half,
)
from tests.strategies import BATCH_SHAPES, tangents

SET = settings(max_examples=30, deadline=None)
jexp, jlog = jax.jit(dq.exp), jax.jit(dq.log)


def scale_of(xi):
    """Error budget relative to the magnitude (translations up to 10)."""
    return 1.0 + np.abs(xi).max()


@SET
@given(tangents())
def test_exp_matches_maclaurin_series(xi):
    for dtype in (np.float32, np.float64):
        x = xi.astype(dtype)
        out = np.asarray(jexp(x))
        assert out.dtype == dtype and out.shape == (*xi.shape[:-1], 8)
        ref = np.array([dq_exp_series(v) for v in x.reshape(-1, 6).astype(np.float64)])
        err = np.abs(out.reshape(-1, 8) - ref).max()
        assert err <= tol(dtype, scale_of(x)), err


def test_the_test_builders_closed_form_matches_exp_and_the_series():
    """``tests/trajectories.py`` builds every filter test's input with its own NumPy
    exponential and product: they are dqjax's (f64) and the Maclaurin series', from the
    identity and the series' switch at 1e-3 to a 3-radian half angle."""
    rng = np.random.default_rng(0)
    xi = np.concatenate([rng.normal(size=(50, 6)) * s for s in (1e-8, 9e-4, 1.1e-3, 0.3, 3.0)])
    xi[0] = 0.0
    built = trajectories.exp(xi)
    np.testing.assert_allclose(built, np.asarray(jexp(xi)), atol=1e-13)
    for v, b in zip(xi[::10], built[::10], strict=True):
        np.testing.assert_allclose(b, dq_exp_series(v), atol=1e-11 * scale_of(v))
    P, Q = built[:125], built[125:]
    np.testing.assert_allclose(trajectories.mul(P, Q), np.asarray(jdq.mul(P, Q)), atol=1e-13)


@SET
@given(tangents(max_half_angle=np.pi / 2 - 1e-3))
def test_log_matches_matrix_logarithm(xi):
    Ms = [se3_exp_half(v) for v in xi.reshape(-1, 6)]
    Q64 = np.stack([dq_from_matrix(M) for M in Ms]).reshape(*xi.shape[:-1], 8)
    for dtype in (np.float32, np.float64):
        Q = Q64.astype(dtype)
        out = np.asarray(jlog(Q))
        assert out.dtype == dtype
        # the oracle sees the same (rounded) input, projected back onto the manifold
        Qr = np.asarray(jdq.normalize(Q.astype(np.float64))).reshape(-1, 8)
        ref = np.array([se3_log_half(np.asarray(jdq.to_matrix(q))) for q in Qr])
        err = np.abs(out.reshape(-1, 6) - ref).max()
        assert err <= tol(dtype, scale_of(ref)), err


@SET
@given(tangents())
def test_roundtrips(xi):
    for dtype in (np.float32, np.float64):
        x = xi.astype(dtype)
        Q = jexp(x)
        back = np.asarray(jexp(jlog(Q)))
        err = max(
            same_pose(a, b)
            for a, b in zip(back.reshape(-1, 8), np.asarray(Q).reshape(-1, 8), strict=True)
        )
        assert err <= tol(dtype, scale_of(x)), err
        # log(exp(xi)) == xi inside the injectivity radius (|a| < pi/2)
        inside = np.linalg.norm(x[..., :3], axis=-1) < np.pi / 2 - 1e-3
        d = np.abs(np.asarray(jlog(Q)) - x).max(axis=-1)
        assert np.all(d[inside] <= tol(dtype, 10 * scale_of(x)))


def test_log_is_canonical_and_pure_translation_has_no_axis(dtype):
    Q, _ = random_poses(np.random.default_rng(0), 10, np.pi, 3.0)
    Q = Q.astype(dtype)
    np.testing.assert_allclose(jdq.log(-Q), jdq.log(Q), atol=tol(dtype))
    t = np.array([1.0, -2.0, 0.5], dtype)
    P = jdq.from_rt(jnp.asarray([1, 0, 0, 0], dtype), t)
    np.testing.assert_allclose(jdq.log(P), np.concatenate([np.zeros(3), t / 2]), atol=tol(dtype))


def test_cubic_eqs_28_31_agree_with_closed_form(dtype):
    """Paper eqs. (28)-(31): exp(X) = a0 + a1 X + a2 X^2 + a3 X^3, omega = |a|."""
    rng = np.random.default_rng(1)
    from tests.oracles import dqmul

    for om in [0.3, 0.8, 1.5, 2.5, 3.0]:
        a = rng.normal(size=3)
        a *= om / np.linalg.norm(a)
        b = rng.normal(size=3) * 2
        X = np.concatenate([[0.0], a, [0.0], b])
        X2 = dqmul(X, X)
        X3 = dqmul(X2, X)
        one = np.eye(8)[0]
        a0 = (2 * np.cos(om) + om * np.sin(om)) / 2
        a1 = (3 * np.sin(om) - om * np.cos(om)) / (2 * om)
        a2 = np.sin(om) / (2 * om)
        a3 = (np.sin(om) - om * np.cos(om)) / (2 * om**3)
        ref = a0 * one + a1 * X + a2 * X2 + a3 * X3
        out = jdq.exp(jnp.asarray(np.concatenate([a, b]), dtype))
        np.testing.assert_allclose(out, ref, atol=tol(dtype, 10))


@pytest.mark.parametrize("shape", BATCH_SHAPES)
def test_mul_transform_inverse_match_matrices(dtype, shape):
    rng = np.random.default_rng(2)
    n = int(np.prod(shape)) if shape else 1
    P, MP = random_poses(rng, n, np.pi, 10.0)
    Q, MQ = random_poses(rng, n, np.pi, 10.0)
    P, Q = P.astype(dtype).reshape(*shape, 8), Q.astype(dtype).reshape(*shape, 8)
    PQ = jdq.mul(P, Q)
    assert PQ.dtype == dtype and PQ.shape == (*shape, 8)
    ref = MP @ MQ
    s = tol(dtype, 40)
    np.testing.assert_allclose(np.asarray(jdq.to_matrix(PQ)).reshape(-1, 4, 4), ref, atol=s)
    np.testing.assert_allclose(jdq.to_matrix(P).reshape(-1, 4, 4), MP, atol=s)
    pts = rng.normal(size=(n, 3)) * 5
    out = jdq.transform(P, pts.reshape(*shape, 3).astype(dtype))
    refp = np.einsum("nij,nj->ni", MP[:, :3, :3], pts) + MP[:, :3, 3]
    np.testing.assert_allclose(np.asarray(out).reshape(-1, 3), refp, atol=s * 5)
    np.testing.assert_allclose(
        np.asarray(jdq.to_matrix(jdq.inv(P))).reshape(-1, 4, 4), np.linalg.inv(MP), atol=s
    )
    np.testing.assert_allclose(jdq.inv(P), jdq.conj(P), atol=tol(dtype, 4))
    back = np.asarray(jdq.from_matrix(MP.astype(dtype)))
    for a, b in zip(back, P.reshape(-1, 8), strict=True):
        assert same_pose(a, np.asarray(b)) <= s


def test_from_matrix_at_180_degrees(dtype):
    rng = np.random.default_rng(3)
    for axis in [np.array([1.0, 0, 0]), np.array([0, 1.0, 1.0]) / np.sqrt(2), rng.normal(size=3)]:
        axis = axis / np.linalg.norm(axis)
        M = se3_exp_half(np.concatenate([axis * np.pi / 2, [0.0, 0.0, 0.0]]))
        M[:3, 3] = [1.0, 2.0, -3.0]
        Q = jdq.from_matrix(M.astype(dtype))
        np.testing.assert_allclose(jdq.to_matrix(Q), M, atol=tol(dtype, 20))


def test_normalize_satisfies_both_constraints(dtype):
    rng = np.random.default_rng(4)
    X = rng.normal(size=(50, 8)).astype(dtype) * 3
    Q = np.asarray(jdq.normalize(X), np.float64)
    np.testing.assert_allclose(np.linalg.norm(Q[:, :4], axis=-1), 1, atol=tol(dtype))
    np.testing.assert_allclose(np.sum(Q[:, :4] * Q[:, 4:], axis=-1), 0, atol=tol(dtype, 10))
    # a unit input is a fixed point
    P, _ = random_poses(rng, 5)
    np.testing.assert_allclose(jdq.normalize(P.astype(dtype)), P, atol=tol(dtype, 2))


def test_power_and_sclerp_against_matrix_exp_log(dtype):
    rng = np.random.default_rng(5)
    P0, M0 = random_poses(rng, 6, 2.5, 3.0)
    P1, M1 = random_poses(rng, 6, 2.5, 3.0)
    tau = rng.uniform(-0.5, 1.5, 6)
    out = jdq.sclerp(P0.astype(dtype), P1.astype(dtype), jnp.asarray(tau, dtype))
    for i in range(6):
        D = np.linalg.inv(M0[i]) @ M1[i]
        ref = M0[i] @ np.real(expm(tau[i] * logm(D)))
        np.testing.assert_allclose(jdq.to_matrix(out[i]), ref, atol=tol(dtype, 200))
    pw = jdq.power(P1.astype(dtype), jnp.asarray(tau, dtype))
    for i in range(6):
        ref = np.real(expm(tau[i] * logm(M1[i])))
        np.testing.assert_allclose(jdq.to_matrix(pw[i]), ref, atol=tol(dtype, 200))


def test_screw_roundtrip_and_meaning(dtype):
    rng = np.random.default_rng(6)
    P, M = random_poses(rng, 8, np.pi - 0.1, 2.0)
    P = P.astype(dtype)
    theta, d, l, m = jdq.to_screw(P)
    np.testing.assert_allclose(np.linalg.norm(l, axis=-1), 1, atol=tol(dtype, 4))
    np.testing.assert_allclose(np.sum(l * m, axis=-1), 0, atol=tol(dtype, 40))
    # the point on the axis p = l x m is fixed up to the axial shift d l
    p = np.cross(l, m)
    moved = np.asarray(jdq.transform(P, p.astype(dtype)))
    np.testing.assert_allclose(
        moved, p + np.asarray(d)[:, None] * np.asarray(l), atol=tol(dtype, 400)
    )
    back = jdq.from_screw(theta, d, l, m)
    for a, b in zip(np.asarray(back), np.asarray(P), strict=True):
        assert same_pose(a, b) <= tol(dtype, 100)
    # pure translation: theta 0, axis along t, no moment
    T = jdq.from_rt(jnp.asarray([1.0, 0, 0, 0], dtype), jnp.asarray([0, 3.0, 4.0], dtype))
    th, dd, ll, mm = jdq.to_screw(T)
    assert float(th) == 0.0
    np.testing.assert_allclose(dd, 5, atol=tol(dtype, 10))
    np.testing.assert_allclose(ll, [0, 0.6, 0.8], atol=tol(dtype, 10))
    np.testing.assert_allclose(mm, 0, atol=tol(dtype))


def test_distance_align_make_continuous(dtype):
    rng = np.random.default_rng(7)
    P, M = random_poses(rng, 5, 2.0, 2.0)
    Q, N = random_poses(rng, 5, 2.0, 2.0)
    ang, dist = jdq.distance(P.astype(dtype), Q.astype(dtype))
    from scipy.spatial.transform import Rotation

    ref_ang = (
        Rotation.from_matrix(M[:, :3, :3]).inv() * Rotation.from_matrix(N[:, :3, :3])
    ).magnitude()
    np.testing.assert_allclose(ang, ref_ang, atol=tol(dtype, 20))
    np.testing.assert_allclose(
        dist, np.linalg.norm(M[:, :3, 3] - N[:, :3, 3], axis=-1), atol=tol(dtype, 20)
    )
    signs = rng.choice([-1.0, 1.0], size=(5, 1))
    A = np.asarray(jdq.align((P * signs).astype(dtype), P.astype(dtype)))
    np.testing.assert_allclose(A, P, atol=tol(dtype))
    # a smooth trajectory with random sign flips is made continuous again
    xi = np.linspace(0, 1, 40)[:, None] * rng.normal(size=6) * 3
    traj = np.asarray(jdq.exp(xi.astype(dtype)))
    flipped = traj * rng.choice([-1.0, 1.0], size=(40, 1)).astype(dtype)
    cont = np.asarray(jdq.make_continuous(jnp.asarray(flipped)))
    ref = traj * np.sign(np.sum(traj[0] * cont[0]))
    np.testing.assert_allclose(cont, ref, atol=tol(dtype))
    # along another axis
    cont2 = np.asarray(jdq.make_continuous(jnp.asarray(flipped.T[None]).transpose(0, 2, 1), axis=1))
    np.testing.assert_allclose(cont2[0], cont, atol=0)


def test_manifold_maps_are_inverse(dtype):
    rng = np.random.default_rng(8)
    X, MX = random_poses(rng, 6, 2.0, 5.0)
    Y, MY = random_poses(rng, 6, 1.0, 5.0)
    Y = jdq.mul(X, Y)
    v = manifold.log_at(X.astype(dtype), np.asarray(Y).astype(dtype))
    back = np.asarray(manifold.exp_at(X.astype(dtype), v))
    for a, b in zip(back, np.asarray(Y), strict=True):
        assert same_pose(a, b) <= tol(dtype, 100)


SPECIAL = {
    "identity": np.array([1.0, 0, 0, 0, 0, 0, 0, 0]),
    "pure translation": np.array([1.0, 0, 0, 0, 0, 0.5, -1.0, 2.0]),
    "180 degrees": np.asarray(jdq.from_rt(np.array([0.0, 0, 0.6, 0.8]), np.array([1.0, 2, 3]))),
    "near double cover +": np.asarray(
        jdq.normalize(jdq.from_rt(np.array([1e-7, 0.6, 0.8, 0]), np.array([0.3, 0, -1.0])))
    ),
    "near double cover -": np.asarray(
        jdq.normalize(jdq.from_rt(np.array([-1e-7, 0.6, 0, 0.8]), np.array([0.3, 0, -1.0])))
    ),
    "tiny rotation": np.asarray(jdq.exp(np.array([1e-9, -2e-9, 0, 1.0, 0, 0]))),
}


@pytest.mark.parametrize("name", list(SPECIAL))
def test_gradients_finite_at_special_points(dtype, name):
    Q = jnp.asarray(SPECIAL[name], dtype)
    for what, J in zip(_JACOBIANS, _special_jacobians(Q), strict=True):
        assert np.all(np.isfinite(J)), (name, what)


_JACOBIANS = ("jacfwd log", "jacrev log", "jacfwd exp", "jacrev exp", "normalize", "power",
              "distance")  # fmt: skip


@jax.jit
def _special_jacobians(Q):
    """The Jacobians of ``_JACOBIANS`` at ``Q`` (exp's at ``log Q``): one program per dtype
    for every special point."""
    xi = dq.log(Q)
    out = [jax.jacfwd(dq.log)(Q), jax.jacrev(dq.log)(Q)]
    out += [jax.jacfwd(dq.exp)(xi), jax.jacrev(dq.exp)(xi)]
    for f in (
        dq.normalize,
        lambda q: dq.power(q, 0.3),
        lambda q: dq.distance(q, dq.identity(dtype=Q.dtype))[0],
    ):
        out.append(jax.jacrev(f)(Q))
    return out


_jexp = jax.jit(jax.jacfwd(dq.exp))
_moved_log = jax.jit(lambda Q, d: dq.log(dq.mul(Q, dq.exp(d))))
_jmoved = jax.jit(jax.jacrev(_moved_log, argnums=1))


def _fd_jac(f, x, h=1e-6):
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = h
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * h))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("regime", [1e-9, 1e-4, 0.3, 1.2, np.pi / 2 - 1e-3])
def test_exp_log_jacobians_match_finite_differences(regime):
    rng = np.random.default_rng(9)
    a = rng.normal(size=3)
    xi = np.concatenate([a / np.linalg.norm(a) * regime, rng.normal(size=3) * 2])
    np.testing.assert_allclose(_jexp(xi), _fd_jac(jdq.exp, xi), atol=1e-7)
    # log on the manifold: differentiate log(Q exp(delta)) wrt delta in the tangent space
    Q = np.asarray(jdq.exp(xi))
    g = lambda d: _moved_log(Q, d)
    np.testing.assert_allclose(_jmoved(Q, np.zeros(6)), _fd_jac(g, np.zeros(6)), atol=1e-7)
    # exp's Jacobian at zero is the identity embedding
    J0 = _jexp(np.zeros(6))
    ref = np.zeros((8, 6))
    ref[1:4, :3] = np.eye(3)
    ref[5:8, 3:] = np.eye(3)
    np.testing.assert_allclose(J0, ref, atol=1e-12)


def test_dtype_is_preserved_and_shapes_checked(dtype):
    Q = jdq.identity((2, 3), dtype=dtype)
    for out in (jdq.log(Q), jdq.exp(jdq.log(Q)), jdq.mul(Q, Q), jdq.normalize(Q), jdq.to_matrix(Q)):
        assert out.dtype == dtype
    with pytest.raises(ValueError, match=r"\(\.\.\., 8\)"):
        jdq.log(jnp.ones((3, 7), dtype))
    with pytest.raises(ValueError, match=r"\(\.\.\., 6\)"):
        jdq.exp(jnp.ones((3, 8), dtype))


def test_float32_default_without_x64(tmp_path):
    """With x64 off (the default), Python inputs compute in float32."""
    import subprocess
    import sys

    code = (
        "import jax, jax.numpy as jnp; from dqjax import dualquat as dq;"
        "x = dq.exp(jnp.array([0.1, 0.2, 0.3, 1.0, 2.0, 3.0]));"
        "assert x.dtype == jnp.float32, x.dtype; assert dq.log(x).dtype == jnp.float32;"
        "assert dq.identity().dtype == jnp.float32; print('ok')"
    )
    env = {"JAX_ENABLE_X64": "0", "JAX_PLATFORMS": "cpu", "PATH": ""}
    import os

    env = {**os.environ, "JAX_ENABLE_X64": "0"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0 and "ok" in out.stdout, out.stderr
