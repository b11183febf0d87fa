"""Robust local regression against time (:class:`Loess`; the default filter,
:class:`~dqjax.filters.Auto`, applies it with bandwidths chosen from the data).

Each window's tangent coordinates are regressed on their time offsets with a tricube kernel
(``X_k ~ b0 + b1 tau_k``, ``degree=2`` adds ``tau_k^2``), then reweighted robustly (bisquare
or Huber) with the window's median residual as the scale; the output is ``x_i exp(b0)``. See
:mod:`dqjax.fits.loess` for the kernel and the README for why regression against time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..checks import known
from ..engine import compiled, query, windows
from ..engine.call import Call
from ..engine.lift import Opts, Win
from ..fits import loess, prior
from . import fields
from .base import check_choice, check_positive, log
from .windowed import (
    DEFAULT_WINDOW,
    Windowed,
    WindowOptions,
    metric_factor,
    metric_of,
    pair,
)
from .windowing import Window

if TYPE_CHECKING:
    from typing_extensions import Unpack

__all__ = ["Loess", "ROBUST"]

ROBUST = ("bisquare", "huber")


def _pair_of(value: Any, name: str) -> tuple[Any, Any]:
    """A setting given once or as a ``(rotation, translation)`` pair, as a pair."""
    if isinstance(value, (tuple, list)):
        if len(value) != 2:
            raise ValueError(f"Loess: {name} must be one value or a (rotation, translation) pair")
        return value[0], value[1]
    return value, value


class Loess(Windowed):
    """Robust local regression of the tangent coordinates against time, rotation and
    translation each on its own terms (in both spaces the two 3-D blocks are fitted apart,
    each with its own kernel, degree and robust weights).

    Args:
      window: a :class:`~dqjax.filters.windowing.Window`, or its short form: an odd number
        of poses (>= 3), or a pair ``(rotation, translation)`` of them. The kernel
        half-width of a block is ``window // 2 + 1`` samples, times the median time step
        with timestamps, unless a :class:`~dqjax.filters.windowing.Seconds` window (or the
        ``bandwidth`` option) gives it in seconds, one or a pair; causal: the past half of
        the window predicts the centre.
      degree: the local polynomial degree, 0, 1 (default: a geodesic in time is a fixed
        point) or 2; one or a pair.
      robust: ``"bisquare"`` (default: removes outliers) or ``"huber"`` (down-weights them).
      robust_c: the robust cut-off in median residuals (default 6 for bisquare,
        1.345 / 0.6745 for Huber), one or a pair; a leaf (``log_robust``, ``(2,)``).
      iters: robust reweighting steps (default 3).
      metric: an optional Gaussian prior over the tangent coordinates, as for
        :class:`~dqjax.filters.WPCA` (default none: the time kernel alone weighs).
      leave_out: leave each centre out of its own fit, the leave-one-out prediction of every
        pose from its neighbours (for cross-validation, :class:`~dqjax.filters.Auto`).
      **options: :class:`~dqjax.filters.windowed.WindowOptions` (``max_window``, ``tau``,
        ``bandwidth``, ``causal``, ``space``, ``scale``, ``blend``, ``dtype``).
    """

    _static = Windowed._static + ("degree", "robust", "iters", "relative", "leave_out")
    _leaves = Windowed._leaves + ("log_robust", "L")
    _fields = {
        **Windowed._fields,
        "degree": fields.tuple_of(fields.choice(0, 1, 2), 2, 2),
        "robust": fields.choice(*ROBUST),
        "iters": fields.count(0, fields.MAX_ITERS),
        "relative": fields.choice(False),
        "leave_out": fields.flag,
        "log_robust": fields.log_leaf(((2,),)),
        "L": fields.optional(fields.leaf(((6, 6),))),
    }
    # its gradient's window sums (the transposes of broadcasts along the window) are
    # reductions, which XLA's YNN fusions run many times slower (dqjax.engine.compiled)
    compiler_options = compiled.PLAIN_REDUCTIONS

    def __init__(
        self,
        window: int | tuple[int, int] | Window = DEFAULT_WINDOW,
        *,
        degree: int | tuple[int, int] = 1,
        robust: str = "bisquare",
        robust_c: Any = None,
        iters: int = 3,
        metric: Any = None,
        leave_out: bool = False,
        **options: Unpack[WindowOptions],
    ) -> None:
        degrees = _pair_of(degree, "degree")
        for d in degrees:
            check_choice(d, (0, 1, 2), "degree", "Loess")
        check_choice(robust, ROBUST, "robust", "Loess")
        check_choice(leave_out, (False, True), "leave_out", "Loess")
        bad = fields.count(0, fields.MAX_ITERS)(iters)
        if bad:
            raise ValueError(f"Loess: iters {bad}, got {iters!r}")
        dtype = self._init_window(window, **options)
        if robust_c is None:
            robust_c = loess.BISQUARE_C if robust == "bisquare" else loess.HUBER_C
        c = pair(robust_c, dtype, "robust_c", "Loess")
        check_positive(c, "robust_c", "Loess", " (median residuals)")
        self._set(
            degree=tuple(int(d) for d in degrees),
            robust=robust,
            iters=int(iters),
            relative=False,
            leave_out=bool(leave_out),
            log_robust=log(c),
            L=None if metric is None else metric_factor(metric, dtype, "Loess"),
        )

    # Accessors.
    @property
    def robust_c(self) -> Array:
        """The robust cut-off ``(rotation, translation)``, in median residuals."""
        return jnp.exp(self.log_robust)

    @property
    def metric(self) -> Array | None:
        """The prior's ``D = tril(L) tril(L)^T``, or ``None`` (no prior)."""
        return metric_of(self.L)

    # Operations.
    def _uses_time_kernel(self, timed: bool) -> bool:
        return True

    def apply(self, Q: Array, t: Array | None, call: Call) -> Array:
        return self.run(Q, t, call, 0.0 if self.leave_out else 1.0)

    def at(self, Q: Array, t: Array, tq: Array, twist: bool = False) -> Array | tuple[Array, Array]:
        """The fitted curve at the query times: ``Q`` ``(B, N, 8)``, timestamps ``t``
        ``(B, N)`` and queries ``tq`` ``(B, M)``, both as offsets from each trajectory's first
        sample (seconds; :func:`dqjax.smooth` with ``at=`` checks and converts them). Each
        query is fitted from every sample within the kernel half-width of it, as a sample
        is; returns the poses ``(B, M, 8)``, and with ``twist`` also the body twist ``(B, M,
        6)`` (radians and length units per second, :func:`dqjax.engine.query.body_twist`)."""
        owner = "smooth(at=)"
        if self.causal or self.leave_out or self.window.soft:
            raise ValueError(
                f"{owner}: the fit at any time is for a centred Loess with a fixed window or a "
                "bandwidth (not causal, leave_out or a learnable soft window)"
            )
        n = Q.shape[-2]
        half = windows.reach(self._gather(n, t))[1] + 1  # a query lies up to a step off
        offs = windows.offsets(min(half, (n - 1) // 2))
        weights = np.ones(len(offs), Q.dtype)
        bw = self.kernel_halfwidth(t, Q.dtype)
        opts = self._opts(offs, timed=True)
        concrete = known(self, Q, t, tq)
        win = Win(self, weights, bw, opts)
        if not concrete:
            return _at(Q, t, tq, win, twist=twist)
        run = compiled.jit(_at, self.compiler_options, ("twist",))
        return run(Q, t, tq, win, twist=twist)

    def kernel_halfwidth(self, t: Array | None, dtype: Any) -> Array:
        """The kernel half-width of each block ``(2,)`` (see the class doc)."""
        bw = super().kernel_halfwidth(t, dtype)
        xp = np if isinstance(bw, np.ndarray) else jnp
        return xp.broadcast_to(bw, bw.shape[:-1] + (2,) if bw.ndim >= 2 else (2,))

    def kernel(self, tau: Array, m: Array, bw: Array | None, opts: Opts) -> tuple[Array, Array]:
        tau = tau / bw
        return tau, m * loess.tricube(tau)

    def prior(self, X: Array, m: Array, block: slice, opts: Opts) -> Array:
        if self.L is None:
            return m  # the time kernel weighs; a metric prior only when asked for
        return prior.gaussian(X, m, self.metric.astype(X.dtype)[block, block], self.relative)

    def fit_blocks(
        self, Xr: Array, Xt: Array, tau: Array, m: Array, *, bw: Array | None, opts: Opts
    ) -> tuple[Array, Array]:
        """Each block with its own kernel half-width, degree and robust cut-off; side by
        side in one fit where the degrees agree. In ``space="dual"`` the translation block
        (and its prior) is on ``b / scale``."""
        c = jnp.exp(self.log_robust).astype(Xr.dtype)
        if self.space == "dual":
            inv = (1 / self.dual_scale(Xr.dtype)).astype(Xr.dtype)
            Xt = Xt * inv
        parts = []
        for b, X in enumerate((Xr, Xt)):
            tb, mb = self.kernel(tau, m, bw[b], opts)
            parts.append((X, self.prior(X, mb, slice(3 * b, 3 * b + 3), opts), tb))
        (Xa, wa, ta), (Xb, wb, tb) = parts
        fit = lambda Z, w0, tz, b: loess.fit_loess(
            Z, tz, w0, self.degree[b], self.iters, self.robust, c[b]
        )
        if self.degree[0] == self.degree[1]:
            n = Xa.shape[-1]
            both = lambda a, b: jnp.concatenate([a, b], axis=-1)
            cc = jnp.concatenate([jnp.full((n,), c[0]), jnp.full((n,), c[1])])
            p = loess.fit_loess(
                both(Xa, Xb),
                both(ta, tb),
                both(wa, wb),
                self.degree[0],
                self.iters,
                self.robust,
                cc,
            )
            pr, pt = p[:, :n], p[:, n:]
        else:
            pr, pt = fit(Xa, wa, ta, 0), fit(Xb, wb, tb, 1)
        if self.space == "dual":
            pt = pt / inv
        return pr, pt


def _at(Q: Array, t: Array, tq: Array, win: Win, *, twist: bool) -> Array | tuple[Array, Array]:
    """:meth:`Loess.at` for each trajectory of the batch (one compiled kernel per shape and
    setting, as the eager block loop has; inside a caller's trace it is inlined)."""

    def one(q: Array, tt: Array, s: Array, h: Array) -> Any:
        f = lambda s: query.at(q, tt, s, win.replace(bw=h))
        return query.body_twist(f, s) if twist else f(s)

    bw = win.bw
    per_row = bw.ndim >= 2  # a window in samples: each trajectory's own time unit
    return jax.vmap(one, in_axes=(0, 0, 0, 0 if per_row else None))(Q, t, tq, bw)
