"""Poses whose position is absurd beside their neighbours (a corrupt line: a translation of
1e30 in a file of centimetre steps), found before a concrete call smooths them: one such
pose wrecks every sum over the sequence (the local frame's centre, the default's noise
estimate, a window's least squares) in float64 too, and with them every pose of the
output. :func:`absurd` finds them; :func:`filled` puts each one between its neighbours
(their interpolation), so that the fit treats it as a missing sample: the output there is
the fit of its neighbours, as a robust fit would give it. The call names each one
(``smooth`` warns; ``dqjax smooth`` says so on standard error).

A pose ``i`` is absurd where its distance from the median position of its (up to four)
nearest neighbours is more than :data:`ABSURD` times the larger of their own spread about
that median and the sequence's median step (and more than a millionth of the positions'
scale, for a sequence that does not move): a spike, not a jump (at a jump the neighbours
spread as widely as the pose is off)."""

from __future__ import annotations

import numpy as np

from ..geometry import algebra
from ..geometry.components import stack, unstack

__all__ = ["ABSURD", "absurd", "filled", "positions"]

ABSURD = 1e3
"""How many times its neighbours' spread (or the median step) a pose must lie from them to
be absurd (module doc)."""


def positions(Q: np.ndarray) -> np.ndarray:
    """The positions ``(..., N, 3)`` of poses ``(..., N, 8)``."""
    return stack(algebra.translation_c(unstack(Q)))


def absurd(Q: np.ndarray) -> np.ndarray:
    """The absurd poses of ``Q`` ``(..., N, 8)`` (float, NumPy): booleans ``(..., N)``
    (module doc)."""
    p = positions(np.asarray(Q, np.float64))
    n = p.shape[-2]
    bad = np.zeros(p.shape[:-1], bool)
    if n < 3 or not np.all(np.isfinite(p)):
        return bad
    step = np.median(np.linalg.norm(np.diff(p, axis=-2), axis=-1), axis=-1)  # (...)
    scale = 1e-6 * (1.0 + np.median(np.linalg.norm(p, axis=-1), axis=-1))
    offs = [o for o in (-2, -1, 1, 2)]
    idx = np.arange(n)
    nb = np.stack([np.clip(idx + o, 0, n - 1) for o in offs], axis=-1)  # (N, 4)
    # at the ends the clipped neighbours repeat: the pose itself is never among them
    nb = np.where(nb == idx[:, None], np.where(idx[:, None] < n // 2, idx[:, None] + 3,
                                                idx[:, None] - 3).clip(0, n - 1), nb)  # fmt: skip
    P = p[..., nb, :]  # (..., N, 4, 3)
    m = np.median(P, axis=-2)  # (..., N, 3)
    dev = np.linalg.norm(p - m, axis=-1)
    spread = np.median(np.linalg.norm(P - m[..., None, :], axis=-1), axis=-1)
    floor = np.maximum(np.maximum(spread, step[..., None]), scale[..., None])
    return dev > ABSURD * floor


def filled(Q: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """``Q`` ``(..., N, 8)`` with each ``bad`` pose put between its nearest good neighbours
    by index (the translation linear, the rotation normalised-linear with the signs made
    alike; the end's nearest good pose at an end); a copy, float64."""
    Q = np.array(Q, np.float64)
    flat, fb = Q.reshape(-1, *Q.shape[-2:]), bad.reshape(-1, Q.shape[-2])
    for row, b in zip(flat, fb, strict=True):
        good = np.flatnonzero(~b)
        if not b.any() or good.size == 0:
            continue
        r = row[:, :4].copy()
        r *= np.where(np.sum(r * r[good[0]], axis=-1, keepdims=True) < 0, -1.0, 1.0)
        p = positions(row)
        for i in np.flatnonzero(b):
            lo, hi = good[good < i], good[good > i]
            j = lo[-1] if lo.size else hi[0]
            k = hi[0] if hi.size else lo[-1]
            w = 0.0 if j == k else (i - j) / (k - j)
            rq = (1 - w) * r[j] + w * (r[k] if np.dot(r[j], r[k]) >= 0 else -r[k])
            rq /= np.linalg.norm(rq)
            t = (1 - w) * p[j] + w * p[k]
            row[i] = stack(algebra.from_rt_c(tuple(rq[:, None]), tuple(t[:, None])))[0]
    return Q
