from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from scipy.spatial.transform import Rotation

from dqjax import quat
from tests.conftest import tol
from tests.jitted import jquat
from tests.oracles import qmul
from tests.strategies import BATCH_SHAPES, unit_vectors

SET = settings(max_examples=25, deadline=None)


def rand_q(rng, shape, dtype):
    q = rng.normal(size=(*shape, 4))
    return (q / np.linalg.norm(q, axis=-1, keepdims=True)).astype(dtype)


@pytest.mark.parametrize("shape", BATCH_SHAPES)
def test_mul_matches_plain_product_and_preserves_dtype(dtype, shape):
    rng = np.random.default_rng(0)
    p, q = rand_q(rng, shape, dtype), rand_q(rng, shape, dtype)
    out = jquat.mul(p, q)
    assert out.dtype == dtype and out.shape == (*shape, 4)
    ref = np.array([qmul(a, b) for a, b in zip(p.reshape(-1, 4), q.reshape(-1, 4), strict=True)])
    np.testing.assert_allclose(np.asarray(out).reshape(-1, 4), ref, atol=tol(dtype, 2))


def test_mul_broadcasts(dtype):
    rng = np.random.default_rng(1)
    p, q = rand_q(rng, (3, 1), dtype), rand_q(rng, (1, 4), dtype)
    out = jquat.mul(p, q)
    assert out.shape == (3, 4, 4)
    np.testing.assert_allclose(out[2, 3], qmul(p[2, 0], q[0, 3]), atol=tol(dtype, 2))


def test_to_matrix_and_rotate_match_scipy(dtype):
    rng = np.random.default_rng(2)
    q = rand_q(rng, (20,), dtype)
    R = Rotation.from_quat(np.asarray(jquat.to_xyzw(q), np.float64)).as_matrix()
    np.testing.assert_allclose(jquat.to_matrix(q), R, atol=tol(dtype, 4))
    p = rng.normal(size=(20, 3)).astype(dtype)
    ref = np.einsum("nij,nj->ni", R, p)
    np.testing.assert_allclose(jquat.rotate(q, p), ref, atol=tol(dtype, 8))


@SET
@given(unit_vectors((7,)))
def test_from_matrix_robust_including_180_degrees(axes):
    for dtype in (np.float32, np.float64):
        angles = np.array([0.0, 1e-7, 0.3, 2.0, np.pi - 1e-6, np.pi, np.pi])
        R = Rotation.from_rotvec(axes * angles[:, None]).as_matrix().astype(dtype)
        q = jquat.from_matrix(R)
        assert q.dtype == dtype
        np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1, atol=tol(dtype, 2))
        np.testing.assert_allclose(jquat.to_matrix(q), R, atol=tol(dtype, 8))


def test_from_matrix_gradient_finite_at_180_degrees(dtype):
    R = Rotation.from_rotvec([[np.pi, 0, 0], [0, np.pi / np.sqrt(2), np.pi / np.sqrt(2)]])
    R = jnp.asarray(R.as_matrix(), dtype)
    g = jax.jit(jax.grad(lambda m: jnp.sum(quat.from_matrix(m) ** 3)))(R)
    assert np.all(np.isfinite(g))


@pytest.mark.parametrize("shape", BATCH_SHAPES)
def test_exp_log_roundtrip_and_shortest(dtype, shape):
    rng = np.random.default_rng(3)
    q = rand_q(rng, shape, dtype)
    v = jquat.log(q)
    assert v.dtype == dtype and v.shape == (*shape, 3)
    assert np.all(np.linalg.norm(v, axis=-1) <= np.pi / 2 + 1e-6)
    np.testing.assert_allclose(jquat.log(-q), v, atol=tol(dtype))
    back = np.asarray(jquat.exp(v))
    sign = np.sign(np.sum(back * q, axis=-1, keepdims=True))
    np.testing.assert_allclose(back * sign, q, atol=tol(dtype, 2))


def test_exp_matches_rotvec_oracle(dtype):
    rng = np.random.default_rng(4)
    rv = rng.normal(size=(30, 3)) * np.array([[1e-8], [1e-3], [1.0]]).repeat(10, 0)
    q = jquat.exp(jnp.asarray(rv / 2, dtype))
    ref = Rotation.from_rotvec(rv).as_quat()  # xyzw
    ref = np.concatenate([ref[:, 3:], ref[:, :3]], -1)
    np.testing.assert_allclose(q, ref, atol=tol(dtype), rtol=tol(dtype))


