"""The weights of a local polynomial fit (:class:`~dqjax.filters.Loess`) on its neighbours:
its equivalent kernel at every centre of a sequence, and the neighbours in the centre's
tangent coordinates, for :mod:`dqjax.filters.covariance`. NumPy, float64."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["RTOL", "equivalent_kernel", "neighbours", "kernels", "tangents", "reach", "movavg"]

RTOL = 1e-9
"""The degenerate-design threshold of the fit (:func:`dqjax.fits.loess._wls`'s rule)."""


def equivalent_kernel(tau: np.ndarray, valid: np.ndarray, degree: int) -> np.ndarray:
    """The equivalent kernel ``(n, W)`` of a local polynomial of ``degree`` at each of ``n``
    centres from its neighbours' time offsets ``tau`` ``(n, W)`` in kernel half-widths
    (tricube weight ``(1 - |tau|^3)^3`` inside 1) and whether each neighbour exists
    ``valid`` ``(n, W)``: the weights of the fit's value at ``tau = 0``. A centre whose design
    is degenerate for the degree takes the next lower degree (the fit's rule)."""
    a = np.abs(tau)
    u = np.clip(1 - a * a * a, 0, None)
    w = np.where(valid, u * u * u, 0.0)
    wp = [w]  # w tau^p
    for _ in range(2 * degree):
        wp.append(wp[-1] * tau)
    S = [np.sum(x, -1) for x in wp]  # the moments sum w tau^p, (n,) each
    out = np.zeros_like(w)
    todo = S[0] > 0
    for d in range(degree, -1, -1):
        A = np.stack([np.stack([S[p + q] for q in range(d + 1)], -1) for p in range(d + 1)], -2)
        det = np.linalg.det(A)
        scale = np.prod(np.diagonal(A, axis1=1, axis2=2), -1)
        ok = todo & ((np.abs(det) > RTOL * np.maximum(scale, 1e-300)) | (d == 0))
        if ok.any():
            e0 = np.zeros((int(ok.sum()), d + 1, 1))
            e0[:, 0] = 1.0
            c = np.linalg.solve(A[ok], e0)[..., 0]  # (m, d + 1)
            if ok.all():  # (no copies of the rows)
                out = sum(c[:, p, None] * wp[p] for p in range(d + 1))
            else:
                out[ok] = sum(c[:, p, None] * wp[p][ok] for p in range(d + 1))
        todo &= ~ok
    return out


def neighbours(n: int, offs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each of ``n`` centres' neighbours at the offsets ``offs``: their indices ``(n, W)``
    (clipped into the sequence) and whether each exists."""
    idx = np.arange(n)[:, None] + offs[None]
    return np.clip(idx, 0, n - 1), (idx >= 0) & (idx < n)


def kernels(
    t: np.ndarray | None, n: int, offs: np.ndarray, bws: np.ndarray, degrees: tuple[int, int],
    leave_out: bool = False, blends: tuple[float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Each block's equivalent kernel ``(n, W)`` over the offsets ``offs`` of a sequence of
    ``n`` poses at times ``t`` (seconds; samples where ``None``) with kernel half-widths
    ``bws`` ``(2,)`` in the same unit and ``degrees``; ``leave_out``: the centre left out of
    its own fit; ``blends``: a block of blend 0 gets zeros (its fit unused)."""
    ic, valid = neighbours(n, offs)
    if t is None:
        dt = (ic - np.arange(n)[:, None]).astype(np.float64)
    else:
        tt = np.asarray(t, np.float64)
        dt = tt[ic] - tt[:, None]
    if leave_out:
        valid = valid & (offs != 0)[None]
    skip = () if blends is None else tuple(k for k in range(2) if blends[k] == 0)
    out: list[np.ndarray] = []
    for k in range(2):
        if k in skip:  # a block left as it is: no fit to weigh
            out.append(np.zeros(valid.shape))
        elif k == 1 and 0 not in skip and (bws[1], degrees[1]) == (bws[0], degrees[0]):
            out.append(out[0])  # the same fit
        else:
            tau = np.where(valid, dt / float(bws[k]), 0.0)
            out.append(equivalent_kernel(tau, valid, int(degrees[k])))
    return out[0], out[1]


def tangents(Q: np.ndarray, offs: np.ndarray, blocks: Any = (0, 1)) -> dict[int, np.ndarray]:
    """Each centre's neighbours in its tangent coordinates ``(n, W, 3)`` for each of the
    ``blocks``: the rotation vector of ``r_c^-1 r_j`` (0, radians) and the position ``p_j -
    p_c`` (1)."""
    from ..geometry import algebra
    from ..geometry.components import stack, unstack

    n = len(Q)
    idx = neighbours(n, offs)[0]
    c = unstack(Q)
    out = {}
    if 0 in blocks:
        rc = tuple(np.broadcast_to(x[:, None], idx.shape) for x in c[:4])
        rj = tuple(x[idx] for x in c[:4])
        out[0] = np.asarray(algebra.rotation_vector(stack(algebra.qmul_c(algebra.qconj_c(rc), rj))))
    if 1 in blocks:
        p = stack(algebra.translation_c(c))
        out[1] = p[idx] - p[:, None]
    return out


def reach(offs: np.ndarray, t: np.ndarray | None, bws: np.ndarray, blends: tuple) -> np.ndarray:
    """The gathered window's offsets ``offs`` cut to those inside a fitted block's kernel
    half-width of some centre (the others have no weight): the work is then the chosen
    kernel's, not the widest candidate's window."""
    on = [float(b) for b, x in zip(bws, blends, strict=True) if x > 0]
    if not on:
        return offs[np.abs(offs) <= 1]
    h = max(on)
    if t is None:
        J = int(np.ceil(h)) - 1
    else:
        i = np.arange(len(t))
        hi = np.searchsorted(t, t + h, side="left") - 1 - i  # the last neighbour within h
        lo = i - np.searchsorted(t, t - h, side="right")  # and the first, before
        J = int(max(hi.max(), lo.max(), 1))
    return offs[np.abs(offs) <= max(J, 1)]


def movavg(x: np.ndarray, half: int) -> np.ndarray:
    """The moving average of ``x`` ``(n, ...)`` over ``half`` samples each side (fewer at
    the ends)."""
    k = np.ones(2 * half + 1)
    x = np.asarray(x, np.float64)
    norm = np.convolve(np.ones(len(x)), k, "same")
    out = np.apply_along_axis(lambda v: np.convolve(v, k, "same"), 0, x)
    return out / norm.reshape((-1,) + (1,) * (x.ndim - 1))
