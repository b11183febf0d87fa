"""The covariance of any windowed filter's output by its linearisation: the Jacobian of its
smoothed poses (and one-frame increments) with respect to a perturbation of each input pose,
by forward-mode autodiff of :func:`dqjax.smooth` itself, for
:mod:`dqjax.filters.covariance` (the filters without a closed-form kernel: PCA, WPCA, IRLS,
and ``Loess`` with a metric prior or a learnable window).

**The Jacobian.** With right perturbations ``e_j`` of the inputs (``Q_j exp(e_j / 2)``) and
of the outputs (``S_i exp(d_i / 2)``), ``d_i = sum_j J_ij e_j``: ``J_ij`` ``(6, 6)`` is zero
beyond the window's reach ``h`` (the gathered window's half-width), so ``2 h + 2`` colours of
inputs perturbed together, each in six directions, give every block exactly (``12 h + 12``
Jacobian-vector products of the smoother, in one program). It differentiates through
everything the filter does: a principal line's direction, WPCA's and IRLS' weights, the
robust steps. The poses are first moved near the origin (a rigid motion of the whole
trajectory, which the filters do not see), so float32 keeps far coordinates.

**The noise.** As :mod:`~dqjax.chooser.propagate`'s: white pose noise of a given covariance
``C_j``, ``P_i = sum_j J_ij C_j J_ij'``; or the default's model of the increments' noise per
block (isotropic, a third of each block's variance on each axis): the poses' stationary part
``c(l)`` for the poses, and the increments' autocovariance ``gamma(l)`` for the increments,
whose weights on the increments are the cumulative sums of those on the poses (which sum to
zero).

**The bias**, as :mod:`~dqjax.chooser.propagate`'s
(:func:`~dqjax.chooser.propagate.bias2`): the filter's output against a local polynomial of
half its reach (of the filter's degree; a line for the line fits), beyond what the noise
gives that difference.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from ..chooser.equivalent import movavg, tangents
from ..geometry import algebra, dualquat
from ..geometry.components import stack, unstack

__all__ = ["jacobians", "propagate", "propagate_white", "bias2"]


def jacobians(
    filt: Any, Q: np.ndarray, t: np.ndarray | None, h: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The Jacobians of ``filt``'s output on poses ``Q`` ``(n, 8)`` at times ``t``: of each
    smoothed pose on the inputs at offsets ``-h .. h`` ``(n, 2h + 1, 6, 6)``, and of each
    one-frame increment on those at ``-h .. h + 1`` ``(n - 1, 2h + 2, 6, 6)`` (module doc);
    zero where an input is outside the sequence; and the poses and the smoothed poses in
    the frame they were differentiated in (``Q``'s middle pose at the origin)."""
    n, K = len(Q), 2 * h + 2
    c = unstack(np.asarray(Q, np.float64))  # moved near the origin, in float64
    Q = stack(algebra.mul_c(algebra.conj_c(tuple(x[n // 2] for x in c)), c))
    dt = jnp.result_type(float)
    T = np.zeros((K, 6, n, 6))
    for c in range(K):
        T[c, np.arange(6)[:, None], np.arange(c, n, K)[None, :], np.arange(6)[:, None]] = 1
    tj = None if t is None else jnp.asarray(np.asarray(t, np.float64) - t[0], dt)
    S0, dp, di = _program()(filt, jnp.asarray(Q, dt), tj, jnp.asarray(T.reshape(K * 6, n, 6), dt))
    dp, di = (np.asarray(x, np.float64).reshape(K, 6, -1, 6) for x in (dp, di))
    Jp, Ji = _gathered(dp, n, range(-h, h + 1), K), _gathered(di, n, range(-h, h + 2), K)
    return Jp, Ji, Q, np.asarray(S0, np.float64)


@functools.cache
def _program() -> Any:
    """The Jacobian-vector products of :func:`jacobians`: one program per filter
    configuration and shape (jitted on first use)."""
    from .. import smooth

    def run(filt: Any, Q: jax.Array, t: Any, T: jax.Array) -> tuple[jax.Array, ...]:
        S0 = smooth(Q, filt, timestamps=t)
        inc = lambda X: dualquat.mul(dualquat.conj(X[:-1]), X[1:])

        def out(e: jax.Array) -> tuple[jax.Array, jax.Array]:
            S = smooth(dualquat.mul(Q, dualquat.exp(e / 2)), filt, timestamps=t)
            return (2 * dualquat.log(dualquat.mul(dualquat.conj(S0), S)),
                    2 * dualquat.log(dualquat.mul(dualquat.conj(inc(S0)), inc(S))))  # fmt: skip

        zero = jnp.zeros(T.shape[1:], T.dtype)
        # six directions at a time: faster than all at once (memory), on CPU about 3x
        return S0, *jax.lax.map(lambda v: jax.jvp(out, (zero,), (v,))[1], T, batch_size=6)

    return jax.jit(run)


def _gathered(d: np.ndarray, n: int, offs: range, K: int) -> np.ndarray:
    """The responses ``d`` ``(K, 6, m, 6)`` (colour, input direction, output, output
    component) as Jacobians ``(m, len(offs), 6, 6)`` on the inputs ``i + o``."""
    m = d.shape[2]
    J = np.zeros((m, len(offs), 6, 6))
    i = np.arange(m)
    for a, o in enumerate(offs):
        j = i + o
        ok = (j >= 0) & (j < n)
        J[i[ok], a] = np.swapaxes(d[j[ok] % K, :, i[ok], :], 1, 2)
    return J


def _lags(J: np.ndarray, S: list[np.ndarray]) -> np.ndarray:
    """``sum_(a, b) J_a S(|a - b|) J_b'`` per row of ``J`` ``(m, W, 6, 6)``, ``S`` the
    noise's autocovariance matrices ``(6, 6)`` at lags ``0 ..``."""
    P = np.einsum("nwpq,qr,nwsr->nps", J, S[0], J)
    for lag in range(1, min(len(S), J.shape[1])):
        X = np.einsum("nwpq,qr,nwsr->nps", J[:, :-lag], S[lag], J[:, lag:])
        P += X + np.swapaxes(X, 1, 2)
    return P


def _isotropic(acovs: tuple[np.ndarray, np.ndarray]) -> list[np.ndarray]:
    """Block-diagonal autocovariance matrices of each block's ``acov`` (a third per axis)."""
    L = max(len(a) for a in acovs)
    pad = [np.concatenate([np.asarray(a, np.float64), np.zeros(L - len(a))]) for a in acovs]
    return [np.diag(np.repeat([pad[0][k], pad[1][k]], 3) / 3) for k in range(L)]


def propagate(
    Jp: np.ndarray, Ji: np.ndarray, pose_acovs: tuple, gammas: tuple
) -> tuple[np.ndarray, np.ndarray]:
    """The poses' ``(n, 6, 6)`` and increments' ``(n - 1, 6, 6)`` covariances under the
    noise model (module doc): ``pose_acovs`` each block's poses' stationary autocovariance,
    ``gammas`` each block's increments' (:func:`~dqjax.chooser.propagate.pose_noise`)."""
    A = -np.cumsum(Ji, axis=1)[:, :-1]  # the increment's weights on the increments
    return _lags(Jp, _isotropic(pose_acovs)), _lags(A, _isotropic(gammas))


def propagate_white(
    Jp: np.ndarray, Ji: np.ndarray, C: np.ndarray, h: int
) -> tuple[np.ndarray, np.ndarray]:
    """The covariances under white pose noise of covariance ``C`` ``(n, 6, 6)``."""
    n = len(C)
    out = []
    for J in (Jp, Ji):  # (both from offset -h)
        j = np.arange(len(J))[:, None] - h + np.arange(J.shape[1])[None, :]
        Cj = np.where(((j >= 0) & (j < n))[..., None, None], C[np.clip(j, 0, n - 1)], 0.0)
        out.append(np.einsum("nwpq,nwqr,nwsr->nps", J, Cj, J))
    return out[0], out[1]


def _blockwise(l: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Per-block scalar kernels ``(m, W)`` each as the Jacobian ``(m, W, 6, 6)`` they are."""
    J = np.zeros(l[0].shape + (6, 6))
    for a in range(6):
        J[..., a, a] = l[a // 3]
    return J


def bias2(
    Q: np.ndarray, S: np.ndarray, Jp: np.ndarray, Ji: np.ndarray,
    narrow: tuple[np.ndarray, np.ndarray], h: int, pose_acovs: tuple,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Each block's local squared bias of the poses ``(n, 2)`` and increments ``(n - 1, 2)``:
    the smoothed poses ``S`` against the fit of the kernels ``narrow`` (each block's ``(n, 2h
    + 1)``) on the poses ``Q``, ``D``; its mean square over ``h`` poses each side less what
    the noise gives it (the Jacobians' difference under the poses' noise), at least 0."""
    offs = np.arange(-h, h + 1)
    X = tangents(Q, offs)
    own = tangents(np.concatenate([Q, S]), np.array([0, len(Q)]))  # (each pose, its fit)
    n = len(Q)
    D = np.stack([np.einsum("nw,nwc->nc", narrow[k], X[k]) - own[k][:n, 1] for k in range(2)], 1)
    Ln = _blockwise(narrow)
    Li = np.zeros((n - 1, 2 * h + 2, 6, 6))
    Li[:, 1:] += Ln[1:]
    Li[:, :-1] -= Ln[:-1]
    S_pose = _isotropic(pose_acovs)
    vd, vi = _lags(Jp - Ln, S_pose), _lags(Ji - Li, S_pose)
    tr = lambda V: np.stack([np.trace(V[:, 3 * k : 3 * k + 3, 3 * k : 3 * k + 3], axis1=1,
                                      axis2=2) for k in range(2)], 1)  # fmt: skip
    bp = np.maximum(movavg(np.sum(D**2, -1), h) - movavg(tr(vd), h), 0.0)
    di = np.sum(np.diff(D, axis=0) ** 2, -1)
    bi = np.maximum(movavg(di, h) - movavg(tr(vi), h), 0.0)
    return bp, bi
