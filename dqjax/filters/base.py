"""The filter base class: a registered pytree whose settings are static (hashable aux data,
part of a ``jit`` cache key) and whose learnable values are array leaves.

A subclass lists its field names in ``_static`` and ``_leaves``; its ``__init__`` takes the
user's values, validates them and stores the reparameterised leaves (logs, factors). JAX
rebuilds instances without calling ``__init__`` (tracers, optax's label trees and ``None``
pass through untouched), so only construction validates.
"""

from __future__ import annotations

from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..checks import held, on_host, where_known
from ..engine.call import Call

__all__ = ["Record", "Filter", "check_filter", "leaf", "log", "check_choice", "check_positive"]


class Record:
    """An immutable pytree of named fields: ``_static`` settings (aux data) and ``_leaves``
    (arrays, ``None`` or nested records); the base of filters and of their windows
    (:mod:`dqjax.filters.windowing`). Use :meth:`replace` for a changed copy."""

    _static: ClassVar[tuple[str, ...]] = ()
    _leaves: ClassVar[tuple[str, ...]] = ()
    # what each stored field may hold (dqjax.filters.fields), checked where a record is built
    # from a description (a filter file) rather than by its constructor
    _fields: ClassVar[dict[str, Any]] = {}

    def __init_subclass__(cls, **kw: Any) -> None:
        super().__init_subclass__(**kw)
        jax.tree_util.register_pytree_with_keys(
            cls, cls._flatten_with_keys, cls._unflatten, cls._flatten
        )

    # Pytree.
    def _flatten(self) -> tuple[list[Any], tuple[Any, ...]]:
        return [getattr(self, n) for n in self._leaves], self._aux()

    def _flatten_with_keys(self) -> tuple[list[tuple[Any, Any]], tuple[Any, ...]]:
        keys = [(jax.tree_util.GetAttrKey(n), getattr(self, n)) for n in self._leaves]
        return keys, self._aux()

    def _aux(self) -> tuple[Any, ...]:
        return tuple(getattr(self, n) for n in self._static)

    @classmethod
    def _unflatten(cls, aux: tuple[Any, ...], leaves: Any) -> Any:
        obj = object.__new__(cls)
        for n, v in zip(cls._static, aux, strict=True):
            object.__setattr__(obj, n, v)
        for n, v in zip(cls._leaves, leaves, strict=True):
            object.__setattr__(obj, n, v)
        return obj

    # Accessors.
    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable: use .replace({name}=...)")

    def _set(self, **values: Any) -> None:
        for n, v in values.items():
            object.__setattr__(self, n, v)

    def replace(self, **changes: Any) -> Any:
        """A copy with the named fields (leaves or settings, see ``_leaves``/``_static``)
        replaced. Leaves are stored as given (reparameterised: ``log_scale``, ``L``, ...)."""
        names = set(self._static) | set(self._leaves)
        bad = sorted(set(changes) - names)
        if bad:
            raise ValueError(
                f"{type(self).__name__}.replace: unknown fields {bad}; the fields are "
                f"{sorted(names)}"
            )
        aux = tuple(changes.get(n, getattr(self, n)) for n in self._static)
        leaves = [changes.get(n, getattr(self, n)) for n in self._leaves]
        return self._unflatten(aux, leaves)

    def astype(self, dtype: Any) -> Any:
        """The same filter with every floating leaf cast to ``dtype``."""

        def cast(x: Any) -> Any:
            if hasattr(x, "dtype") and jnp.issubdtype(x.dtype, jnp.floating):
                return x.astype(dtype)  # NumPy leaves stay NumPy (concrete inside a trace)
            return x

        return jax.tree_util.tree_map(cast, self)

    @property
    def leaf_names(self) -> tuple[str, ...]:
        """Names of the array leaves that can be learned (those that are not ``None``); a
        nested record's leaves by their own names (``window``'s ``h`` or ``bandwidth``)."""
        out: list[str] = []
        for n in self._leaves:
            v = getattr(self, n)
            if isinstance(v, Record):
                out += v.leaf_names
            elif v is not None:
                out.append(n)
        return tuple(out)

    def __repr__(self) -> str:
        parts = [f"{n}={getattr(self, n)!r}" for n in self._static]
        for n in self._leaves:
            v = getattr(self, n)
            if v is None:
                continue
            if isinstance(v, Record):
                parts.append(f"{n}={v!r}")
            elif (host := on_host(v)) is not None and np.size(host[0]) <= 4:
                parts.append(f"{n}={host[0].tolist()!r}")
            else:
                parts.append(f"{n}=<{getattr(v, 'shape', '?')} {getattr(v, 'dtype', '')}>")
        return f"{type(self).__name__}({', '.join(parts)})"


