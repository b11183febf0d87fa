"""The windowed fits evaluated at any time (:func:`dqjax.smooth` with ``at=``).

Each query time ``s`` takes the sample nearest to it as its centre pose and the window of
neighbours around that sample; the neighbours' time offsets are taken from ``s`` itself, so
a filter that fits a curve in time (:class:`~dqjax.filters.Loess`) returns that curve's
value at ``s``. The input at ``s`` is the geodesic (screw-linear) interpolation between the
two samples that bracket it (the end sample outside the span), and the filter's blend moves
that pose toward the fit, as it moves a sample toward its fit: a block left alone (blend 0)
gives the input's own trajectory at ``s``, not the nearest sample. Where the samples are
further apart than the kernel's half-width, the kernel at ``s`` is widened to hold two
samples on either side (a fit from no sample would be the nearest sample again). The body
velocity at ``s`` is the time derivative of the returned pose (forward-mode,
:func:`jax.jvp`): ``2 S^-1 dS/ds``, the pure dual quaternion ``(0, omega, 0, v)``.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..geometry import dualquat
from .lift import Win, smooth_block, toward

__all__ = ["at", "body_twist"]


def at(
    Q: Float[Array, "N 8"],
    t: Float[Array, " N"],
    tq: Float[Array, " M"],
    win: Win,
) -> Float[Array, "M 8"]:
    """The filter's fit at the query times ``tq`` (seconds) of one trajectory ``Q`` with
    timestamps ``t`` (non-decreasing), with the call's windows ``win`` (its half-width one
    for all or one per block)."""
    n = Q.shape[0]
    filt, weights, bw, opts = win.filt, win.weights, win.bw, win.opts
    j = jnp.clip(jnp.searchsorted(t, tq), 1, n - 1)
    c = jnp.where(jnp.abs(t[j - 1] - tq) <= jnp.abs(t[j] - tq), j - 1, j)
    idx = c[:, None] + jnp.asarray(opts.offs)[None, :]  # (M, W)
    valid = (idx >= 0) & (idx < n)
    idx = jnp.clip(idx, 0, n - 1)
    m = (valid.astype(Q.dtype) * weights.astype(Q.dtype)[None, :]).T[:, :, None]  # (W, M, 1)
    ones = jnp.ones(2, Q.dtype)
    # two samples on either side well inside the kernel (a fit needs points around s)
    reach = 1.5 * jnp.maximum(tq - t[jnp.maximum(j - 2, 0)], t[jnp.minimum(j + 1, n - 1)] - tq)
    bwq = jnp.maximum(jnp.asarray(bw, Q.dtype)[:, None], reach[None, :].astype(Q.dtype))
    fit = smooth_block(Q[idx], t[idx], m, win.replace(bw=bwq), t_centre=tq[:, None], blend=ones)
    span = t[j] - t[j - 1]
    tau = jnp.where(span > 0, (tq - t[j - 1]) / jnp.where(span > 0, span, 1), 0)
    base = dualquat.sclerp(Q[j - 1], Q[j], jnp.clip(tau, 0, 1).astype(Q.dtype))
    return toward(base, fit[:, 0], filt.blend_of(Q.dtype), filt.space)


def body_twist(
    pose_at: Callable[[Array], Array], tq: Float[Array, " M"]
) -> tuple[Float[Array, "M 8"], Float[Array, "M 6"]]:
    """The poses ``pose_at(tq)`` ``(M, 8)`` and the body twist ``(M, 6)`` there: angular
    velocity (radians per second) and linear velocity (length units per second), both in
    the body frame, from the derivative of ``pose_at`` along time."""
    S, dS = jax.jvp(pose_at, (tq,), (jnp.ones_like(tq),))
    V = 2 * dualquat.mul(dualquat.conj(S), dS)
    return S, jnp.concatenate([V[..., 1:4], V[..., 5:8]], axis=-1)
