"""The window of a windowed filter, as an object that owns it and checks itself (in the way
diffrax's step-size controllers own the step):

- :class:`Fixed` ``(19)``: a fixed number of poses (or a pair, ``(rotation, translation)``,
  for :class:`~dqjax.filters.Loess`); the kernel half-width is ``size // 2 + 1`` samples;
- :class:`Soft` ``(19, max_window=31)``: a learnable half-width ``h`` (a leaf); neighbour
  ``k`` gets ``sigmoid((h + 1/2 - |k|) / tau)`` over ``max_window`` gathered poses, the hard
  window of ``2 h + 1`` poses at integer ``h`` as ``tau -> 0``; the kernel half-width is
  ``h + 1`` samples;
- :class:`Seconds` ``(0.5)``: the kernel half-width in seconds (samples without timestamps),
  a leaf (one, or a ``(rotation, translation)`` pair for Loess); the kernel alone windows, and
  the window gathers the most poses within the half-width (from the data's timestamps, or
  ``max_window`` poses where given: required when the timestamps are traced).

A window in samples is over time where there are timestamps: a sample is the median step
of each trajectory (:func:`unit_step`). Every caller asks the window for what it needs:
:meth:`Window.gather` (the poses gathered about each centre), :meth:`Window.weights` (per
offset) and :meth:`Window.halfwidth` (the kernel's reach); :meth:`Seconds.reaching` is the
one place that turns a reach in seconds into a gathered window.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..checks import check_window, on_host, require_known
from ..engine import ragged, windows
from . import fields
from .base import Record, check_positive, leaf

__all__ = [
    "Window",
    "Fixed",
    "Soft",
    "Seconds",
    "window_of",
    "median_step",
    "unit_step",
    "frames",
]


def median_step(t: Array) -> Array:
    """The median of the positive time steps of timestamps ``(..., N)`` (repeated timestamps
    are simultaneous samples and do not count); NaN where there are none. NumPy in, NumPy
    out."""
    if isinstance(t, np.ndarray):
        d = np.diff(t, axis=-1)
        d = d[d > 0]
        return np.median(d).astype(t.dtype) if d.size else np.asarray(np.nan, t.dtype)
    d = jnp.diff(t, axis=-1)
    return jnp.nanmedian(jnp.where(d > 0, d, jnp.nan))


def unit_step(t: Array | None) -> Any:
    """The time unit of a window in samples: ``1`` without timestamps, the median step
    (:func:`median_step`) of one trajectory's timestamps ``(N,)``, and each trajectory's own
    ``(..., 1)`` of a batch's ``(..., N)`` (a fleet's clocks need not agree)."""
    if t is None:
        return 1.0
    if np.ndim(t) <= 1:
        return median_step(t)
    return ragged.row_steps(t)


def _kernel_unit(t: Array | None, dtype: Any) -> Array:
    """:func:`unit_step` for a kernel's half-width: where the timestamps have no positive
    step (every sample so far simultaneous: the start of a stream with a repeated time),
    one second, since every neighbour is then at the centre's time and any width weighs
    them alike (the median step's NaN would make every weight NaN)."""
    u = unit_step(t)
    if on_host(u) is not None:  # NumPy: no eager program
        u = np.asarray(u, np.float64)
        return np.where(np.isfinite(u) & (u > 0), u, 1.0).astype(dtype)
    u = jnp.asarray(u, dtype)
    return jnp.where(jnp.isfinite(u) & (u > 0), u, jnp.ones((), dtype))


def frames(span: float | int, rate: float | None, what: str) -> int:
    """A span in samples: an int as it is, seconds at the sampling ``rate`` (Hz) rounded up
    and one more (an error naming ``what`` without a rate)."""
    if isinstance(span, (int, np.integer)):
        return int(span)
    if rate is None:
        raise ValueError(
            f"Stream: {what} is in seconds, so the buffer's size needs rate= (the highest "
            "sampling rate the stream will see, Hz)"
        )
    return math.ceil(float(span) * rate - 1e-9) + 1


class Window(Record):
    """Base of the windows (module doc)."""

    soft = False
    """Whether neighbours are weighed by a learnable soft window."""

    @property
    def paired(self) -> bool:
        """Whether the window is a ``(rotation, translation)`` pair (Loess's blocks)."""
        return False

    @property
    def size(self) -> int:
        """The window in poses."""
        raise ValueError(f"{type(self).__name__}: the window follows the bandwidth and the data")

    def gather(self, n: int, t: Array | None, owner: str) -> int:
        """The odd number of poses gathered about each centre of ``n`` poses (timestamps
        ``t``); an error where the window is longer than the sequence."""
        raise NotImplementedError

    def fits(self, n: int, owner: str) -> None:
        """Raise where the window is longer than a trajectory of ``n`` poses (the shortest
        of a padded batch); a window that follows the data fits any."""

    def for_stream(self, rate: float | None, owner: str) -> tuple[Window, int]:
        """The window as a fixed-lag stream gathers it (:mod:`dqjax.online`: the same
        window, or one of a fixed size that the sampling ``rate`` (Hz) gives a window in
        seconds) and the poses it gathers about a centre."""
        return self, self.size

    def weights(self, offs: tuple[int, ...], dtype: Any) -> Array:
        """Weights ``(W,)`` per offset of the gathered window (ones but for :class:`Soft`;
        NumPy: a constant, no program of its own to compile)."""
        return np.ones(len(offs), dtype)

    def halfwidth(self, t: Array | None, dtype: Any) -> Array:
        """The kernel half-width ``()`` or per block ``(2,)``: seconds with timestamps ``t``,
        samples without; a window in samples of a batch's timestamps ``(..., N)``, one per
        trajectory, ``(..., 1)`` or ``(..., 2)`` (:func:`unit_step`)."""
        raise NotImplementedError

    def project(self) -> Window:
        """The window with its leaves moved back into their domain (after a gradient step)."""
        return self

    def learnable(
        self, max_window: int | None = None, tau: float = 0.25, dtype: Any = None
    ) -> Window:
        """The window whose reach can be learned (:class:`Soft` from a fixed one)."""
        return self


class Fixed(Window):
    """A fixed window of ``size`` poses (odd, at least 3), or a ``(rotation, translation)``
    pair of them (:class:`~dqjax.filters.Loess` only)."""

    _static = ("sizes",)
    _fields = {"sizes": fields.tuple_of(fields.odd(3), 1, 2)}

    def __init__(self, size: int | tuple[int, int] = 19) -> None:
        sizes = tuple(size) if isinstance(size, (tuple, list)) else (size,)
        if len(sizes) not in (1, 2):
            raise ValueError(f"Fixed: size must be one window or a pair, got {size!r}")
        for s in sizes:
            check_window(s, None, "Fixed", "window")
        self._set(sizes=tuple(int(s) for s in sizes))

    @property
    def paired(self) -> bool:
        return len(self.sizes) == 2

    @property
    def size(self) -> int:
        return max(self.sizes)

    def gather(self, n: int, t: Array | None, owner: str) -> int:
        if self.size > n:
            raise ValueError(
                f"{owner}: the window {self.size} is longer than the sequence (N = {n} poses)"
            )
        return self.size

    def fits(self, n: int, owner: str) -> None:
        self.gather(n, None, owner)

    def halfwidth(self, t: Array | None, dtype: Any) -> Array:
        unit = _kernel_unit(t, dtype)
        xp = np if isinstance(unit, np.ndarray) else jnp
        hw = xp.asarray([s // 2 + 1 for s in self.sizes], dtype) * unit
        return hw[0] if len(self.sizes) == 1 and hw.ndim == 1 else hw

    def learnable(
        self, max_window: int | None = None, tau: float = 0.25, dtype: Any = None
    ) -> Window:
        if len(self.sizes) != 1:
            raise ValueError(
                "Fixed: a learnable window is one for both blocks; learn a bandwidth per block "
                "instead (window=Seconds((rotation, translation), max_window=...))"
            )
        return Soft(self.size, max_window or 2 * self.size - 1, tau, dtype)


class Soft(Window):
    """A learnable window: the half-width ``h`` (a leaf) starts at ``(size - 1) / 2``, over
    ``max_window`` gathered poses (default ``2 size - 1``) with softness ``tau`` poses."""

    _static = ("max_window", "tau")
    _leaves = ("h",)
    _fields = {
        "max_window": fields.odd(3),
        "tau": fields.number(0, open_lo=True),
        "h": fields.leaf(((),), 0, open_lo=True),
    }
    soft = True

    def __init__(
        self, size: int = 19, max_window: int | None = None, tau: float = 0.25, dtype: Any = None
    ) -> None:
        check_window(size, None, "Soft", "window")
        max_window = 2 * size - 1 if max_window is None else max_window
        check_window(max_window, None, "Soft", "max_window")
        if max_window < size:
            raise ValueError(f"Soft: max_window {max_window} is below the window {size}")
        if not (isinstance(tau, (int, float)) and np.isfinite(tau) and tau > 0):
            raise ValueError(f"Soft: tau must be a positive number, got {tau!r}")
        dtype = dtype or jnp.result_type(float)
        self._set(max_window=int(max_window), tau=float(tau), h=np.asarray((size - 1) / 2, dtype))

    @property
    def size(self) -> int:
        """The learned ``2 round(h) + 1`` poses within ``[3, max_window]``."""
        h = int(np.clip(np.round(float(self.h)), 1, (self.max_window - 1) // 2))
        return 2 * h + 1

    def gather(self, n: int, t: Array | None, owner: str) -> int:
        if self.max_window > n:
            raise ValueError(
                f"{owner}: the maximum window {self.max_window} is longer than the sequence "
                f"(N = {n} poses)"
            )
        return self.max_window

    def fits(self, n: int, owner: str) -> None:
        self.gather(n, None, owner)

    def for_stream(self, rate: float | None, owner: str) -> tuple[Window, int]:
        return self, self.max_window

    def weights(self, offs: tuple[int, ...], dtype: Any) -> Array:
        host = on_host(self.h)
        if host is not None:  # a constant: NumPy, no eager program
            k = np.abs(np.asarray(offs, np.float64))
            z = (host[0].astype(np.float64) + 0.5 - k) / self.tau
            return (0.5 + 0.5 * np.tanh(0.5 * z)).astype(dtype)  # the sigmoid, no overflow
        k = jnp.abs(jnp.asarray(offs, dtype))
        return jax.nn.sigmoid((self.h + 0.5 - k) / self.tau)

    def halfwidth(self, t: Array | None, dtype: Any) -> Array:
        unit = _kernel_unit(t, dtype)
        host = on_host(self.h, unit)
        if host is not None:
            return np.asarray((host[0] + 1) * host[1], dtype)
        return jnp.asarray((self.h + 1) * unit, dtype)

    def project(self) -> Window:
        return self.replace(h=jnp.clip(self.h, 1, (self.max_window - 1) / 2))


class Seconds(Window):
    """The kernel half-width ``bandwidth`` in seconds (samples without timestamps; a leaf,
    one or a ``(rotation, translation)`` pair); the window gathers every pose within it, or
    ``max_window`` poses where given (required when the timestamps are traced). A
    ``max_window`` longer than a sequence gathers the whole sequence."""

    _static = ("max_window",)
    _leaves = ("bandwidth",)
    _fields = {
        "max_window": fields.optional(fields.odd(3)),
        "bandwidth": fields.leaf(((), (2,)), 0, open_lo=True),
    }

    def __init__(self, bandwidth: Any, max_window: int | None = None, dtype: Any = None) -> None:
        if np.shape(bandwidth) not in ((), (2,)):
            raise ValueError(
                "Seconds: bandwidth must be a number or a (rotation, translation) pair, "
                f"got shape {np.shape(bandwidth)}"
            )
        if max_window is not None:
            check_window(max_window, None, "Seconds", "max_window")
        dtype = dtype or jnp.result_type(float)
        bw = leaf(bandwidth, dtype, "bandwidth", "Seconds", np.shape(bandwidth))
        check_positive(bw, "bandwidth", "Seconds", " (seconds)")
        self._set(max_window=None if max_window is None else int(max_window), bandwidth=bw)

    @classmethod
    def reaching(
        cls,
        bandwidth: Any,
        step: float,
        reach: float = 1.0,
        halves: tuple[int, int] = (1, 1 << 30),
        *,
        margin: int = 0,
        widest: float | None = None,
        dtype: Any = None,
    ) -> Seconds:
        """The window of half-width ``bandwidth`` seconds that gathers ``reach`` times
        ``widest`` (default: the widest bandwidth) at a time step of ``step`` seconds, and
        ``margin`` poses more, each side; ``halves`` bounds the gathered half-width (poses).
        So that tuning can widen a bandwidth, or one compiled kernel serves several."""
        widest = float(np.max(np.asarray(bandwidth))) if widest is None else widest
        half = int(np.clip(math.ceil(reach * widest / step + margin), *halves))
        return cls(bandwidth, 2 * half + 1, dtype)

    @property
    def paired(self) -> bool:
        return np.shape(self.bandwidth) == (2,)

    def gather(self, n: int, t: Array | None, owner: str) -> int:
        if self.max_window is not None:  # up to n - 1 neighbours each side (window_for_bandwidth)
            return min(self.max_window, 2 * n - 1)
        require_known(self.bandwidth, t, message=(
            f"{owner}: inside a trace a bandwidth needs max_window= (the gathered window "
            "cannot follow traced values)"))  # fmt: skip
        return windows.window_for_bandwidth(np.max(self.bandwidth), t, n)

    def for_stream(self, rate: float | None, owner: str) -> tuple[Window, int]:
        if self.max_window is not None:
            return self, self.max_window
        half = frames(float(np.max(np.asarray(self.bandwidth))), rate, f"{owner}'s bandwidth")
        return self.replace(max_window=2 * half + 1), 2 * half + 1

    def halfwidth(self, t: Array | None, dtype: Any) -> Array:
        host = on_host(self.bandwidth)
        return jnp.asarray(self.bandwidth, dtype) if host is None else host[0].astype(dtype)

    def project(self) -> Window:
        return self.replace(bandwidth=jnp.maximum(self.bandwidth, 1e-6))


def window_of(
    window: Any,
    max_window: int | None,
    tau: float | None,
    bandwidth: Any,
    dtype: Any,
    owner: str,
) -> Window:
    """The window a filter's arguments describe: a :class:`Window` as it is, else the short
    forms ``window=19`` (:class:`Fixed`), with ``max_window=`` (:class:`Soft`), or
    ``bandwidth=`` (:class:`Seconds`, gathering ``max_window`` poses where given)."""
    if isinstance(window, Window):
        given = [n for n, v in (("max_window", max_window), ("tau", tau), ("bandwidth", bandwidth))
                 if v is not None]  # fmt: skip
        if given:
            raise ValueError(
                f"{owner}: {', '.join(given)} belong to the window; give them to the window "
                f"object ({type(window).__name__}), not beside it"
            )
        return window
    try:
        if bandwidth is not None:
            return Seconds(bandwidth, max_window, dtype)
        if max_window is not None:
            return Fixed(window).learnable(max_window, 0.25 if tau is None else tau, dtype)
        return Fixed(window)
    except ValueError as e:
        msg = str(e).split(": ", 1)[-1] if str(e).split(": ", 1)[0] in _NAMES else str(e)
        raise ValueError(f"{owner}: {msg}") from None


_NAMES = ("Fixed", "Soft", "Seconds")
