"""Learnable filter parameters: :class:`SmootherParams`, a pytree usable directly with optax.

Leaves (learned):
- ``L`` ``(6, 6)``: the metric factor, ``D = tril(L) tril(L)^T`` (positive semi-definite by
  construction). With ``relative=True`` (the default) ``D`` acts on the tangent coordinates
  divided by the window's RMS radius per block, so ``L = I`` is exactly the unit-free
  default prior of :func:`dqjax.smooth`; with ``relative=False`` it is the absolute ``D`` of
  eq. (51).
- ``h``: the continuous half-width. Neighbour ``k`` gets the soft mask
  ``sigmoid((h + 1/2 - |k|) / tau)`` over the static maximum window ``2 max_half + 1``; at
  integer ``h`` and ``tau -> 0`` this is the hard window of ``2 h + 1`` poses
  (:attr:`SmootherParams.window` rounds it).
- ``log_scale``: log of the metres-per-radian scale of the dual coordinates.
- ``log_noise`` ``(4,)``: log of the Kalman ``(q_rot, r_rot, q_trans, r_trans)``.
- ``placement``: where the centre goes on the fitted line (``0``: the paper's projection,
  ``1``: placed by a weighted fit against time; see ``placement`` of :func:`dqjax.smooth`).
  Used by pca/wpca/irls.
- ``log_robust``: log of the loess robust cut-off (bisquare: 6 median residuals). For loess
  the kernel bandwidth is ``h + 1`` samples (times the median time step with timestamps), so
  ``h`` learns the bandwidth.

Static (aux data): ``max_half``, ``tau``, ``relative``.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from . import kalman, windows

__all__ = ["SmootherParams"]


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SmootherParams:
    """Learnable smoother parameters (see the module doc). Build with :meth:`create`."""

    L: Float[Array, "6 6"]
    h: Float[Array, ""]
    log_scale: Float[Array, ""]
    log_noise: Float[Array, "4"]
    log_robust: Float[Array, ""]
    placement: Float[Array, ""]
    max_half: int = dataclasses.field(default=15, metadata=dict(static=True))
    tau: float = dataclasses.field(default=0.25, metadata=dict(static=True))
    relative: bool = dataclasses.field(default=True, metadata=dict(static=True))

    @classmethod
    def create(
        cls,
        window: int = 19,
        *,
        max_window: int | None = None,
        metric: Any = None,
        scale: float = 1.0,
        noise: kalman.KalmanNoise = kalman.DEFAULT_NOISE,
        tau: float = 0.25,
        robust_c: float = 6.0,
        placement: float = 0.0,
        dtype: Any = None,
    ) -> SmootherParams:
        """Parameters equivalent to ``smooth(window=..., metric=..., scale=...)``.

        ``metric=None`` gives ``L = I`` with the relative (default) metric; an explicit 6x6
        PSD ``metric`` gives its (jittered) Cholesky factor with ``relative=False``.
        ``max_window`` (odd, default ``2 * window - 1``) bounds the learnable window.
        """
        dtype = dtype or jnp.result_type(float)
        if window < 3 or window % 2 == 0:
            raise ValueError(f"SmootherParams: window must be odd and >= 3, got {window}")
        max_window = max_window or 2 * window - 1
        if max_window % 2 == 0 or max_window < window:
            raise ValueError(
                f"SmootherParams: max_window must be odd and >= window, got {max_window}"
            )
        if metric is None:
            L, relative = jnp.eye(6, dtype=dtype), True
        else:
            D = np.asarray(metric, np.float64)
            L = jnp.asarray(np.linalg.cholesky(D + 1e-12 * np.eye(6)), dtype)
            relative = False
        return cls(
            L=L,
            h=jnp.asarray((window - 1) / 2, dtype),
            log_scale=jnp.log(jnp.asarray(scale, dtype)),
            log_noise=jnp.log(jnp.asarray(np.asarray(noise, np.float64), dtype)),
            log_robust=jnp.log(jnp.asarray(robust_c, dtype)),
            placement=jnp.asarray(placement, dtype),
            max_half=(max_window - 1) // 2,
            tau=float(tau),
            relative=relative,
        )

    @property
    def metric(self) -> Array:
        """``D = tril(L) tril(L)^T``."""
        Lt = jnp.tril(self.L)
        return Lt @ Lt.T

    @property
    def scale(self) -> Array:
        return jnp.exp(self.log_scale)

    @property
    def robust_c(self) -> Array:
        """The loess robust cut-off, in median residuals."""
        return jnp.exp(self.log_robust)

    @property
    def noise(self) -> kalman.KalmanNoise:
        return kalman.KalmanNoise(*jnp.exp(self.log_noise))

    @property
    def window(self) -> int:
        """The learned window as an odd integer: ``2 round(h) + 1``, within ``[3, max]``."""
        h = int(np.clip(np.round(float(self.h)), 1, self.max_half))
        return 2 * h + 1

    def soft_mask(self, offs: np.ndarray) -> Array:
        """Weights ``sigmoid((h + 1/2 - |k|) / tau)`` of the neighbour offsets ``offs``."""
        k = jnp.abs(jnp.asarray(offs, self.h.dtype))
        return jax.nn.sigmoid((self.h + 0.5 - k) / self.tau)

    def settings(self, causal: bool, dtype: Any):
        """The :class:`dqjax.smooth.Settings` these parameters stand for."""
        from .smooth import Settings

        offs = windows.offsets(self.max_half, causal)
        return Settings(
            offs=offs,
            soft=self.soft_mask(offs).astype(dtype),
            metric=self.metric.astype(dtype),
            scale=self.scale.astype(dtype),
            noise=kalman.KalmanNoise(*(x.astype(dtype) for x in self.noise)),
            relative=self.relative,
        )
