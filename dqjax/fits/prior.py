"""The Gaussian prior weights of eq. (51), ``w0_k = m_k exp(-1/2 X_k^T D X_k)``, over point
sets stored ``(W, d, n)`` (see :mod:`dqjax.fits.lines`).

``D = None`` is the default prior: ``D = I`` on the *relative* coordinates, each 3-D block of
``X`` divided by the window's RMS tangent radius ``rho`` (a width that follows the data and
carries no units). ``relative=True`` applies a given ``D`` to those coordinates too (a
learnable factor ``L = I`` then equals the default).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from .lines import masked_mean

__all__ = ["gaussian", "relative"]


def _quadratic(Z: Array, D: Array) -> Array:
    """``Z_k^T D Z_k`` for ``Z`` ``(W, d, n)``, ``D`` ``(d, d)`` symmetric."""
    d = Z.shape[1]
    acc = None
    for i in range(d):
        for j in range(i, d):
            c = D[i, j] if i == j else D[i, j] + D[j, i]
            term = c * Z[:, i] * Z[:, j]
            acc = term if acc is None else acc + term
    return acc


def relative(Z: Float[Array, "W d n"], m: Float[Array, "W n"]) -> Float[Array, "W d n"]:
    """Each 3-D block of ``Z`` divided by the window's RMS tangent radius ``rho`` (the root
    of the mean squared radius over the neighbours that exist, weighted by ``m``)."""
    out = []
    for b in range(0, Z.shape[1], 3):
        blk = Z[:, b : b + 3]
        r2 = sum(blk[:, i] * blk[:, i] for i in range(3))  # (W, n)
        rho2 = masked_mean(r2, m)
        # windows smaller than rounding (constant poses) count as size eps: their relative
        # coordinates, and the derivatives through rho, stay bounded
        floor = jnp.finfo(Z.dtype).eps ** 2
        inv = jax.lax.rsqrt(jnp.maximum(rho2, floor))
        out.append(blk * inv[None, None])
    return jnp.concatenate(out, axis=1)


def gaussian(
    X: Float[Array, "W d n"],
    m: Float[Array, "W n"],
    D: Float[Array, "d d"] | None,
    relative_metric: bool = False,
) -> Float[Array, "W n"]:
    """``w0_k = m_k exp(-1/2 X_k^T D X_k)`` for one block ``X`` (3-D) or both (6-D) and the
    matching block of ``D``; ``D = None`` is the default prior (module doc)."""
    if D is None or relative_metric:
        X = relative(X, m)
    if D is None:
        q = sum(X[:, i] * X[:, i] for i in range(X.shape[1]))
    else:
        q = _quadratic(X, D)
    return m * jnp.exp(-0.5 * q)
