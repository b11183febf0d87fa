"""The paper's filters (Sec. 4): a weighted principal line through each window's tangent
coordinates, the window's centre placed on it and mapped back.

- :class:`PCA`: plain PCA of the window;
- :class:`WPCA`: the Gaussian prior weights of eq. (51), ``w0_k = exp(-1/2 X_k^T D X_k)``;
- :class:`IRLS`: Algorithm 1 / eq. (52) as docs/paper.md reads it, reweighting by the distance to
  the current line.

Leaves beyond the window's (:mod:`dqjax.filters.windowed`): ``placement``
(where the centre goes on its line: ``0`` is the paper's projection, ``1`` the intercept of a
weighted straight-line fit of the along-line coordinates against time, see
:meth:`dqjax.fits.lines.LineFit.place`; geodesics stay fixed points for every value), and for
WPCA/IRLS the metric factor ``L`` (``D = tril(L) tril(L)^T``, PSD by construction).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from jaxtyping import Array

from ..checks import on_host
from ..engine.lift import Opts
from ..fits import lines, prior
from . import fields
from .base import leaf
from .windowed import DEFAULT_WINDOW, Windowed, WindowOptions, metric_factor, metric_of

if TYPE_CHECKING:
    from typing_extensions import Unpack

__all__ = ["PCA", "WPCA", "IRLS"]


class PCA(Windowed):
    """Manifold PCA local regression (the paper's PCA filter).

    Args:
      window: odd number of poses in a full window (>= 3); windows are truncated at the ends
        of a sequence (only existing neighbours count).
      placement: where the centre goes on the fitted line (0: the paper).
      **options: :class:`~dqjax.filters.windowed.WindowOptions` (``max_window``, ``tau``,
        ``bandwidth``, ``causal``, ``space``, ``scale``, ``dtype``).
    """

    _static = Windowed._static
    _leaves = Windowed._leaves + ("placement",)
    _fields = {**Windowed._fields, "window": fields.one_window, "placement": fields.leaf(((),))}

    def __init__(
        self,
        window: int = DEFAULT_WINDOW,
        *,
        placement: Any = 0.0,
        **options: Unpack[WindowOptions],
    ) -> None:
        dtype = self._init_window(window, **options)
        if self.window.paired:
            raise ValueError(
                f"{type(self).__name__}: one window for both blocks (a window or bandwidth per "
                "block is Loess's)"
            )
        self._set(placement=leaf(placement, dtype, "placement", type(self).__name__))

    # Operations.
    def prior(self, X: Array, m: Array, block: slice, opts: Opts) -> Array:
        return m

    def _line(self, Z: Array, w0: Array, m: Array, opts: Opts) -> lines.LineFit:
        return lines.fit_line(Z, w0)

    def fit(self, Z: Array, w0: Array, m: Array, tau: Array, opts: Opts) -> Array:
        line = self._line(Z, w0, m, opts)
        if opts.placed:
            return line.place(Z, tau, self.placement.astype(Z.dtype))
        return line.project_origin()

    def _shortcuts(self) -> dict[str, bool]:
        host = on_host(self.placement)
        return {} if host is None else {"placed": float(host[0]) != 0}


class WPCA(PCA):
    """Weighted manifold PCA (the paper's wPCA): PCA with the Gaussian prior of eq. (51).

    Args (beyond :class:`PCA`'s):
      metric: the 6x6 PSD ``D`` over the tangent coordinates of :func:`dqjax.dualquat.log`
        (rotation first: half-radians, then half length units); in ``space="split"`` its
        diagonal blocks weight the rotation and the translation. ``None`` (default):
        ``D = I / rho^2`` per 3-D block, ``rho^2`` the window's mean squared tangent radius
        (unit-free); as a leaf that is ``L = I`` on relative coordinates.
    """

    _static = PCA._static + ("relative",)
    _leaves = PCA._leaves + ("L",)
    _fields = {**PCA._fields, "relative": fields.flag, "L": fields.optional(fields.leaf(((6, 6),)))}

    def __init__(
        self,
        window: int = DEFAULT_WINDOW,
        *,
        metric: Any = None,
        placement: Any = 0.0,
        **options: Unpack[WindowOptions],
    ) -> None:
        super().__init__(window, placement=placement, **options)
        dtype = self.log_scale.dtype
        if metric is None:
            self._set(L=np.eye(6, dtype=dtype), relative=True)
        else:
            self._set(L=metric_factor(metric, dtype, type(self).__name__), relative=False)

    @property
    def metric(self) -> Array:
        """``D = tril(L) tril(L)^T`` (on relative coordinates when ``relative``)."""
        return metric_of(self.L)

    def prior(self, X: Array, m: Array, block: slice, opts: Opts) -> Array:
        D = None if opts.plain_prior else self.metric.astype(X.dtype)[block, block]
        return prior.gaussian(X, m, D, self.relative)

    def _shortcuts(self) -> dict[str, bool]:
        host = on_host(self.L)
        if host is None:
            return super()._shortcuts()
        plain = self.relative and bool(np.array_equal(host[0], np.eye(6)))
        return {**super()._shortcuts(), "plain_prior": plain}


class IRLS(WPCA):
    """Iteratively reweighted wPCA (the paper's Algorithm 1, eq. (52) as docs/paper.md reads it).

    Args (beyond :class:`WPCA`'s):
      iters: reweighting steps after the first fit (``iters + 1`` fits in all).
      delta: the floor of eq. (52), ``w_k = w0_k / max(delta, r_k / mean r)``.
    """

    _static = WPCA._static + ("iters", "delta")
    _leaves = WPCA._leaves
    _fields = {
        **WPCA._fields,
        "iters": fields.count(0, fields.MAX_ITERS),
        "delta": fields.number(0, open_lo=True),
    }

    def __init__(
        self,
        window: int = DEFAULT_WINDOW,
        *,
        iters: int = 10,
        delta: float = 1e-3,
        metric: Any = None,
        placement: Any = 0.0,
        **options: Unpack[WindowOptions],
    ) -> None:
        bad = fields.count(0, fields.MAX_ITERS)(iters)
        if bad:
            raise ValueError(f"IRLS: iters {bad}, got {iters!r}")
        if not (isinstance(delta, (int, float)) and delta > 0):
            raise ValueError(f"IRLS: delta must be a positive number, got {delta!r}")
        super().__init__(window, metric=metric, placement=placement, **options)
        self._set(iters=int(iters), delta=float(delta))

    def _line(self, Z: Array, w0: Array, m: Array, opts: Opts) -> lines.LineFit:
        return lines.irls_line(Z, w0, m, self.iters, self.delta)