def test_axis_angle_roundtrip(dtype):
    rng = np.random.default_rng(5)
    axis = rng.normal(size=(10, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    ang = rng.uniform(0, np.pi, 10)
    q = jquat.from_axis_angle(jnp.asarray(axis, dtype), jnp.asarray(ang, dtype))
    a2, ang2 = jquat.to_axis_angle(q)
    np.testing.assert_allclose(ang2, ang, atol=tol(dtype, 4))
    np.testing.assert_allclose(a2, axis, atol=tol(dtype, 20))
    a0, ang0 = jquat.to_axis_angle(jnp.asarray([1.0, 0, 0, 0], dtype))
    assert float(ang0) == 0.0 and np.allclose(a0, [1, 0, 0])


def test_angle_and_slerp_against_scipy(dtype):
    rng = np.random.default_rng(6)
    r0, r1 = Rotation.random(8, random_state=1), Rotation.random(8, random_state=2)
    to_wxyz = lambda r: np.roll(r.as_quat(), 1, axis=-1)
    q0, q1 = jnp.asarray(to_wxyz(r0), dtype), jnp.asarray(to_wxyz(r1), dtype)
    ang = jquat.angle(q0, q1)
    np.testing.assert_allclose(ang, (r0.inv() * r1).magnitude(), atol=tol(dtype, 10))
    np.testing.assert_allclose(jquat.angle(q0, -q0), 0, atol=tol(dtype, 100))
    tau = rng.uniform(0, 1, 8)
    from scipy.spatial.transform import Slerp

    ref = np.stack(
        [Slerp([0, 1], Rotation.concatenate([r0[i], r1[i]]))(tau[i]).as_matrix() for i in range(8)]
    )
    np.testing.assert_allclose(
        jquat.to_matrix(jquat.slerp(q0, q1, jnp.asarray(tau, dtype))), ref, atol=tol(dtype, 10)
    )


def test_xyzw_roundtrip_and_inverse(dtype):
    q = rand_q(np.random.default_rng(7), (4,), dtype)
    np.testing.assert_array_equal(jquat.from_xyzw(jquat.to_xyzw(q)), q)
    np.testing.assert_allclose(
        jquat.mul(q, jquat.inv(q)), np.tile([1, 0, 0, 0], (4, 1)), atol=tol(dtype, 2)
    )
    np.testing.assert_allclose(jquat.normalize(3 * q), q, atol=tol(dtype))


@jax.jit
def _log_jacobians(pts):
    """Forward and reverse Jacobians of log and of exp(log) at each of ``pts`` (one
    program)."""
    out = []
    for f in (quat.log, lambda q: quat.exp(quat.log(q))):
        out += [jax.vmap(jax.jacfwd(f))(pts), jax.vmap(jax.jacrev(f))(pts)]
    return out


def test_log_gradients_finite_at_special_points(dtype):
    pts = jnp.asarray(
        [[1, 0, 0, 0], [-1, 0, 0, 0], [0, 1, 0, 0], [1e-8, 0, 0.6, 0.8], [-1e-8, 0.6, 0.8, 0]],
        dtype,
    )
    for g in _log_jacobians(pts):
        assert np.all(np.isfinite(g))
    # exp's Jacobian at zero is [0; I]
    J = jax.jit(jax.jacrev(quat.exp))(jnp.zeros(3, dtype))
    np.testing.assert_allclose(J, np.vstack([np.zeros(3), np.eye(3)]), atol=tol(dtype))


def test_bad_shape_names_the_problem():
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        jquat.mul(jnp.ones(3), jnp.ones(4))


def test_rotation_vector_of_numpy_and_jax_quaternions_matches_scipy(dtype):
    """``algebra.rotation_vector`` (the default filter's increments, on NumPy) against
    scipy's rotation vector, for either sign of the quaternion, the identity and 180
    degrees; JAX input gives the same."""
    from dqjax.geometry import algebra

    rng = np.random.default_rng(2)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q = np.concatenate([q, -q[:5], [[1.0, 0, 0, 0], [0.0, 0, 0, 1], [-1.0, 0, 0, 0]]])
    q = q.astype(dtype)
    ref = Rotation.from_quat(np.asarray(q, np.float64)[:, [1, 2, 3, 0]]).as_rotvec()
    got = algebra.rotation_vector(q)
    assert got.dtype == dtype
    # 180 degrees: either direction of the axis is the rotation
    flip = np.isclose(np.linalg.norm(ref, axis=1), np.pi)
    got_ = np.where(flip[:, None] & (np.sum(got * ref, axis=1) < 0)[:, None], -got, got)
    np.testing.assert_allclose(got_, ref, atol=tol(dtype, 10.0))
    np.testing.assert_allclose(np.asarray(algebra.rotation_vector(jnp.asarray(q))), got,
                               atol=tol(dtype))  # fmt: skip
