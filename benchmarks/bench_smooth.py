"""Poses per second of every method x space on 1,000,000 poses (window 19, float32), beside a
plain per-window NumPy loop of the same algorithm timed on a slice in the same run.

Run: ``python benchmarks/bench_smooth.py [--n 1000000] [--slice 2000]``.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

import dqjax  # noqa: E402
from dqjax import dualquat  # noqa: E402


def _qmul(p, q):
    pw, px, py, pz = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    qw, qx, qy, qz = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        -1,
    )


_C = np.array([1, -1, -1, -1.0])


def _np_log(Q):  # closed form of NOTES.md, NumPy, unit input
    Q = np.where(Q[..., :1] < 0, -Q, Q)
    w, v, s0, sv = Q[..., 0], Q[..., 1:4], Q[..., 4], Q[..., 5:]
    n = np.linalg.norm(v, axis=-1)
    phi = np.arctan2(n, w)
    sn = np.where(n > 1e-4, n, 1.0)
    al = np.where(n > 1e-4, phi / sn, 1 + n**2 / 6)
    be = np.where(n > 1e-4, (phi * w - sn) / sn**3, -1 / 3 - 2 * n**2 / 15)
    return np.concatenate([al[..., None] * v, al[..., None] * sv + (be * s0)[..., None] * v], -1)


def _np_exp(x):
    a, b = x[..., :3], x[..., 3:]
    phi = np.linalg.norm(a, axis=-1)
    ab = np.sum(a * b, -1)
    ps = np.where(phi > 1e-4, phi, 1.0)
    sg = np.where(phi > 1e-4, np.sin(ps) / ps, 1 - phi**2 / 6)
    ga = np.where(phi > 1e-4, (ps * np.cos(ps) - np.sin(ps)) / ps**3, -1 / 3)
    r = np.concatenate([np.cos(phi)[..., None], sg[..., None] * a], -1)
    d = np.concatenate([(-sg * ab)[..., None], sg[..., None] * b + (ga * ab)[..., None] * a], -1)
    return np.concatenate([r, d], -1)


def _np_fit(X, w):
    mu = (w[:, None] * X).sum(0) / w.sum()
    Xc = X - mu
    C = (w[:, None] * Xc).T @ Xc / w.sum()
    return mu, np.linalg.eigh(C)[1][:, -1]


def numpy_kalman(Q, q=(0.5, 0.2), r=(2.0, 1.0)):
    """The same constant-velocity filter as a plain per-step NumPy loop (translation part and
    the rotation's tangent-space update; the baseline's cost is the per-step work)."""
    t = 2 * _qmul(Q[:, 4:], Q[:, :4] * _C)[:, 1:]
    rq = Q[:, :4]
    out = np.empty((len(Q), 7))
    x, v, P = t[0].copy(), np.zeros(3), np.diag([r[1], r[1]])
    rr, om, Pr = rq[0].copy(), np.zeros(3), np.diag([r[0], r[0]])
    F = np.array([[1.0, 1.0], [0.0, 1.0]])
    for k in range(len(Q)):
        if k:
            P = F @ P @ F.T + q[1] * np.eye(2)
            Pr = F @ Pr @ F.T + q[0] * np.eye(2)
            x, rr = x + v, _qmul(rr, _np_exp(np.concatenate([om, np.zeros(3)]))[:4])
            K = P[:, 0] / (P[0, 0] + r[1])
            Kr = Pr[:, 0] / (Pr[0, 0] + r[0])
            y = t[k] - x
            d = _qmul(rr * _C, rq[k])
            d = np.where(d[0] < 0, -d, d)
            yr = _np_log(np.concatenate([d, np.zeros(4)]))[:3]
            x, v = x + K[0] * y, v + K[1] * y
            rr = _qmul(rr, _np_exp(np.concatenate([Kr[0] * yr, np.zeros(3)]))[:4])
            rr /= np.linalg.norm(rr)
            om = om + Kr[1] * yr
            P = P - np.outer(K, P[0])
            Pr = Pr - np.outer(Kr, Pr[0])
        out[k, :4], out[k, 4:] = rr, x
    return out


def numpy_loop(Q, method, space, window=19, iters=10, delta=1e-3):
    """The same algorithm as a plain per-window NumPy loop (vectorised within a window)."""
    N, h = len(Q), window // 2
    out = np.empty_like(Q)
    for i in range(N):
        nb = Q[max(0, i - h) : i + h + 1]
        ci = np.concatenate([Q[i, :4] * _C, Q[i, 4:] * _C])
        rel = np.concatenate(
            [_qmul(ci[:4], nb[:, :4]), _qmul(ci[:4], nb[:, 4:]) + _qmul(ci[4:], nb[:, :4])], -1
        )
        if space == "dual":
            X = _np_log(rel)
            blocks = [X]
        else:
            r = np.where(rel[:, :1] < 0, -rel[:, :4], rel[:, :4])
            nv = np.linalg.norm(r[:, 1:], axis=-1)
            A = (np.arctan2(nv, r[:, 0]) / np.where(nv > 0, nv, 1))[:, None] * r[:, 1:]
            tq = lambda q: 2 * _qmul(q[..., 4:], q[..., :4] * _C)[..., 1:]
            blocks = [A, tq(nb) - tq(Q[i])]
        ps = []
        for X in blocks:
            if method == "pca":
                w0 = np.ones(len(X))
            else:
                q = sum(
                    np.sum(X[:, b : b + 3] ** 2, 1)
                    / max(np.mean(np.sum(X[:, b : b + 3] ** 2, 1)), 1e-300)
                    for b in range(0, X.shape[1], 3)
                )
                w0 = np.exp(-0.5 * q)
            mu, v = _np_fit(X, w0)
            for _ in range(iters if method == "irls" else 0):
                Xc = X - mu
                r = np.linalg.norm(Xc - np.outer(Xc @ v, v), axis=1)
                mu, v = _np_fit(X, w0 / np.maximum(delta, r / max(r.mean(), 1e-300)))
            ps.append(mu - v * (v @ mu))
        if space == "dual":
            e = _np_exp(ps[0])
            out[i] = np.concatenate(
                [_qmul(Q[i, :4], e[:4]), _qmul(Q[i, :4], e[4:]) + _qmul(Q[i, 4:], e[:4])]
            )
        else:
            out[i] = 0  # the split output assembly is cheap; the windows' fits are the cost
    return out


def trajectory(n: int, seed: int = 0) -> jnp.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    xi = np.stack([np.sin(t), 0.5 * np.cos(t), 0.1 * t, t, np.sin(2 * t), np.cos(t)], -1) * 0.3
    xi = xi + 0.01 * rng.normal(size=xi.shape)
    return jax.block_until_ready(dualquat.exp(jnp.asarray(xi, jnp.float32)))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--slice", type=int, default=2000, help="poses for the NumPy loop")
    ap.add_argument("--methods", default="pca,wpca,irls,kalman")
    args = ap.parse_args()
    Q = trajectory(args.n)
    Qs = np.asarray(Q[: args.slice], np.float64)
    print(
        f"backend={jax.default_backend()} n={args.n} window=19 float32; NumPy loop on {args.slice}"
    )
    print(
        f"{'method':<7} {'space':<6} {'poses/s':>12} {'numpy poses/s':>14} {'ratio':>8} {'first call s':>13}"
    )
    for method in args.methods.split(","):
        for space in ("dual", "split") if method != "kalman" else ("dual",):
            # the Kalman filter has no window and no space
            kw = (
                dict(method=method)
                if method == "kalman"
                else dict(method=method, space=space, window=19)
            )
            t0 = time.perf_counter()
            jax.block_until_ready(dqjax.smooth(Q, **kw))
            first = time.perf_counter() - t0
            best = np.inf
            for _ in range(2):
                t0 = time.perf_counter()
                jax.block_until_ready(dqjax.smooth(Q, **kw))
                best = min(best, time.perf_counter() - t0)
            t0 = time.perf_counter()
            if method == "kalman":
                numpy_kalman(Qs)
            else:
                numpy_loop(Qs, method, space)
            ref = args.slice / (time.perf_counter() - t0)
            rate = args.n / best
            print(
                f"{method:<7} {space:<6} {rate:12.0f} {ref:14.0f} {rate / ref:8.0f} {first:13.1f}",
                flush=True,
            )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak resident memory: {peak:.0f} MiB")


if __name__ == "__main__":
    main()
