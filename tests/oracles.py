"""Independent reference implementations (plain NumPy / SciPy, float64) for the tests."""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm, logm
from scipy.spatial.transform import Rotation


def qmul(p, q):
    """Hamilton product, written out plainly (float64)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def dqmul(P, Q):
    return np.concatenate([qmul(P[:4], Q[:4]), qmul(P[:4], Q[4:]) + qmul(P[4:], Q[:4])])


def dq_exp_series(xi, terms: int = 60):
    """exp of the pure dual quaternion (0, a | 0, b) as a truncated Maclaurin series."""
    X = np.concatenate([[0.0], xi[:3], [0.0], xi[3:]]).astype(np.float64)
    out = np.zeros(8)
    out[0] = 1.0
    term = out.copy()
    for k in range(1, terms):
        term = dqmul(term, X) / k
        out = out + term
    return out


def pose_matrix(R, t):
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = t
    return M


def dq_from_matrix(M):
    """Unit dual quaternion of a 4x4 pose via scipy's rotation (xyzw -> wxyz)."""
    x, y, z, w = Rotation.from_matrix(M[:3, :3]).as_quat()
    r = np.array([w, x, y, z])
    t = np.concatenate([[0.0], M[:3, 3]])
    return np.concatenate([r, 0.5 * qmul(t, r)])


def se3_log_half(M):
    """Half the se(3) exponential coordinates (omega, rho) from the matrix logarithm."""
    L = np.real(logm(M))
    omega = np.array([L[2, 1], L[0, 2], L[1, 0]])
    rho = L[:3, 3]
    return 0.5 * np.concatenate([omega, rho])


