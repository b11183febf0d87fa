"""Padded batches of trajectories of different lengths (``smooth(..., lengths=)``).

A batch ``Q`` ``(..., N, 8)`` with timestamps ``(..., N)`` holds trajectory ``b`` in its first
``lengths[b]`` poses; the rest is padding, of any value (NaN too). Before any filter sees it,
the padding is replaced (:func:`fill`): each padded pose by the trajectory's last valid pose,
each padded time by the last valid time plus whole median steps of the valid part. The
filters then see, past each trajectory's end, exactly what the window engine puts past the
end of a sequence (copies of the end pose), and the neighbour mask (:func:`dqjax.engine.
windows.mask` with the lengths) gives those poses no weight in a valid window, so each
trajectory comes out as if smoothed alone; a padded centre's window is the filled sequence's
(finite: a value and a gradient that are defined, though not used). :func:`restore` puts the
padding back as it came in. The padding value never enters the computation: it is only ever
selected away (``where``), never multiplied.
"""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from ..checks import known

__all__ = [
    "check_lengths", "valid", "fill", "restore", "row_lengths", "row_steps", "scan_length",
]  # fmt: skip

SIGNIFICANT_BITS = 5
""":func:`scan_length` keeps this many leading bits of a length: at most 1/16 more poses."""


def scan_length(n: int) -> int:
    """The length ``m >= n`` that a scan along a whole sequence of ``n`` poses is compiled
    for (``Kalman``): ``n`` rounded up to :data:`SIGNIFICANT_BITS` leading bits (at least
    32), so that sequences of nearby lengths share one program (16 lengths an octave) and
    the padding costs at most 1/16 more steps."""
    n = max(int(n), 32)
    unit = 1 << max(n.bit_length() - SIGNIFICANT_BITS, 0)
    return -(-n // unit) * unit


def check_lengths(lengths: ArrayLike, batch: tuple[int, ...], n: int, func: str) -> Array:
    """``lengths`` as integers of the batch's shape ``batch`` (``Q.shape[:-2]``), checked
    where concrete: whole numbers within ``[2, n]``."""
    shape = np.shape(lengths)
    if shape != batch:
        raise ValueError(
            f"{func}: lengths must have the batch shape {batch} (Q is (..., N, 8), one length "
            f"per trajectory), got shape {shape}"
        )
    if not known(lengths):
        x = jnp.asarray(lengths)
        if not jnp.issubdtype(x.dtype, jnp.integer):
            raise ValueError(f"{func}: lengths must be integers, got {x.dtype}")
        return x.astype(jnp.int32)
    x = np.asarray(lengths)
    if x.dtype.kind == "f":
        if not np.all(np.isfinite(x)) or np.any(x != np.round(x)):
            raise ValueError(f"{func}: lengths must be whole numbers of poses, got {x!r}")
    elif x.dtype.kind not in "iu":
        raise ValueError(f"{func}: lengths must be integers, got {x.dtype}")
    x = x.astype(np.int64)
    for bad, what in ((x < 2, "below 2 poses"), (x > n, f"above N = {n}")):
        if bad.any():
            i = tuple(int(k) for k in np.argwhere(bad)[0])
            raise ValueError(f"{func}: lengths{list(i)} = {int(x[i])} is {what}")
    return x.astype(np.int32)


def row_lengths(lengths: Any, rows: int) -> Any:
    """The lengths ``(rows,)`` of the flattened batch (NumPy stays NumPy)."""
    xp = np if isinstance(lengths, np.ndarray) else jnp
    return xp.reshape(xp.asarray(lengths), (rows,))


def valid(lengths: Any, n: int) -> Bool[Array, "*batch N"]:
    """Whether each entry ``(..., N)`` is a trajectory's pose (not padding)."""
    xp = np if isinstance(lengths, np.ndarray) else jnp
    return xp.arange(n) < xp.asarray(lengths)[..., None]


def row_steps(t: Any, ok: Any = None) -> Any:
    """Each trajectory's median positive time step ``(..., 1)`` of timestamps ``(..., N)``,
    over its valid part where ``ok`` ``(..., N)`` is given (1 where it has none). NumPy in,
    NumPy out, in ``t``'s dtype."""
    xp = np if isinstance(t, np.ndarray) and (ok is None or isinstance(ok, np.ndarray)) else jnp
    d = xp.diff(t, axis=-1)
    keep = d > 0 if ok is None else ok[..., 1:] & (d > 0)
    d = xp.where(keep, d, np.nan)
    d = xp.where(xp.isnan(d).all(-1, keepdims=True), 1.0, d)
    with np.errstate(all="ignore"):
        return xp.nanmedian(d, axis=-1)[..., None].astype(d.dtype if xp is jnp else t.dtype)


def fill(
    Q: Float[ArrayLike, "*batch N 8"],
    t: Float[ArrayLike, "*batch N"] | None,
    lengths: Int[ArrayLike, "*batch"],
) -> tuple[Any, Any]:
    """The padded batch with its padding replaced (module doc): poses ``(..., N, 8)`` and
    timestamps ``(..., N)`` (or ``None``). NumPy in (concrete lengths too), NumPy out; the
    timestamps are filled in NumPy wherever they and the lengths are NumPy."""
    host = isinstance(lengths, np.ndarray)
    mx = np if host else jnp  # the marks below: NumPy for concrete lengths, whatever Q is
    n = np.shape(Q)[-2]
    ok = valid(mx.asarray(lengths), n)
    last = mx.clip(mx.asarray(lengths) - 1, 0, n - 1)[..., None]
    xp = np if host and isinstance(Q, np.ndarray) else jnp
    Q = xp.asarray(Q)
    end = xp.take_along_axis(Q, last[..., None], axis=-2)  # (..., 1, 8)
    Qf = xp.where(ok[..., None], Q, end)
    if t is None:
        return Qf, None
    xp = np if host and isinstance(t, np.ndarray) else jnp
    t = xp.broadcast_to(xp.asarray(t), Q.shape[:-1])
    tl = xp.take_along_axis(t, last, axis=-1)  # (..., 1)
    beyond = xp.arange(n) - last  # whole steps past the end
    tf = xp.where(ok, t, tl + beyond * row_steps(xp.where(ok, t, tl), ok))
    return Qf, tf


def restore(out: Any, Q: Any, lengths: Any) -> Any:
    """The smoothed batch ``out`` ``(..., N, 8)`` with its padding as it came in (``Q``)."""
    xp = np if isinstance(out, np.ndarray) else jnp
    ok = valid(lengths if isinstance(lengths, np.ndarray) else jnp.asarray(lengths),
               out.shape[-2])  # fmt: skip
    return xp.where(ok[..., None], out, xp.asarray(Q).astype(out.dtype))
