"""The covariance of the smoothed poses (``smooth(..., covariance=)``,
:mod:`dqjax.filters.covariance`, :mod:`dqjax.chooser.propagate`) against independent
oracles: the weighted least-squares weights written plainly, the engine's own linear
response by autodiff, Toeplitz covariances built entry by entry, and a Monte Carlo of the
smoother."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import dqjax
from dqjax import filters
from dqjax.chooser import equivalent as E
from dqjax.chooser import propagate as C
from dqjax.filters.windowing import Seconds
from tests.jitted import jdq


def _trajectory(n: int, seed: int = 0, rate: float = 20.0):
    """A slow smooth motion (truth) and its timestamps, slightly jittered."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate + rng.uniform(-0.002, 0.002, n)
    ang = 0.2 * np.sin(0.4 * t)
    r = np.stack([np.cos(ang / 2), 0 * ang, np.sin(ang / 2) * 0.6, np.sin(ang / 2) * 0.8], -1)
    p = np.stack([np.sin(0.3 * t), np.cos(0.2 * t), 0.1 * t], -1)
    return np.asarray(jdq.from_rt(r, p), np.float64), t


def _perturbed(G: np.ndarray, e: np.ndarray) -> np.ndarray:
    return np.asarray(jdq.mul(G, jdq.exp(jnp.asarray(e) / 2)), np.float64)


def _errors(S, G):
    return 2 * np.asarray(jdq.log(jdq.mul(jdq.conj(S), G)), np.float64)


