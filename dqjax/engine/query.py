"""The windowed fits evaluated at any time (:func:`dqjax.smooth` with ``at=``).

Each query time ``s`` takes the sample nearest to it as its centre pose and the window of
neighbours around that sample; the neighbours' time offsets are taken from ``s`` itself, so
a filter that fits a curve in time (:class:`~dqjax.filters.Loess`) returns that curve's
value at ``s``. The body velocity at ``s`` is the time derivative of the returned pose
(forward-mode, :func:`jax.jvp`): ``2 S^-1 dS/ds``, the pure dual quaternion
``(0, omega, 0, v)``.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..geometry import dualquat
from .lift import LocalFit, Opts, smooth_block

__all__ = ["at", "body_twist"]


def at(
    Q: Float[Array, "N 8"],
    t: Float[Array, " N"],
    tq: Float[Array, " M"],
    filt: LocalFit,
    weights: Float[Array, " W"],
    bw: Array,
    opts: Opts,
) -> Float[Array, "M 8"]:
    """The filter's fit at the query times ``tq`` (seconds) of one trajectory ``Q`` with
    timestamps ``t`` (non-decreasing); ``weights`` per offset of ``opts.offs``."""
    n = Q.shape[0]
    j = jnp.clip(jnp.searchsorted(t, tq), 1, n - 1)
    c = jnp.where(jnp.abs(t[j - 1] - tq) <= jnp.abs(t[j] - tq), j - 1, j)
    idx = c[:, None] + jnp.asarray(opts.offs)[None, :]  # (M, W)
    valid = (idx >= 0) & (idx < n)
    idx = jnp.clip(idx, 0, n - 1)
    m = (valid.astype(Q.dtype) * weights.astype(Q.dtype)[None, :]).T[:, :, None]  # (W, M, 1)
    out = smooth_block(Q[idx], t[idx], m, filt, bw, opts, t_centre=tq[:, None])
    return out[:, 0]


def body_twist(
    pose_at: Callable[[Array], Array], tq: Float[Array, " M"]
) -> tuple[Float[Array, "M 8"], Float[Array, "M 6"]]:
    """The poses ``pose_at(tq)`` ``(M, 8)`` and the body twist ``(M, 6)`` there: angular
    velocity (radians per second) and linear velocity (length units per second), both in
    the body frame, from the derivative of ``pose_at`` along time."""
    S, dS = jax.jvp(pose_at, (tq,), (jnp.ones_like(tq),))
    V = 2 * dualquat.mul(dualquat.conj(S), dS)
    return S, jnp.concatenate([V[..., 1:4], V[..., 5:8]], axis=-1)
