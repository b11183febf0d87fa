"""How sure each smoothed pose is: the covariance of a windowed filter's output, for every
pose and every one-frame increment (``smooth(covariance=)``). NumPy, float64. A local
polynomial smoother (:class:`~dqjax.filters.Loess`, so the default) has a closed form, its
equivalent kernels (:mod:`dqjax.chooser.equivalent`) with the noise propagated through them
(:mod:`dqjax.chooser.propagate`, whose module doc has the model: the noise, the frames, the
bias and what it leaves out); the other windowed filters (the line fits, and ``Loess`` with a
metric prior or a learnable window) are linearised by autodiff
(:mod:`dqjax.filters.linearised`) under the same noise and bias terms. This module picks the
route for a filter and its noise (the default's fitted model, the same model fitted to the
increments for an explicit filter, or the covariance a user gives).
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np

from ..chooser.equivalent import kernels, reach, tangents
from ..chooser.propagate import Covariance, bias2, from_model, pose_noise, white, white_acovs
from . import linearised
from .auto import Auto
from .loess import Loess
from .windowed import Windowed

__all__ = ["of"]


def of(
    filt: Any,
    Q: np.ndarray,
    t: np.ndarray | None,
    choices: Any,
    given: Any = None,
    lengths: np.ndarray | None = None,
) -> Covariance:
    """The covariances of :func:`dqjax.smooth`'s output (``covariance=``): poses ``Q``
    ``(..., N, 8)`` (concrete), timestamps ``t`` ``(..., N)`` or ``None``, smoothed by
    ``filt`` (a windowed filter, or the default with its ``choices``: one
    :class:`~dqjax.filters.Choice` per trajectory); the noise: the default's fitted model,
    the same model fitted to the increments for an explicit filter, or ``given``: the
    poses' own noise covariance ``(6, 6)`` or ``(..., N, 6, 6)`` (white). Each block's local
    squared bias is added (module doc). ``lengths`` ``(...)``: each trajectory's count of
    poses, the rest padding, whose covariances are NaN (no pose there)."""
    lead, n = Q.shape[:-2], Q.shape[-2]
    Qf = np.asarray(Q, np.float64).reshape(-1, n, 8)
    tf = (
        None
        if t is None
        else np.broadcast_to(np.asarray(t, np.float64), lead + (n,)).reshape(-1, n)
    )
    C = None if given is None else _given(given, lead, n)
    if not isinstance(filt, Auto):
        choices = None  # an explicit filter: the noise model fitted to the data
    cs = [choices] if choices is not None and not isinstance(choices, list) else choices
    lens = np.broadcast_to(n if lengths is None else np.asarray(lengths), lead).reshape(-1)
    out_p, out_i = np.full((len(Qf), n, 6, 6), np.nan), np.full((len(Qf), n - 1, 6, 6), np.nan)
    for b, m in enumerate(lens):
        p, i = _one(filt if cs is None else cs[b].filter, Qf[b, :m],
                    None if tf is None else tf[b, :m], None if cs is None else cs[b], b,
                    None if C is None else C[b, :m])  # fmt: skip
        out_p[b, :m], out_i[b, : m - 1] = p, i
    return Covariance(out_p.reshape(lead + (n, 6, 6)), out_i.reshape(lead + (n - 1, 6, 6)))


def _one(filt: Any, Q: np.ndarray, tb: np.ndarray | None, choice: Any, b: int,
         C: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """:func:`of` of one trajectory ``b``: poses ``Q`` ``(N, 8)``, times ``tb``, smoothed by
    ``filt`` (the default's ``choice``, or ``None``), the noise given ``C`` ``(N, 6, 6)``
    or ``None``: the poses' and the increments' covariances."""
    n = len(Q)
    if _linearised(filt):
        return _by_jacobian(filt, Q, tb, choice, b, C)
    f = _checked(filt)
    bws = np.broadcast_to(np.asarray(f.kernel_halfwidth(tb, jnp.result_type(float)),
                                     np.float64), (2,))  # fmt: skip
    blends = tuple(float(x) for x in np.asarray(f.blend, np.float64))
    offs = reach(np.asarray(f._gather(n, tb), np.int64), tb, bws, blends)
    ls = kernels(tb, n, offs, bws, f.degree, f.leave_out, blends)
    if C is not None:
        p, i = white(ls, offs, blends, C)
        acovs = white_acovs(C)
    else:
        gammas = _gammas(choice, Q, tb, b)
        p, i = from_model(ls, offs, blends, gammas)
        acovs = [pose_noise(g) for g in gammas]
    unit = 1.0 if tb is None else float(np.median(np.diff(tb)))
    compared = [k for k in range(2) if blends[k] > 0 and bws[k] / 2 >= 1.5 * unit]
    if compared:  # a narrower fit to compare with
        nb = tuple(x if k in compared else 0.0 for k, x in enumerate(blends))
        near = reach(offs, tb, bws / 2, nb)  # (its own reach: half the work)
        at = np.searchsorted(offs, near)
        narrow = [np.zeros((n, len(offs))) for _ in range(2)]
        for k, l2 in enumerate(kernels(tb, n, near, bws / 2, f.degree, f.leave_out, nb)):
            narrow[k][:, at] = l2
        X = tangents(Q, offs, compared)
    for k in compared:
        bp, bi = bias2(X[k], ls[k], narrow[k], offs, blends[k], acovs[k], int(offs.max()))
        for a in range(3 * k, 3 * k + 3):
            p[:, a, a] += bp / 3
            i[:, a, a] += bi / 3
    return p, i


def _given(given: Any, lead: tuple, n: int) -> np.ndarray:
    """The poses' noise covariance a user gives, checked, ``(B, N, 6, 6)``."""
    C = np.asarray(given, np.float64)
    ok = C.shape[-2:] == (6, 6) and C.ndim in (2, len(lead) + 3) and np.isfinite(C).all()
    if ok and C.ndim > 2:
        ok = C.shape[:-2] == lead + (n,)
    if ok:
        ok = bool(np.all(np.linalg.eigvalsh(0.5 * (C + np.swapaxes(C, -1, -2))) >= 0))
    if not ok:
        raise ValueError(
            "smooth: covariance= must be True or the poses' noise covariance: finite, "
            f"symmetric positive semi-definite, of shape (6, 6) or {lead + (n, 6, 6)}; got "
            f"shape {C.shape}"
        )
    return np.broadcast_to(C, lead + (n, 6, 6)).reshape(-1, n, 6, 6)


def _linearised(f: Any) -> bool:
    """Whether ``f``'s covariance is its linearisation's (:mod:`.linearised`): a windowed
    filter other than a closed-form :class:`~dqjax.filters.Loess` (one without a metric
    prior or a learnable window)."""
    closed = isinstance(f, Loess) and f.L is None and not f.window.soft
    return isinstance(f, Windowed) and not closed


def _by_jacobian(filt: Any, Q: np.ndarray, tb: np.ndarray | None, choice: Any, b: int,
                 C: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """:func:`_one` by the filter's Jacobian (:mod:`.linearised`)."""
    n = len(Q)
    h = int(np.max(np.abs(np.asarray(filt._gather(n, tb)))))
    Jp, Ji, Ql, Sl = linearised.jacobians(filt, Q, tb, h)
    if C is not None:
        p, i = linearised.propagate_white(Jp, Ji, C, h)
        acovs = [c for c, _ in white_acovs(C)]
    else:
        gammas = _gammas(choice, Q, tb, b)
        acovs = [pose_noise(g)[0] for g in gammas]
        p, i = linearised.propagate(Jp, Ji, tuple(acovs), gammas)
    if h >= 3:  # a narrower fit to compare with
        unit = 1.0 if tb is None else float(np.median(np.diff(tb)))
        degree = filt.degree if isinstance(filt, Loess) else (1, 1)
        offs = np.arange(-h, h + 1)
        narrow = kernels(tb, n, offs, np.full(2, h / 2 * unit), degree)
        bp, bi = linearised.bias2(Ql, Sl, Jp, Ji, narrow, h, tuple(acovs))
        for a in range(6):
            p[:, a, a] += bp[:, a // 3] / 3
            i[:, a, a] += bi[:, a // 3] / 3
    return p, i


def _checked(f: Any) -> Any:
    """The filter, where its covariance is written (a windowed filter, module doc), else an
    error naming it."""
    if not isinstance(f, Loess) or f.L is not None or f.window.soft:
        raise ValueError(
            "smooth: covariance= is for the default and the windowed filters (Loess, PCA, "
            f"WPCA, IRLS), not {type(f).__name__}"
        )
    return f


def _gammas(choice: Any, Q: np.ndarray, t: np.ndarray | None, b: int) -> tuple[np.ndarray, ...]:
    """Each block's noise model of the increments: the default's ``choice``, or the same
    model fitted to ``Q``'s (an explicit filter); an error where none could be fitted."""
    ch = choice if choice is not None else Auto().choose(Q, t)
    for name, blk in (("rotation", ch.rotation), ("translation", ch.translation)):
        if blk.gamma is None or not np.isfinite(blk.gamma).all():
            raise ValueError(
                f"smooth: covariance=True: no noise model of the {name} could be fitted to "
                f"trajectory {b}'s increments ({blk.reason}); pass the poses' noise covariance "
                "instead (covariance=<a (6, 6) array>)"
            )
    return ch.rotation.gamma, ch.translation.gamma
