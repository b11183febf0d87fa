"""What every windowed filter shares: the window (an object of
:mod:`dqjax.filters.windowing`: fixed, soft and learnable, or a half-width in seconds), the
space, causality, the blend, and the call into the window engine.
"""

from __future__ import annotations

from typing import Any, TypedDict

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..checks import held, known, on_host, where_known
from ..engine import blocks, sharded, windows
from ..engine.call import Call
from ..engine.lift import Opts, Win
from . import fields
from .base import Filter, check_choice, check_positive, leaf, log
from .windowing import Window, window_of

__all__ = [
    "Windowed",
    "WindowOptions",
    "SPACES",
    "DEFAULT_WINDOW",
    "metric_factor",
    "metric_of",
    "pair",
]

SPACES = ("dual", "split")
"""The spaces a windowed filter fits in: the dual quaternion tangent space, or rotation
and translation apart."""
DEFAULT_WINDOW = 19
"""The window (poses) of a windowed filter built without one (the paper's)."""


class WindowOptions(TypedDict, total=False):
    """The keyword options every windowed filter takes (defaults in brackets).

    - ``max_window`` (``None``): short for ``window=Soft(window, max_window, tau)``, a
      learnable window (:class:`~dqjax.filters.windowing.Soft`); with ``bandwidth``, the
      poses gathered;
    - ``tau`` (``0.25``): softness of a learnable window, in poses;
    - ``bandwidth`` (``None``): short for ``window=Seconds(bandwidth, max_window)``, the
      kernel half-width in seconds (samples without timestamps); with timestamps,
      neighbours farther than the half-width get no weight;
    - ``causal`` (``False``): keep only the centre and the past half of each window;
    - ``space`` (``"dual"``): jointly on DH1, or ``"split"``: rotation and translation apart;
    - ``scale`` (``1.0``): length units per radian of the dual coordinates (the paper's 1);
    - ``blend`` (``1.0``): how far each pose moves to its fit, a number or a pair
      ``(rotation, translation)``: ``0`` leaves that block as it is, ``1`` is the fit (the
      move is ``x_i exp(blend p)``, along the geodesic from the input to the fit); a leaf;
    - ``dtype`` (JAX's default float): of the leaves; cast to the data's at use.
    """

    max_window: int | None
    tau: float | None
    bandwidth: Any
    causal: bool
    space: str
    scale: Any
    blend: Any
    dtype: Any


def pair(value: Any, dtype: Any, name: str, owner: str) -> Array:
    """A number or a ``(rotation, translation)`` pair as a ``(2,)`` leaf."""
    shape = np.shape(value)
    if shape not in ((), (2,)):
        raise ValueError(
            f"{owner}: {name} must be a number or a (rotation, translation) pair, got shape {shape}"
        )
    x = held(value)
    xp = np if isinstance(x, np.ndarray) else jnp
    return leaf(xp.broadcast_to(x, (2,)), dtype, name, owner, (2,))


def metric_factor(metric: Any, dtype: Any, owner: str) -> Array:
    """The leaf ``L`` (lower triangular, ``D = L L^T``) of a user's 6x6 PSD metric ``D``,
    checked (shape; where concrete: finite, symmetric, positive semi-definite)."""
    D = jnp.asarray(metric, dtype)
    if D.shape != (6, 6):
        raise ValueError(f"{owner}: metric must have shape (6, 6), got {D.shape}")
    if not known(D):
        jitter = jnp.finfo(dtype).eps * (jnp.trace(D) + 1)
        return jnp.linalg.cholesky(D + jitter * jnp.eye(6, dtype=dtype))
    Dn = np.asarray(metric, np.float64)
    size = max(1.0, np.abs(Dn).max()) if np.all(np.isfinite(Dn)) else 1.0
    if not np.all(np.isfinite(Dn)):
        raise ValueError(f"{owner}: metric contains NaN or Inf")
    if np.abs(Dn - Dn.T).max() > 1e-6 * size:
        raise ValueError(f"{owner}: metric must be symmetric")
    Ds = (Dn + Dn.T) / 2
    if np.linalg.eigvalsh(Ds).min() < -1e-6 * size:
        raise ValueError(f"{owner}: metric must be positive semi-definite")
    return np.linalg.cholesky(Ds + 1e-12 * size * np.eye(6)).astype(dtype)


