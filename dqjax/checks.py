"""Input checks shared by the public functions.

Shape checks (:func:`last_axis`, :func:`float_array`) are static and work inside traces.
Value checks (NaN, unit norm, windows, timestamps) need concrete values: inside
``jax.jit``/``vmap``/``grad`` values are abstract, and :func:`is_concrete` tells the two cases
apart.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

__all__ = [
    "device_array",
    "last_axis",
    "float_array",
    "is_concrete",
    "known",
    "Given",
    "where_known",
    "require_known",
    "held",
    "on_host",
    "check_finite",
    "check_unit",
    "check_window",
    "check_timestamps",
]


def last_axis(x: Any, size: int, name: str, func: str) -> None:
    """Raise ``ValueError`` unless ``x`` has a trailing axis of length ``size``."""
    shape = getattr(x, "shape", None)
    if shape is None or len(shape) == 0 or shape[-1] != size:
        raise ValueError(
            f"{func}: {name} must have shape (..., {size}), got shape {tuple(shape or ())}"
        )


def device_array(x: Any) -> Array:
    """``jnp.asarray(x)``; a NumPy array is transferred, in the dtype JAX keeps (float64 is
    rounded to float32 on the host where ``jax_enable_x64`` is off, as ``jnp.asarray``
    rounds it): ``jnp.asarray`` of a NumPy array compiles a small program for each shape and
    dtype."""
    if isinstance(x, np.ndarray) and x.dtype.kind in "biuf":
        return jax.device_put(x.astype(jax.dtypes.canonicalize_dtype(x.dtype), copy=False))
    return jnp.asarray(x)


def float_array(x: Any, size: int, name: str, func: str) -> Array:
    """``x`` as a floating JAX array (integers become the default float) with a trailing
    axis of length ``size``."""
    x = device_array(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    last_axis(x, size, name, func)
    return x


def is_concrete(x: Any) -> bool:
    """True when ``x`` holds values (not a tracer inside a transformation). A JAX array is
    not copied to the host to tell (a sharded one would be gathered)."""
    if isinstance(x, jax.Array):
        return not isinstance(x, jax.core.Tracer)
    try:
        np.asarray(x)
    except (jax.errors.TracerArrayConversionError, jax.errors.ConcretizationTypeError):
        return False
    return True


def known(*xs: Any) -> bool:
    """Whether every leaf of ``xs`` (arrays, filters, states or other pytrees; ``None`` has
    none) holds values, not tracers: the one test of concreteness that a call's path
    follows (decided once where a call enters, :func:`dqjax.smooth`, a stream's push, and
    carried down in :class:`~dqjax.engine.call.Call`)."""
    return all(is_concrete(x) for x in jax.tree_util.tree_leaves(xs))


class Given(NamedTuple):
    """Which inputs of one call hold values (:func:`known` of each: the filter's leaves, the
    poses, their timestamps, the query times, as the caller gave them), tested once where
    the call enters (:func:`dqjax.smooth`) and read by each step below it, so that every
    step follows the same path. ``None`` (an input not given) holds values. (NumPy poses
    given inside the caller's ``jit`` hold values, and become traced where they are made a
    JAX array: :func:`dqjax.engine.data.prepare` says whether that array is concrete.)"""

    filt: bool
    Q: bool
    t: bool
    at: bool

    @classmethod
    def of(cls, filt: Any = None, Q: Any = None, t: Any = None, at: Any = None) -> Given:
        return cls(known(filt), known(Q), known(t), known(at))


def where_known(
    x: Any, ok: Callable[[np.ndarray], Any], message: str | Callable[[np.ndarray], str]
) -> None:
    """Raise ``ValueError(message)`` where ``x`` is known (:func:`known`) and ``ok`` of it
    (a NumPy array) is not all true; a traced ``x`` passes (its values are not known yet).
    ``message``: the text, or a function of the NumPy array that writes it."""
    if not known(x):
        return
    v = np.asarray(x)
    if not np.all(ok(v)):
        raise ValueError(message(v) if callable(message) else message)


def require_known(*xs: Any, message: str) -> None:
    """Raise ``ValueError(message)`` unless every leaf of ``xs`` holds values (:func:`known`):
    the refusal of what cannot run on traced values (a choice made on the host from the
    data, a file written, a covariance estimated from the residuals)."""
    if not known(*xs):
        raise ValueError(message)


def held(x: Any, dtype: Any = None) -> Any:
    """``x`` as a NumPy array where it is known (a filter built inside a trace keeps
    concrete leaves, so that its shortcuts and checks stay available), else as a JAX
    array."""
    return np.asarray(x, dtype) if known(x) else jnp.asarray(x, dtype)


def on_host(*xs: Any) -> Any:
    """``xs`` as NumPy arrays where every one is a NumPy array, a number, ``None`` or a
    concrete JAX array whose values this process holds (copied: a few numbers, a
    window's settings or its time unit), else ``None`` (some are traced): small settings
    computed on the host compile no eager program of their own."""
    out = []
    for x in xs:
        if x is None or isinstance(x, (np.ndarray, np.generic, int, float)):
            out.append(x if x is None else np.asarray(x))
        elif isinstance(x, jax.Array) and is_concrete(x) and x.is_fully_addressable:
            out.append(np.asarray(x))
        else:
            return None
    return out


def _first_index(bad: np.ndarray) -> tuple[int, ...]:
    return tuple(int(i) for i in np.argwhere(bad)[0])


def check_finite(x: np.ndarray, name: str, func: str) -> None:
    """Raise if ``x`` (``(..., c)``) holds NaN or Inf, naming the first bad pose index."""
    bad = ~np.all(np.isfinite(x), axis=-1)
    if bad.any():
        idx = _first_index(bad)
        raise ValueError(
            f"{func}: {name} contains NaN or Inf at pose index {idx} ({int(bad.sum())} bad poses)"
        )


def check_unit(
    Q: np.ndarray,
    tol: float,
    func: str,
    remedy: str = "pass normalize=True to project the input onto the manifold",
) -> None:
    """Raise unless every 8-vector satisfies ``|r| = 1`` and ``r . s = 0`` within ``tol``;
    the message ends with ``remedy``."""
    # in Q's own dtype (its rounding is far below any sensible tol); einsum avoids the
    # temporaries of norm() on long sequences
    r, s = Q[..., :4], Q[..., 4:]
    nr = np.sqrt(np.einsum("...i,...i->...", r, r))
    t = np.sqrt(np.einsum("...i,...i->...", s, s))
    err = np.maximum(np.abs(nr - 1), np.abs(np.einsum("...i,...i->...", r, s)) / np.maximum(1, t))
    bad = err > tol
    if bad.any():
        idx = _first_index(bad)
        raise ValueError(
            f"{func}: Q is not a unit dual quaternion at pose index {idx} (|r| = {nr[idx]:.6g}, "
            f"constraint error {err[idx]:.3g} > tol {tol:g}); {remedy}"
        )


def check_window(window: int, n: int | None, func: str, name: str = "window") -> None:
    """The window must be an odd integer, at least 3 (and at most the sequence length
    ``n`` where given)."""
    if not isinstance(window, (int, np.integer)) or isinstance(window, bool):
        raise ValueError(f"{func}: {name} must be an odd integer, got {window!r}")
    if window < 3 or window % 2 == 0:
        raise ValueError(f"{func}: {name} must be an odd integer >= 3, got {window}")
    if n is not None and window > n:
        raise ValueError(f"{func}: {name} {window} is longer than the sequence (N = {n} poses)")


def check_timestamps(t: np.ndarray, func: str) -> None:
    """Timestamps must be finite and non-decreasing along the last axis (equal ones are
    simultaneous samples), and each sequence must span some time."""
    check_finite(t[..., None], "timestamps", func)
    d = np.diff(t, axis=-1)
    bad = d < 0
    if bad.any():
        idx = _first_index(bad)
        j = idx[-1]
        raise ValueError(
            f"{func}: timestamps must not decrease; t[{j + 1}] = "
            f"{float(t[idx[:-1] + (j + 1,)]):.9g} is before t[{j}] = {float(t[idx]):.9g}"
            f" (batch index {idx[:-1]})"
        )
    flat = ~np.any(d > 0, axis=-1)
    if t.shape[-1] > 1 and np.any(flat):
        idx = tuple(int(i) for i in np.argwhere(np.atleast_1d(flat))[0])[: flat.ndim]
        raise ValueError(
            f"{func}: the timestamps of sequence {idx} are all equal ({float(t[idx][0]):.9g}):"
            " they span no time"
        )