@pytest.mark.parametrize("degree", [0, 1, 2])
def test_equivalent_kernel_is_the_weighted_least_squares_weights(degree):
    rng = np.random.default_rng(degree)
    n, W = 6, 9
    tau = rng.uniform(-1.2, 1.2, (n, W))
    valid = rng.uniform(size=(n, W)) > 0.2
    valid[:, W // 2] = True
    tau[:, W // 2] = 0.0
    l = E.equivalent_kernel(tau, valid, degree)
    for i in range(n):
        w = np.where(valid[i], np.clip(1 - np.abs(tau[i]) ** 3, 0, None) ** 3, 0.0)
        keep = w > 0
        d = min(degree, keep.sum() - 1)
        X = np.stack([tau[i, keep] ** p for p in range(d + 1)], 1)
        # the fit's value at 0 for data y: e0' (X' W X)^-1 X' W y; its weights, plainly
        sw = np.sqrt(w[keep])
        pinv = np.linalg.pinv(X * sw[:, None]) * sw[None, :]
        want = np.zeros(W)
        want[keep] = pinv[0]
        np.testing.assert_allclose(l[i], want, atol=1e-10)
        assert abs(l[i].sum() - 1) < 1e-10


def test_equivalent_kernel_falls_back_on_a_degenerate_design():
    tau = np.array([[-0.5, 0.0, 0.5, 0.9, 2.0]])
    valid = np.array([[False, True, True, False, False]])  # two points: a line, not a parabola
    l = E.equivalent_kernel(tau, valid, 2)
    np.testing.assert_allclose(l, [[0, 1, 0, 0, 0]], atol=1e-12)  # the line's value at 0


@pytest.mark.slow
def test_kernels_are_the_engines_linear_response():
    """The translation block of an unrobust split-space Loess is linear in the positions:
    its Jacobian (autodiff through the engine) is the equivalent kernel."""
    G, t = _trajectory(40)
    f = filters.Loess(Seconds((0.3, 0.25), 15), degree=(1, 2), space="split", iters=0)
    r = G[:, :4]
    pos = np.asarray(jdq.translation(G))

    def out(p):
        S = dqjax.smooth(jdq.from_rt(jnp.asarray(r), p), f, timestamps=jnp.asarray(t))
        return jdq.translation(S)[:, 0]

    J = np.asarray(jax.jit(jax.jacobian(out))(jnp.asarray(pos))[:, :, 0])  # d out_x / d p_x
    offs = np.asarray(f._gather(40, t))
    ls = E.kernels(t, 40, offs, np.asarray([0.3, 0.25]), (1, 2))
    for i in (0, 3, 20, 39):
        want = np.zeros(40)
        for a, o in enumerate(offs):
            if 0 <= i + o < 40:
                want[i + o] += ls[1][i, a]
        np.testing.assert_allclose(J[i], want, atol=1e-9)


def _toeplitz(acov: np.ndarray, m: int) -> np.ndarray:
    S = np.zeros((m, m))
    for a in range(m):
        for b in range(m):
            if abs(a - b) < len(acov):
                S[a, b] = acov[abs(a - b)]
    return S


def test_variances_are_the_quadratic_forms_of_the_noise():
    rng = np.random.default_rng(3)
    n, offs = 12, np.arange(-3, 4)
    l = rng.normal(size=(n, 7))
    l /= l.sum(1, keepdims=True)  # a fit's weights sum to one
    c, q = np.array([1.0, 0.5, 0.2]), 0.3  # a stationary pose noise (MA(2)) and a walk
    vp, vi = C.variances(l, offs, 0.7, c, q)
    w = 0.7 * l
    w[:, 3] += 0.3
    # the poses i - 3 .. i + 4 around pose i, then increment i = pose i + 1 minus pose i;
    # the walk: every increment's step of variance q, white, on the increments i - 3 .. i + 3
    S = _toeplitz(c, 8)
    for i in range(n - 1):
        np.testing.assert_allclose(vp[i], w[i] @ _toeplitz(c, 7) @ w[i], rtol=1e-12)
        g = np.zeros(8)
        g[1:] += w[i + 1]
        g[:-1] -= w[i]
        on_steps = np.array([-g[: k + 1].sum() for k in range(7)])
        np.testing.assert_allclose(vi[i], g @ S @ g + q * on_steps @ on_steps, rtol=1e-12)


@pytest.mark.parametrize("c, q", [([1.0], 0.0), ([1.0, 0.5, 0.2], 0.0), ([0.6, -0.2], 0.3)])
def test_pose_noise_inverts_the_increments_autocovariance(c, q):
    c = np.asarray(c)
    L = len(c)
    ce = np.concatenate([c, [0.0, 0.0]])
    at = lambda j: ce[abs(j)]
    gamma = np.asarray(
        [2 * at(j) - at(j - 1) - at(j + 1) + (q if j == 0 else 0) for j in range(L + 1)]
    )
    got, gq = C.pose_noise(np.concatenate([gamma, np.zeros(4 - L)]))
    np.testing.assert_allclose(got[:L], c, atol=1e-12)
    np.testing.assert_allclose(got[L:], 0, atol=1e-12)
    assert abs(gq - q) < 1e-12


@pytest.mark.slow
def test_a_given_covariance_is_the_smoothers_linearisation():
    """Under white pose noise of a given covariance, the poses' and increments' covariances
    equal those of the smoother's own linearisation (the Jacobian of its output in the
    right-perturbation coordinates, by autodiff), to first order in the window's motion."""
    n = 30
    G, t = _trajectory(n)
    f = filters.Loess(Seconds((0.3, 0.25), 13), degree=(2, 1), space="split", iters=0,
                      blend=(0.8, 1.0))  # fmt: skip
    sig = np.array([0.01, 0.012, 0.008, 0.02, 0.015, 0.025])
    Cin = np.diag(sig**2)

    def out(e):
        S = dqjax.smooth(jdq.mul(jnp.asarray(G), jdq.exp(e / 2)), f, timestamps=t)
        S0 = dqjax.smooth(jnp.asarray(G), f, timestamps=t)
        inc = lambda X: jdq.mul(jdq.conj(X[:-1]), X[1:])
        return (2 * jdq.log(jdq.mul(jdq.conj(S0), S)),
                2 * jdq.log(jdq.mul(jdq.conj(inc(S0)), inc(S))))  # fmt: skip

    Jp, Ji = (
        np.asarray(x).reshape(x.shape[0], 6, n * 6)
        for x in jax.jit(jax.jacobian(out))(jnp.zeros((n, 6)))  # one program
    )
    big = np.kron(np.eye(n), Cin)
    _, cov = dqjax.smooth(G, f, timestamps=t, covariance=Cin)
    for i in (0, 10, 29):
        want = Jp[i] @ big @ Jp[i].T
        np.testing.assert_allclose(np.diag(cov.poses[i]), np.diag(want), rtol=0.03)
    for i in (0, 14, 28):
        want = Ji[i] @ big @ Ji[i].T
        np.testing.assert_allclose(np.diag(cov.increments[i]), np.diag(want), rtol=0.03)


@pytest.mark.slow
def test_the_default_holds_white_noise_errors():
    """Monte Carlo: the default's covariance (its own noise model and bias term) gives the
    smoothed poses of a noisy smooth motion a mean NEES near 6; the increments' errs large
    (a drift read where there is none enters them most), within a factor of 4."""
    n = 400
    G, t = _trajectory(n, rate=30.0)
    sig = np.array([0.004] * 3 + [0.006] * 3)
    rng = np.random.default_rng(7)
    nees_p, nees_i = [], []
    inc = lambda X: np.asarray(jdq.mul(jdq.conj(X[:-1]), X[1:]), np.float64)
    for _ in range(6):
        Q = _perturbed(G, rng.normal(size=(n, 6)) * sig)
        S, cov = dqjax.smooth(Q, timestamps=t, covariance=True)
        S = np.asarray(S, np.float64)
        e = _errors(S, G)[30:-30]
        nees_p.append(
            np.einsum("ni,ni->n", e, np.linalg.solve(cov.poses[30:-30], e[..., None])[..., 0])
        )
        ei = _errors(inc(S), inc(G))[30:-30]
        ci = cov.increments[30:-30]
        nees_i.append(np.einsum("ni,ni->n", ei, np.linalg.solve(ci, ei[..., None])[..., 0]))
    assert 4.0 < np.mean(nees_p) < 8.0, np.mean(nees_p)
    assert 1.5 < np.mean(nees_i) < 8.0, np.mean(nees_i)


def test_covariance_shapes_batches_and_report(dtype):
    G, t = _trajectory(60)
    rng = np.random.default_rng(1)
    Q = np.stack([_perturbed(G, rng.normal(size=(60, 6)) * 0.005) for _ in range(2)]).astype(dtype)
    S, rep, cov = dqjax.smooth(Q, timestamps=np.stack([t, t]), covariance=True, report=True)
    assert S.shape == (2, 60, 8) and len(rep) == 2
    assert cov.poses.shape == (2, 60, 6, 6) and cov.increments.shape == (2, 59, 6, 6)
    assert cov.poses.dtype == np.float64
    for M in (cov.poses, cov.increments):
        np.testing.assert_allclose(M, np.swapaxes(M, -1, -2))
        assert np.all(np.linalg.eigvalsh(M) > 0)
    one = dqjax.smooth(Q[1], timestamps=t, covariance=True)[1]
    np.testing.assert_allclose(one.poses, cov.poses[1], rtol=1e-6)


def test_covariance_errors_name_the_problem():
    G, t = _trajectory(60)
    Q = _perturbed(G, np.random.default_rng(0).normal(size=(60, 6)) * 0.005)
    with pytest.raises(ValueError, match="covariance= is for the default and the windowed"):
        dqjax.smooth(Q, filters.Kalman(), covariance=True)
    with pytest.raises(ValueError, match=r"\(not with at=\)"):
        dqjax.smooth(Q, timestamps=t, at=t[5:10], covariance=True)
    with pytest.raises(ValueError, match=r"shape \(6, 6\) or \(60, 6, 6\)"):
        dqjax.smooth(Q, filters.Loess(), timestamps=t, covariance=np.eye(3))
    with pytest.raises(ValueError, match="positive semi-definite"):
        dqjax.smooth(Q, filters.Loess(), timestamps=t, covariance=-np.eye(6))
    with pytest.raises(ValueError, match="needs concrete"):
        jax.jit(lambda q: dqjax.smooth(q, filters.Loess(), covariance=True)[0])(Q)
    # keyframes 0.1-2 s apart: no noise model, the remedy named
    tk = np.cumsum(np.random.default_rng(2).uniform(0.1, 2.0, 60))
    with pytest.raises(ValueError, match=r"pass the poses' noise covariance instead"):
        dqjax.smooth(Q, timestamps=tk, covariance=True)
    _, cov = dqjax.smooth(Q, timestamps=tk, covariance=np.eye(6) * 1e-4)
    assert np.all(np.isfinite(cov.poses))


def test_the_covariance_file_round_trips_and_names_bad_lines(tmp_path):
    from dqjax import io

    G, t = _trajectory(120)
    Q = _perturbed(G, np.random.default_rng(4).normal(size=(120, 6)) * 0.005)
    S, cov = dqjax.smooth(Q, timestamps=t, covariance=True)
    traj = tmp_path / "out.tum"
    io.write(traj, t, np.asarray(S, np.float64))
    io.write_covariance(io.covariance_path(traj), t, cov.poses)
    assert io.covariance_path(traj) == str(tmp_path / "out.cov.txt")
    back = io.read(traj)
    np.testing.assert_allclose(back.cov, cov.poses, rtol=1e-8, atol=1e-20)
    assert back.select(slice(3, 7)).cov.shape == (4, 6, 6)
    with pytest.raises(FileExistsError):
        io.write_covariance(io.covariance_path(traj), t, cov.poses)
    lines = (tmp_path / "out.cov.txt").read_text().splitlines()
    f = lines[3].split()
    cases = (("1.0 2.0", "expected a time and 21"), (" ".join([f[0], "nan"] + f[2:]), "NaN"),
             (" ".join([f[0], "-1"] + f[2:]), "not a covariance"))  # fmt: skip
    for bad, why in cases:
        (tmp_path / "b.tum").write_text((tmp_path / "out.tum").read_text())
        (tmp_path / "b.cov.txt").write_text("\n".join(lines[:3] + [bad] + lines[4:]) + "\n")
        with pytest.raises(ValueError, match=rf"b.cov.txt:4: .*{why}"):
            io.read(tmp_path / "b.tum")
    (tmp_path / "b.cov.txt").write_text("\n".join(lines[:-1]) + "\n")
    with pytest.raises(ValueError, match="119 covariances for 120 poses"):
        io.read(tmp_path / "b.tum")


def test_dqjax_smooth_writes_the_covariance_beside_its_output(tmp_path):
    from dqjax import io
    from dqjax.cli import main as cli

    G, t = _trajectory(80)
    Q = _perturbed(G, np.random.default_rng(5).normal(size=(80, 6)) * 0.005)
    io.write(tmp_path / "in.tum", t, Q)
    assert cli(["smooth", str(tmp_path / "in.tum"), str(tmp_path / "out.tum"), "--covariance"]) == 0
    back = io.read(tmp_path / "out.tum")
    want = dqjax.smooth(io.read(tmp_path / "in.tum").Q, timestamps=back.t, covariance=True)[1]
    np.testing.assert_allclose(back.cov, want.poses, rtol=1e-6, atol=1e-18)
    # refused before the work: a recording's output, an existing covariance file
    assert cli(["smooth", str(tmp_path / "in.tum"), str(tmp_path / "out.tum"), "--covariance"]) == 2


@pytest.mark.slow
def test_padded_batches_are_each_trajectory_alone():
    """``lengths=``: each trajectory's covariance is the one of its own poses smoothed
    alone (whose figures the tests above check), NaN at the padding; a given covariance
    too."""
    G, t = _trajectory(90, 8)
    rng = np.random.default_rng(8)
    Q = np.stack([_perturbed(G, rng.normal(size=(90, 6)) * 0.005) for _ in range(2)])
    T = np.stack([t, t])
    lengths = np.array([90, 61])
    for given in (True, np.diag([1e-5] * 3 + [1e-4] * 3)):
        S, cov = dqjax.smooth(Q, timestamps=T, lengths=lengths, covariance=given)
        for b, m in enumerate(lengths):
            Sb, cb = dqjax.smooth(Q[b, :m], timestamps=t[:m], covariance=given)
            np.testing.assert_allclose(np.asarray(S)[b, :m], np.asarray(Sb), atol=1e-12)
            np.testing.assert_allclose(cov.poses[b, :m], cb.poses, rtol=1e-9, atol=1e-24)
            np.testing.assert_allclose(cov.increments[b, : m - 1], cb.increments, rtol=1e-9,
                                       atol=1e-24)  # fmt: skip
        assert np.isnan(cov.poses[1, 61:]).all() and np.isnan(cov.increments[1, 60:]).all()
        assert np.isfinite(cov.poses[0]).all()


@pytest.mark.slow
@pytest.mark.parametrize("make", [lambda: filters.PCA(9), lambda: filters.IRLS(7, iters=2),
                                  lambda: filters.WPCA(Seconds(0.25, 11))])  # fmt: skip
def test_every_windowed_filter_is_its_dense_linearisation(make):
    """PCA, WPCA and IRLS (robust steps included): the covariance under a given white
    noise and under a correlated noise model is the dense Jacobian of the whole smoother
    (``jax.jacobian``, every input on every output) times the noise covariance of all the
    poses built entry by entry, before the bias term (a motion without curvature here has
    none to find: it is checked to stay below a tenth)."""
    from dqjax.filters import linearised as LIN

    f = make()
    n = 30
    rng = np.random.default_rng(11)
    t = np.arange(n) / 20.0
    r = np.stack([np.ones(n), 0 * t, 0 * t, 0 * t], -1)
    G = np.asarray(jdq.from_rt(r, np.stack([0.3 * t, 0.1 * t, 0 * t], -1)), np.float64)
    Q = _perturbed(G, rng.normal(size=(n, 6)) * 0.004)

    def out(e):
        S0 = dqjax.smooth(jnp.asarray(Q), f, timestamps=t)
        S = dqjax.smooth(jdq.mul(jnp.asarray(Q), jdq.exp(e / 2)), f, timestamps=t)
        inc = lambda X: jdq.mul(jdq.conj(X[:-1]), X[1:])
        return (2 * jdq.log(jdq.mul(jdq.conj(S0), S)),
                2 * jdq.log(jdq.mul(jdq.conj(inc(S0)), inc(S))))  # fmt: skip

    dense = jax.jit(jax.jacobian(out))(jnp.zeros((n, 6)))  # one program
    Jp, Ji = (np.asarray(x).reshape(x.shape[0], 6, n * 6) for x in dense)
    h = int(np.max(np.abs(f._gather(n, t))))
    jp, ji, *_ = LIN.jacobians(f, Q, t, h)
    for i in (0, 5, 20, 29):
        for a, o in enumerate(range(-h, h + 1)):
            if 0 <= i + o < n:
                np.testing.assert_allclose(jp[i, a], Jp[i][:, 6 * (i + o) : 6 * (i + o) + 6],
                                           atol=1e-9)  # fmt: skip
    Cin = np.diag([1e-5, 2e-5, 1.5e-5, 4e-5, 3e-5, 5e-5])
    big = np.kron(np.eye(n), Cin)
    p, inc = LIN.propagate_white(jp, ji, np.broadcast_to(Cin, (n, 6, 6)), h)
    for i in (0, 15, 28):
        np.testing.assert_allclose(p[i], Jp[i] @ big @ Jp[i].T, rtol=1e-6, atol=1e-14)
        np.testing.assert_allclose(inc[i], Ji[i] @ big @ Ji[i].T, rtol=1e-6, atol=1e-14)
    c_r, c_t = np.array([3e-5, 1e-5, -4e-6]), np.array([6e-5, 2e-5])
    lag = np.abs(np.arange(n)[:, None] - np.arange(n)[None, :])
    big = np.zeros((6 * n, 6 * n))
    for k, c in enumerate((c_r, c_t)):
        T = np.where(lag < len(c), c[np.minimum(lag, len(c) - 1)], 0.0) / 3  # entry by entry
        for ax in range(3):
            big[3 * k + ax :: 6, 3 * k + ax :: 6] = T
    g_r, g_t = (np.array([2 * c[0] - 2 * c[1]] + [2 * c[j] - c[j - 1] - (c[j + 1] if j + 1 < len(c)
                else 0.0) for j in range(1, len(c))] + [-c[-1]]) for c in (c_r, c_t))  # fmt: skip
    p, inc = LIN.propagate(jp, ji, (c_r, c_t), (g_r, g_t))
    for i in (0, 15, 28):
        np.testing.assert_allclose(p[i], Jp[i] @ big @ Jp[i].T, rtol=1e-6, atol=1e-14)
        want = Ji[i] @ big @ Ji[i].T  # (the increments' weights sum to zero to first order)
        np.testing.assert_allclose(inc[i], want, rtol=0, atol=0.03 * np.abs(want).max())
    _, cov = dqjax.smooth(Q, f, timestamps=t, covariance=Cin)
    p, _ = LIN.propagate_white(jp, ji, np.broadcast_to(Cin, (n, 6, 6)), h)
    assert np.all(np.abs(cov.poses - p).max((1, 2)) <= 0.1 * np.abs(p).max((1, 2)))


def test_the_linearisation_of_a_loess_is_its_closed_form():
    """Two ways to one covariance: ``Loess`` by its equivalent kernel (closed form) and by
    the linearisation of the smoother (:mod:`dqjax.filters.linearised`, as for the line
    fits), under a given white noise, agree to first order in the window's motion."""
    from dqjax.filters import linearised as LIN

    G, t = _trajectory(60, 3)
    Q = _perturbed(G, np.random.default_rng(3).normal(size=(60, 6)) * 0.004)
    f = filters.Loess(Seconds(0.3, 15), degree=2, iters=0)
    Cin = np.diag([1e-5, 2e-5, 1.5e-5, 4e-5, 3e-5, 5e-5])
    h = int(np.max(np.abs(f._gather(60, t))))
    jp, ji, *_ = LIN.jacobians(f, Q, t, h)
    p, i = LIN.propagate_white(jp, ji, np.broadcast_to(Cin, (60, 6, 6)), h)
    ls = E.kernels(t, 60, np.arange(-h, h + 1), np.full(2, 0.3), (2, 2))
    pc, ic = C.white(ls, np.arange(-h, h + 1), (1.0, 1.0), np.broadcast_to(Cin, (60, 6, 6)))
    np.testing.assert_allclose(np.diagonal(p, axis1=1, axis2=2), np.diagonal(pc, axis1=1, axis2=2),
                               rtol=0.03)  # fmt: skip
    np.testing.assert_allclose(np.diagonal(i, axis1=1, axis2=2), np.diagonal(ic, axis1=1, axis2=2),
                               rtol=0.03)  # fmt: skip