def se3_exp_half(xi):
    """4x4 pose of the half-coordinates xi via the matrix exponential."""
    w, v = 2 * xi[:3], 2 * xi[3:]
    L = np.zeros((4, 4))
    L[:3, :3] = [[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]
    L[:3, 3] = v
    return expm(L)


def same_pose(P, Q):
    """Distance between 8-vectors up to the double cover."""
    return min(np.abs(P - Q).max(), np.abs(P + Q).max())


def random_rotations(rng, n, angles):
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    return Rotation.from_rotvec(axes * np.asarray(angles)[:, None])


def random_poses(rng, n, angle_scale=1.0, trans_scale=1.0):
    """Random unit dual quaternions and their 4x4 matrices (float64)."""
    ang = rng.uniform(0, angle_scale, size=n) if angle_scale > 0 else np.zeros(n)
    rot = random_rotations(rng, n, ang)
    t = rng.normal(size=(n, 3)) * trans_scale
    Ms = np.stack([pose_matrix(R, tt) for R, tt in zip(rot.as_matrix(), t, strict=True)])
    Qs = np.stack([dq_from_matrix(M) for M in Ms])
    return Qs, Ms


# --------------------------------------------------------------------------------------
# A slow, plainly written per-window implementation of the paper's filters (float64), from
# the text of NOTES.md, with matrix exp/log and numpy's eigh: the oracle for dqjax.smooth.


def pose_mats(Q):
    """(N, 8) unit dual quaternions -> (N, 4, 4) matrices, via scipy (independent of dqjax)."""
    out = []
    for q in np.asarray(Q, np.float64):
        r, s = q[:4], q[4:]
        t = 2 * qmul(s, r * np.array([1, -1, -1, -1]))[1:]
        R = Rotation.from_quat([r[1], r[2], r[3], r[0]]).as_matrix()
        out.append(pose_matrix(R, t))
    return np.stack(out)


def _line_fit(X, w):
    mu = (w[:, None] * X).sum(0) / w.sum()
    Xc = X - mu
    C = (w[:, None, None] * Xc[:, :, None] * Xc[:, None, :]).sum(0) / w.sum()
    _, V = np.linalg.eigh(C)
    return mu, V[:, -1]


def _window_fit(X, method, D, iters, delta, Z=None, times=None, placement=0.0):
    """X: (K, d) tangent points of the existing neighbours; D: (d, d) metric or None. The
    prior weights come from X; the line is fitted to Z (the scaled coordinates; default X).
    ``placement``: blend of the projected centre (0) and the intercept at time 0 of a weighted
    least-squares line through the along-line coordinates against ``times`` (1)."""
    Z = X if Z is None else Z
    if method == "pca":
        w0 = np.ones(len(X))
    else:
        if D is None:
            q = np.zeros(len(X))
            for b in range(0, X.shape[1], 3):
                blk = X[:, b : b + 3]
                rho2 = np.mean(np.sum(blk**2, axis=1))
                q += np.sum(blk**2, axis=1) / (rho2 if rho2 > 0 else 1.0)
        else:
            q = np.einsum("ki,ij,kj->k", X, D, X)
        w0 = np.exp(-0.5 * q)
    mu, v = _line_fit(Z, w0)
    w = w0
    if method == "irls":
        for _ in range(iters):
            Zc = Z - mu
            r = np.linalg.norm(Zc - np.outer(Zc @ v, v), axis=1)
            mr = r.mean()
            ratio = r / mr if mr > 0 else np.zeros_like(r)
            mu, v = _line_fit(Z, w0 / np.maximum(delta, ratio))
            w = w0 / np.maximum(1.0, ratio)  # bounded weights for the placement
    own = -(v @ mu)
    if placement == 0:
        return mu + v * own
    s = (Z - mu) @ v
    sw = np.sqrt(w)
    A = np.stack([np.ones(len(Z)), np.asarray(times, np.float64)], axis=1) * sw[:, None]
    (icpt, _), *_ = np.linalg.lstsq(A, s * sw, rcond=None)
    return mu + v * (own + placement * (icpt - own))


def slow_smooth(
    Q,
    method="irls",
    space="dual",
    window=19,
    metric=None,
    scale=1.0,
    iters=10,
    delta=1e-3,
    causal=False,
    placement=0.0,
):
    """Returns (N, 4, 4) smoothed pose matrices."""
    M = pose_mats(Q)
    N = len(M)
    h = window // 2
    out = []
    for i in range(N):
        ks = [k for k in range(-h, 1 if causal else h + 1) if 0 <= i + k < N]
        rel = [np.linalg.inv(M[i]) @ M[i + k] for k in ks]
        if space == "dual":
            X = np.stack([se3_log_half(Rk) for Rk in rel])
            Z = X.copy()
            Z[:, 3:] /= scale
            # the prior weighs the raw coordinates; the fit runs on the scaled ones
            D = None if metric is None else np.asarray(metric)
            p = _window_fit(X, method, D, iters, delta, Z, ks, placement).copy()
            p[3:] *= scale
            out.append(M[i] @ se3_exp_half(p))
        else:
            A = np.stack([Rotation.from_matrix(Rk[:3, :3]).as_rotvec() / 2 for Rk in rel])
            T = np.stack([M[i + k][:3, 3] - M[i][:3, 3] for k in ks])
            Dr = None if metric is None else np.asarray(metric)[:3, :3]
            Dt = None if metric is None else np.asarray(metric)[3:, 3:]
            pa = _window_fit(A, method, Dr, iters, delta, None, ks, placement)
            pt = _window_fit(T, method, Dt, iters, delta, None, ks, placement)
            R = M[i][:3, :3] @ Rotation.from_rotvec(2 * pa).as_matrix()
            out.append(pose_matrix(R, M[i][:3, 3] + pt))
    return np.stack(out)


# --------------------------------------------------------------------------------------
# The Kalman baseline as a plain per-step loop with 2x2 matrices (float64).


def _qlog(q):
    x, y, z, w = q[1], q[2], q[3], q[0]
    return Rotation.from_quat([x, y, z, w]).as_rotvec() / 2


def _qexp(v):
    x, y, z, w = Rotation.from_rotvec(2 * np.asarray(v)).as_quat()
    return np.array([w, x, y, z])


def _qconj(q):
    return q * np.array([1, -1, -1, -1])


def slow_kalman(Q, noise=(0.5, 2.0, 0.2, 1.0), dt=None, rts=False):
    """Constant-velocity filter (and RTS smoother) of dqjax.kalman's docstring, written
    plainly; returns (N, 4, 4) pose matrices."""
    qr, rr, qt, rt = noise
    M = pose_mats(Q)
    N = len(M)
    dt = np.ones(N) if dt is None else np.asarray(dt, np.float64)
    zr = [np.asarray(q[:4], np.float64) for q in Q]
    zt = M[:, :3, 3]
    H = np.array([[1.0, 0.0]])
    # filtered (r, om, Pr, t, v, Pt) and the predictions made for each step
    f = [(zr[0], np.zeros(3), rr * np.eye(2), zt[0], np.zeros(3), rt * np.eye(2))]
    pred = [None]
    for k in range(1, N):
        r, om, Pr, t, v, Pt = f[-1]
        h = dt[k]
        F = np.array([[1.0, h], [0.0, 1.0]])
        Ppr, Ppt = F @ Pr @ F.T + qr * h * np.eye(2), F @ Pt @ F.T + qt * h * np.eye(2)
        r_p, t_p = qmul(r, _qexp(om * h)), t + v * h
        Kr = Ppr @ H.T / (H @ Ppr @ H.T + rr)
        Kt = Ppt @ H.T / (H @ Ppt @ H.T + rt)
        y_r, y_t = _qlog(qmul(_qconj(r_p), zr[k])), zt[k] - t_p
        r_n = qmul(r_p, _qexp(Kr[0, 0] * y_r))
        f.append(
            (
                r_n / np.linalg.norm(r_n),
                om + Kr[1, 0] * y_r,
                (np.eye(2) - Kr @ H) @ Ppr,
                t_p + Kt[0, 0] * y_t,
                v + Kt[1, 0] * y_t,
                (np.eye(2) - Kt @ H) @ Ppt,
            )
        )
        pred.append((r_p, om, Ppr, t_p, v, Ppt, F))
    states = [(s[0], s[3]) for s in f]
    if rts:
        rs, oms, ts, vs = f[-1][0], f[-1][1], f[-1][3], f[-1][4]
        states[-1] = (rs, ts)
        for k in range(N - 2, -1, -1):
            r, om, Pr, t, v, Pt = f[k]
            r_p, om_p, Ppr, t_p, v_p, Ppt, F = pred[k + 1]
            Gr = Pr @ F.T @ np.linalg.inv(Ppr)
            Gt = Pt @ F.T @ np.linalg.inv(Ppt)
            d_r, d_om = _qlog(qmul(_qconj(r_p), rs)), oms - om_p
            r_s = qmul(r, _qexp(Gr[0, 0] * d_r + Gr[0, 1] * d_om))
            rs, oms = r_s / np.linalg.norm(r_s), om + Gr[1, 0] * d_r + Gr[1, 1] * d_om
            d_t, d_v = ts - t_p, vs - v_p
            ts, vs = t + Gt[0, 0] * d_t + Gt[0, 1] * d_v, v + Gt[1, 0] * d_t + Gt[1, 1] * d_v
            states[k] = (rs, ts)
    out = []
    for r, t in states:
        R = Rotation.from_quat([r[1], r[2], r[3], r[0]]).as_matrix()
        out.append(pose_matrix(R, t))
    return np.stack(out)


# --------------------------------------------------------------------------------------
# Loess as a plain per-window loop (float64): tricube kernel over time, bisquare reweighting
# with the window's median residual, numpy's lstsq.


def _loess_window(X, tau, degree, iters, c):
    kern = np.where(np.abs(tau) < 1, (1 - np.abs(tau) ** 3) ** 3, 0.0)
    V = np.vander(tau, degree + 1, increasing=True)
    rw = np.ones(len(X))
    for it in range(iters + 1):
        sw = np.sqrt(kern * rw)[:, None]
        coef = np.linalg.lstsq(V * sw, X * sw, rcond=None)[0]
        if it == iters:
            break
        e = np.linalg.norm(X - V @ coef, axis=1)
        s = np.median(e[kern > 0])
        # a scale of rounding size (an exact fit) is no scale: no reweighting
        floor = 1e3 * np.finfo(np.float64).eps * np.linalg.norm(X[kern > 0], axis=1).max()
        u = e / (c * s) if s > floor else 0 * e
        rw = np.where(u < 1, (1 - u**2) ** 2, 0.0)
    return coef[0]


def _two(v):
    return tuple(v) if isinstance(v, (tuple, list, np.ndarray)) else (v, v)


def slow_loess(
    Q,
    t=None,
    window=19,
    degree=1,
    iters=3,
    c=6.0,
    space="dual",
    causal=False,
    scale=1.0,
    blend=1.0,
    bandwidth=None,
    max_window=None,
    leave_out=False,
    at=None,
):
    """Plain per-window loess, rotation and translation blocks fitted apart; a block's kernel
    half-width is ``(window // 2 + 1)`` median (positive) steps, or its ``bandwidth``
    (seconds; the gathered window is then ``max_window``). ``window``, ``degree``, ``c``,
    ``blend``, ``bandwidth`` are one value or a (rotation, translation) pair. Returns
    (N, 4, 4) smoothed pose matrices; with ``at`` (query times), the (M, 4, 4) fits at those
    times, each from the window one sample wider on each side around the nearest sample
    (the first of two equally near), time offsets taken from the query."""
    M = pose_mats(Q)
    N = len(M)
    wins, degs, cs, bls = _two(window), _two(degree), _two(c), _two(blend)
    h = (max_window or max(wins)) // 2
    t = np.arange(N, dtype=np.float64) if t is None else np.asarray(t, np.float64)
    d = np.diff(t)
    step = np.median(d[d > 0])
    if bandwidth is None:
        bws = [(w // 2 + 1) * step for w in wins]
    else:
        bws = list(_two(bandwidth))
    out = []
    if at is None:
        points = [(i, t[i], range(-h, 1 if causal else h + 1)) for i in range(N)]
    else:
        hq = min(h + 1, (N - 1) // 2)
        points = [(int(np.argmin(np.abs(t - s))), s, range(-hq, hq + 1)) for s in at]
    for i, s, span in points:
        ks = [k for k in span if 0 <= i + k < N]
        if leave_out:
            ks = [k for k in ks if k != 0]
        dt = np.array([t[i + k] - s for k in ks])
        if space == "dual":
            X = np.stack([se3_log_half(np.linalg.inv(M[i]) @ M[i + k]) for k in ks])
            A, T = X[:, :3], X[:, 3:] / scale
        else:
            rel = [M[i][:3, :3].T @ M[i + k][:3, :3] for k in ks]
            A = np.stack([Rotation.from_matrix(R).as_rotvec() / 2 for R in rel])
            T = np.stack([M[i + k][:3, 3] - M[i][:3, 3] for k in ks])
        pa = bls[0] * _loess_window(A, dt / bws[0], degs[0], iters, cs[0])
        pt = bls[1] * _loess_window(T, dt / bws[1], degs[1], iters, cs[1])
        if space == "dual":
            out.append(M[i] @ se3_exp_half(np.concatenate([pa, pt * scale])))
        else:
            R = M[i][:3, :3] @ Rotation.from_rotvec(2 * pa).as_matrix()
            out.append(pose_matrix(R, M[i][:3, 3] + pt))
    return np.stack(out)


def rpe_oracle(est, ref, i, j):
    """Plain loop: mean squared angle and translation of (ref_i^-1 ref_j)^-1 (est_i^-1 est_j)."""
    E, R = pose_mats(est), pose_mats(ref)
    a2, t2 = [], []
    for p, q in zip(i, j, strict=True):
        err = np.linalg.inv(np.linalg.inv(R[p]) @ R[q]) @ (np.linalg.inv(E[p]) @ E[q])
        c = np.clip((np.trace(err[:3, :3]) - 1) / 2, -1, 1)
        a2.append(np.arccos(c) ** 2)
        t2.append(np.sum(err[:3, 3] ** 2))
    return np.mean(a2), np.mean(t2)