def metric_of(L: Array | None) -> Array | None:
    """``D = tril(L) tril(L)^T`` (``None`` for no metric)."""
    if L is None:
        return None
    Lt = jnp.tril(L)
    return Lt @ Lt.T


class Windowed(Filter):
    """Base of the windowed filters (module doc). Settings: ``causal``, ``space``; leaves:
    ``window`` (a :class:`~dqjax.filters.windowing.Window`, with its own leaves),
    ``log_scale`` (length units per radian between the two halves of the dual coordinates:
    the fits run on ``(a, b / scale)``; unused in ``space="split"``) and ``blend``."""

    _static = ("causal", "space")
    _leaves = ("window", "log_scale", "blend")
    _fields = {
        "causal": fields.flag,
        "space": fields.choice(*SPACES),
        "log_scale": fields.log_leaf(((),)),
        "blend": fields.leaf(((2,),), 0, 1),
    }

    def _init_window(self, window: int | tuple[int, int] | Window, **options: Any) -> Any:
        unknown = sorted(set(options) - set(WindowOptions.__annotations__))
        if unknown:
            raise TypeError(
                f"{type(self).__name__}: unknown options {unknown}; the window options are "
                f"{sorted(WindowOptions.__annotations__)}"
            )
        return self._store_window(window, **options)

    def _store_window(
        self,
        window: int | tuple[int, int] | Window,
        max_window: int | None = None,
        tau: float | None = None,
        bandwidth: Any = None,
        causal: bool = False,
        space: str = "dual",
        scale: Any = 1.0,
        blend: Any = 1.0,
        dtype: Any = None,
    ) -> Any:
        """Validate and store the window's settings and leaves; returns the leaves' dtype."""
        dtype = dtype or jnp.result_type(float)
        owner = type(self).__name__
        sc = leaf(scale, dtype, "scale", owner)
        check_positive(sc, "scale", owner, " (length units per radian)")
        check_choice(space, SPACES, "space", owner)
        check_choice(causal, (False, True), "causal", owner)
        self._set(
            window=window_of(window, max_window, tau, bandwidth, dtype, owner),
            causal=bool(causal),
            space=space,
            log_scale=log(sc),
            blend=pair(blend, dtype, "blend", owner),
        )
        within = lambda b: (b >= 0) & (b <= 1)
        where_known(self.blend, within, f"{owner}: blend must be within [0, 1], got {blend!r}")
        return dtype

    # Accessors.
    @property
    def scale(self) -> Array:
        return jnp.exp(self.log_scale)

    def learnable(self, max_window: int | None = None, tau: float = 0.25) -> Windowed:
        """The same filter with a learnable soft window over ``max_window`` gathered poses
        (default ``2 window - 1``), starting at the current window."""
        win = self.window.learnable(max_window, tau, self.log_scale.dtype)
        return self.replace(window=win)

    def _gather(self, n: int, t: Array | None, lead: int | None = None) -> tuple[int, ...]:
        """The gathered window's offsets for ``n`` poses (timestamps ``t``), at most ``lead``
        after the centre where given."""
        win = self.window.gather(n, t, type(self).__name__)
        offs = windows.offsets((win - 1) // 2, self.causal)
        return offs if lead is None else tuple(k for k in offs if k <= lead)

    def for_stream(self, rate: float | None) -> tuple[Windowed, int]:
        win, size = self.window.for_stream(rate, type(self).__name__)
        return self.replace(window=win), (size - 1) // 2

    def dual_scale(self, dtype: Any) -> Array:
        return self.scale.astype(dtype)

    def blend_of(self, dtype: Any) -> Array:
        """The blend ``(rotation, translation)``."""
        return jnp.asarray(self.blend, dtype)

    def project(self) -> Windowed:
        """The filter with its leaves moved back into their domain (a gradient step may
        leave it): blend within ``[0, 1]``, the window's own (:meth:`Window.project
        <dqjax.filters.windowing.Window.project>`)."""
        return self.replace(blend=jnp.clip(self.blend, 0, 1), window=self.window.project())

    def kernel_halfwidth(self, t: Array | None, dtype: Any) -> Array:
        """The kernel half-width (:meth:`Window.halfwidth
        <dqjax.filters.windowing.Window.halfwidth>`)."""
        return self.window.halfwidth(t, dtype)

    def kernel(self, tau: Array, m: Array, bw: Array | None, opts: Opts) -> tuple[Array, Array]:
        """Time offsets over the half-width, and the mask with the time kernel: for the
        line fits no weight across a gap wider than the half-width (with timestamps)."""
        if bw is None:
            return tau, m
        tau = tau / bw
        if opts.timed:
            return tau, m * (jnp.abs(tau) < 1).astype(m.dtype)
        return tau, m

    def _uses_time_kernel(self, timed: bool) -> bool:
        return timed

    def fit_blocks(
        self, Xr: Array, Xt: Array, tau: Array, m: Array, *, bw: Array | None, opts: Opts
    ) -> tuple[Array, Array]:
        """Fit the window's rotation and translation blocks ``(W, 3, n)``; returns the fitted
        points ``(3, n)`` of each. The dual space fits one 6-D problem on ``(a, b / scale)``;
        the split space two 3-D problems side by side."""
        tau, m = self.kernel(tau, m, bw, opts)
        if self.space == "dual":
            w0 = self.prior(jnp.concatenate([Xr, Xt], axis=1), m, slice(0, 6), opts)
            inv = (1 / self.dual_scale(Xr.dtype)).astype(Xr.dtype)
            p = self.fit(jnp.concatenate([Xr, Xt * inv], axis=1), w0, m, tau, opts)
            return p[:3], p[3:] / inv
        wa = self.prior(Xr, m, slice(0, 3), opts)
        wt = self.prior(Xt, m, slice(3, 6), opts)
        n = Xr.shape[-1]
        both = lambda a, b: jnp.concatenate([a, b], axis=-1)
        p = self.fit(both(Xr, Xt), both(wa, wt), both(m, m), both(tau, tau), opts)
        return p[:, :n], p[:, n:]

    def _shortcuts(self) -> dict[str, bool]:
        """Static shortcuts that the leaves they read allow where those hold values
        (:func:`~dqjax.checks.on_host`; none where they are traced; see
        :class:`~dqjax.engine.lift.Opts`)."""
        return {}

    def _opts(self, offs: Any, timed: bool) -> Opts:
        """The fit's static options: the window's offsets, whether its kernel is in time,
        and the shortcuts of :meth:`_shortcuts`."""
        return Opts(offs, timed=timed, **self._shortcuts())

    # Operations.
    def apply(self, Q: Array, t: Array | None, call: Call) -> Array:
        return self.run(Q, t, call)

    def run(self, Q: Array, t: Array | None, call: Call, centre: float = 1.0) -> Array:
        """:meth:`apply` with the centre's weight in its own window (``0``: each pose
        predicted from its neighbours alone, the leave-one-out fit); the weight is an
        argument of the compiled kernel, so both share one compilation."""
        n = Q.shape[-2]
        offs = self._gather(n, t, call.lead)
        lengths = call.lengths
        shortest = None if lengths is None or call.centres is not None else on_host(lengths)
        if shortest is not None:  # the lengths' values (a stream fits its first poses on fewer)
            self.window.fits(int(np.min(shortest[0])), type(self).__name__)
        weights = self.window.weights(offs, Q.dtype)
        if centre != 1.0:
            factors = np.asarray([centre if k == 0 else 1.0 for k in offs], Q.dtype)
            weights = held(weights) * factors
        bw = self.kernel_halfwidth(t, Q.dtype) if self._uses_time_kernel(t is not None) else None
        opts = self._opts(offs, timed=t is not None)
        concrete = call.concrete  # poses, times and the filter's leaves (dqjax.smooth)
        win = Win(self, weights, bw, opts)
        if call.centres is not None:  # a stream's newest poses alone
            a0, L = call.centres
            return blocks.some(Q, t, win, lengths=lengths, a0=a0, L=L)
        placed = sharded.placement(Q, call.sharding)
        if placed is not None:  # on the devices that hold Q (inside a trace too)
            return sharded.run(Q, t, win, placed=placed, traced=not concrete, lengths=lengths)
        return blocks.run(Q, t, win, concrete=concrete, progress=call.progress, lengths=lengths)