class Filter(Record):
    """Base of every filter (see the module doc). Instances are immutable: use
    :meth:`replace` for a changed copy."""

    # the fewest poses the filter smooths (the default chooses from at least a few)
    min_poses: ClassVar[int] = 2
    # XLA options for the programs that dqjax compiles for this filter
    # (dqjax.engine.compiled: the eager block loop, smooth(at=), tune.fit's step)
    compiler_options: ClassVar[tuple[tuple[str, str | bool], ...]] = ()

    # Operations.
    def project(self) -> Filter:
        """The filter with its leaves moved back into their domain after a gradient step
        (the identity here; see :meth:`dqjax.filters.windowed.Windowed.project`)."""
        return self

    def apply(self, Q: Array, t: Array | None, call: Call) -> Array:
        """Smooth checked poses ``Q`` ``(..., N, 8)`` (timestamps ``t`` ``(..., N)`` seconds
        from the first sample, in ``Q``'s dtype, or ``None``) under the settings ``call``
        (:class:`~dqjax.engine.call.Call`); :func:`dqjax.smooth` is the entry point that
        checks the data and calls this."""
        raise NotImplementedError

    def apply_reported(self, Q: Array, t: Array | None, call: Call) -> tuple[Array, Any]:
        """:meth:`apply` and the filter's account of what it did (``None`` here; the
        default filter's choice, :class:`~dqjax.filters.Choice`)."""
        return self.apply(Q, t, call), None

    # Streaming (:mod:`dqjax.online`).
    def for_stream(self, rate: float | None) -> tuple[Filter, int]:
        """The filter as a fixed-lag stream runs it (its window one that can be gathered
        inside a trace; ``rate`` Hz, the highest sampling rate, sizes a window in seconds)
        and its reach into the past in poses; an error for a filter that cannot stream."""
        raise ValueError(
            f"Stream: {type(self).__name__} cannot stream (it reads the whole sequence); "
            "pass a windowed filter or Kalman"
        )

    def carry(self, slots: int, dtype: Any) -> Any:
        """What a stream keeps per buffer slot beyond the poses (``None``: nothing; a
        windowed filter needs only the poses in its window)."""
        return None

    def carry_push(self, carry: Any, full: Array, k: Array, Q: Array, t: Array) -> Any:
        """``carry`` after the pose at slot ``k`` of the buffer ``Q`` ``(M, 8)``, ``t``
        ``(M,)`` arrived (the buffer shifted by a slot first where it was ``full``)."""
        return carry

    def carry_poses(self, carry: Any, count: Array, Q: Array) -> Array:
        """The stream's result at every slot of the buffer of ``count`` poses, from the
        ``carry``; only a filter with a carry has one."""
        raise NotImplementedError

    def at(self, Q: Array, t: Array, tq: Array, twist: bool = False) -> Array | tuple[Array, Array]:
        """The smoothed trajectory at query times ``tq`` ``(B, M)`` from poses ``Q`` ``(B,
        N, 8)`` at ``t`` ``(B, N)`` (both offsets from each trajectory's first sample, in
        seconds; ``dqjax.smooth(at=)`` checks them); with ``twist`` also the body twist ``(B,
        M, 6)``. Only a filter that fits a curve in time has one: an error here."""
        raise ValueError(
            f"smooth: at= needs a filter that fits a curve in time (Loess, or the default); "
            f"{type(self).__name__} fits each window at its own sample"
        )


def check_filter(filt: Any, func: str) -> None:
    """Raise ``TypeError`` unless ``filt`` is a filter of :mod:`dqjax.filters`."""
    if not isinstance(filt, Filter):
        raise TypeError(f"{func}: filt must be a dqjax.filters filter, got {type(filt)!r}")


def leaf(value: Any, dtype: Any, name: str, owner: str, shape: tuple[int, ...] = ()) -> Array:
    """A user value as a leaf of ``dtype``: shape checked, finite where concrete. Concrete
    values are stored as NumPy arrays, so that a filter built inside a trace still has
    concrete leaves (its static shortcuts and checks stay available)."""
    x = held(value, dtype)
    if x.shape != shape:
        raise ValueError(f"{owner}: {name} must have shape {shape}, got {x.shape}")
    where_known(x, np.isfinite, f"{owner}: {name} must be finite, got {value!r}")
    return x


def log(x: Any) -> Any:
    """``log`` that keeps NumPy leaves NumPy."""
    return np.log(x) if isinstance(x, np.ndarray) else jnp.log(x)


def check_positive(x: Any, name: str, owner: str, unit: str = "") -> None:
    """Raise unless concrete ``x`` is positive (traced values pass)."""
    where_known(x, lambda v: v.astype(np.float64) > 0,
                lambda v: f"{owner}: {name} must be positive{unit}, got {v!r}")  # fmt: skip


def check_choice(x: Any, choices: tuple[Any, ...], name: str, owner: str) -> None:
    if x not in choices or isinstance(x, bool) != isinstance(choices[0], bool):
        raise ValueError(f"{owner}: {name} must be one of {choices}, got {x!r}")
