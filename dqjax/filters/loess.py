"""Robust local regression against time (:class:`Loess`, the default filter).

Each window's tangent coordinates are regressed on their time offsets with a tricube kernel
(``X_k ~ b0 + b1 tau_k``, ``degree=2`` adds ``tau_k^2``), then reweighted robustly (bisquare
or Huber) with the window's median residual as the scale; the output is ``x_i exp(b0)``. See
:mod:`dqjax.fits.loess` for the kernel and the README for why it is the default.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..engine.lift import Opts
from ..fits import loess, prior
from .base import check_choice, check_positive, leaf, log
from .window import DEFAULT_WINDOW, Windowed, WindowOptions, metric_factor, metric_of

if TYPE_CHECKING:
    from typing_extensions import Unpack

__all__ = ["Loess", "ROBUST"]

ROBUST = ("bisquare", "huber")


class Loess(Windowed):
    """Robust local regression of the tangent coordinates against time.

    Args:
      window: odd number of poses in a full window (>= 3). The kernel half-width is
        ``window // 2 + 1`` samples, times the median time step with timestamps, unless the
        ``bandwidth`` option gives it; causal: the past half of the window predicts the
        centre.
      degree: the local polynomial degree, 0, 1 (default: a geodesic in time is a fixed
        point) or 2.
      robust: ``"bisquare"`` (default: removes outliers) or ``"huber"`` (down-weights them).
      robust_c: the robust cut-off in median residuals (default 6 for bisquare,
        1.345 / 0.6745 for Huber); a leaf (``log_robust``).
      iters: robust reweighting steps (default 3).
      metric: an optional Gaussian prior over the tangent coordinates, as for
        :class:`~dqjax.filters.WPCA` (default none: the time kernel alone weighs).
      **options: :class:`~dqjax.filters.window.WindowOptions` (``max_window``, ``tau``,
        ``bandwidth``, ``causal``, ``space``, ``scale``, ``dtype``).
    """

    _static = Windowed._static + ("degree", "robust", "iters", "relative")
    _leaves = Windowed._leaves + ("log_robust", "L")

    def __init__(
        self,
        window: int = DEFAULT_WINDOW,
        *,
        degree: int = 1,
        robust: str = "bisquare",
        robust_c: Any = None,
        iters: int = 3,
        metric: Any = None,
        **options: Unpack[WindowOptions],
    ) -> None:
        check_choice(degree, (0, 1, 2), "degree", "Loess")
        check_choice(robust, ROBUST, "robust", "Loess")
        if not isinstance(iters, (int, np.integer)) or isinstance(iters, bool) or iters < 0:
            raise ValueError(f"Loess: iters must be a non-negative integer, got {iters!r}")
        dtype = self._init_window(window, **options)
        if robust_c is None:
            robust_c = loess.BISQUARE_C if robust == "bisquare" else loess.HUBER_C
        c = leaf(robust_c, dtype, "robust_c", "Loess")
        check_positive(c, "robust_c", "Loess", " (median residuals)")
        self._set(
            degree=int(degree),
            robust=robust,
            iters=int(iters),
            relative=False,
            log_robust=log(c),
            L=None if metric is None else metric_factor(metric, dtype, "Loess"),
        )

    # Accessors.
    @property
    def robust_c(self) -> Array:
        """The robust cut-off, in median residuals."""
        return jnp.exp(self.log_robust)

    @property
    def metric(self) -> Array | None:
        """The prior's ``D = tril(L) tril(L)^T``, or ``None`` (no prior)."""
        return metric_of(self.L)

    # Operations.
    def _uses_time_kernel(self, timed: bool) -> bool:
        return True

    def kernel(self, tau: Array, m: Array, bw: Array | None, opts: Opts) -> tuple[Array, Array]:
        tau = tau / bw
        return tau, m * loess.tricube(tau)

    def prior(self, X: Array, m: Array, block: slice, opts: Opts) -> Array:
        if self.L is None:
            return m  # the time kernel weighs; a metric prior only when asked for
        return prior.gaussian(X, m, self.metric.astype(X.dtype)[block, block], self.relative)

    def fit(self, Z: Array, w0: Array, m: Array, tau: Array, opts: Opts) -> Array:
        c = jnp.exp(self.log_robust).astype(Z.dtype)
        return loess.fit_loess(Z, tau, w0, self.degree, self.iters, self.robust, c)
