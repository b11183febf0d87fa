"""The tangent-space lift of a block of windows: every neighbour into the left-trivialised
tangent space at its window's centre, a local fit there, and the fitted point back onto the
manifold.

- ``space="dual"``: ``X_k = log(x_i^-1 x_k)`` (6-D, jointly on DH1, :mod:`dqjax.manifold`),
  the fit on ``(a, b / scale)``, back with ``x_i exp(p)``;
- ``space="split"`` (H1 x R3): ``quat.log(r_i^-1 r_k)`` and ``t_k - t_i``, two 3-D problems
  fitted side by side, back with ``r_i exp(p_r)`` and ``t_i + p_t``.

The fit itself is the filter's (:class:`LocalFit`); this module only moves coordinates.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

import jax.numpy as jnp
from jaxtyping import Array, Float

from ..geometry import components, dualquat, manifold, quat
from . import windows

__all__ = ["Opts", "LocalFit", "smooth_block"]


class Opts(NamedTuple):
    """Static description of one call (hashable: part of a ``jit`` cache key)."""

    offs: tuple[int, ...]  # the gathered window's neighbour offsets
    timed: bool = False  # timestamps given
    unroll: bool = False  # unroll iterations (the compiled forward-only streaming path)
    placed: bool = True  # False: the paper's projection is known to be asked for (placement 0)
    plain_prior: bool = False  # True: the metric is known to be the default D = I (relative)


class LocalFit(Protocol):
    """What a windowed filter provides to the engine (see :mod:`dqjax.filters`)."""

    space: str

    def kernel(self, tau: Array, m: Array, bw: Array | None, opts: Opts) -> tuple[Array, Array]: ...

    def prior(self, X: Array, m: Array, block: slice, opts: Opts) -> Array: ...

    def dual_scale(self, dtype: Any) -> Array: ...

    def fit(self, Z: Array, w0: Array, m: Array, tau: Array, opts: Opts) -> Array: ...


def smooth_block(
    P: Float[Array, "B S 8"],
    Pt: Float[Array, "B S"] | None,
    m: Float[Array, "W L"],
    filt: LocalFit,
    bw: Array | None,
    opts: Opts,
) -> Float[Array, "B L 8"]:
    """Smooth the centres of a padded block ``P`` ``(B, L + lo + hi, 8)`` (timestamps ``Pt``
    or ``None``); ``m`` ``(W, L)`` is the block's neighbour mask, ``bw`` the kernel
    half-width (seconds, or samples without timestamps; ``None``: no time kernel)."""
    P = jnp.asarray(P)
    lo, hi = windows.reach(opts.offs)
    B, L = P.shape[0], P.shape[1] - lo - hi
    W = m.shape[0]
    m = jnp.broadcast_to(m[:, None, :], (W, B, L)).reshape(W, -1)
    tau = windows.time_offsets(Pt, opts.offs, B, L, m.dtype)
    tau, m = filt.kernel(tau, m, bw, opts)
    cs = components.unstack(P)
    if filt.space == "dual":
        x, nbrs = windows.rows(cs, opts.offs, L)
        X = windows.soa([manifold.log_at_c(x, y) for y in nbrs])  # (W, 6, n)
        w0 = filt.prior(X, m, slice(0, 6), opts)
        inv = jnp.broadcast_to(1 / filt.dual_scale(P.dtype), (3,)).astype(P.dtype)
        unit = jnp.concatenate([jnp.ones(3, P.dtype), inv])
        p = filt.fit(X * unit[None, :, None], w0, m, tau, opts) / unit[:, None]
        return components.stack(manifold.exp_at_c(x, windows.split_rows(p, (B, L))))
    # split: rotation and translation as two 3-D problems side by side
    r, rn = windows.rows(cs[:4], opts.offs, L)
    t, tn = windows.rows(dualquat.translation_c(cs), opts.offs, L)
    rc = quat.conj_c(r)
    A = windows.soa([quat.log_c(quat.mul_c(rc, y)) for y in rn])
    T = windows.soa([tuple(a - b for a, b in zip(y, t, strict=True)) for y in tn])
    wa = filt.prior(A, m, slice(0, 3), opts)
    wt = filt.prior(T, m, slice(3, 6), opts)
    n = A.shape[-1]
    both = lambda a, b: jnp.concatenate([a, b], axis=-1)
    p = filt.fit(both(A, T), both(wa, wt), both(m, m), both(tau, tau), opts)
    rot = quat.mul_c(r, quat.exp_c(windows.split_rows(p[:, :n], (B, L))))
    tr = tuple(a + b for a, b in zip(t, windows.split_rows(p[:, n:], (B, L)), strict=True))
    return components.stack(dualquat.from_rt_c(rot, tr))
