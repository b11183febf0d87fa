"""How dqjax compiles its own kernels for a filter (the eager block loop, ``smooth(at=)``;
``tune.fit`` passes :func:`supported` options to its own ``jit``): :func:`jit` is
:func:`jax.jit` with the XLA compile options that the filter asks for (its
``compiler_options``), passed per program, so that neither the process's ``XLA_FLAGS`` nor a
caller's own ``jit`` is touched.

The one option in use, :data:`PLAIN_REDUCTIONS`, turns off XLA's CPU "YNN" fusions
(``xla_cpu_experimental_ynn_fusion_type`` empty), which jaxlib 0.10.2 applies to reductions
by default and which run window sums over ``(W, d, n)`` many times slower. The forward
fits no longer reduce over the window (their sums are loops, :mod:`dqjax.fits.sums`) and
run alike with and without the option, but a gradient transposes every broadcast along the
window into such a reduction: :class:`~dqjax.filters.Loess` (so the default, and
``tune.fit`` of loess) asks for the option, ten times faster a tuning step. PCA's and
IRLS's gradients, and the Kalman scans, run faster with the fusions and keep the default
(the measurements: ``benchmarks/README.md``, "Why the kernels are written as they are").

:data:`TRACED` (XLA's classic CPU fusion emitter, ``xla_cpu_use_fusion_emitters`` off)
is asked for by the programs that run a filter on traced values outside the caller's
``jit``: the window engine's traced core (a gradient or ``vmap`` without ``jit``) and
``tune.fit``'s step. Their compile time is most of a first gradient's, and the classic
emitter compiles them about 1.6x faster (the README's WPCA gradient: 7.4 -> 4.6 s on a
2-core CPU); the concrete block loop's kernels keep XLA's default, whose run time was not
found slower (``benchmarks/README.md``). Inside the caller's own ``jit`` these options do not
apply: the caller's program is compiled with the caller's options.

An option that this jaxlib's XLA does not know is dropped (each tried once on a tiny program);
where ``XLA_FLAGS`` sets the same flag, the user's setting wins. On other back ends the
CPU options are inert.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

__all__ = ["PLAIN_REDUCTIONS", "TRACED", "Held", "jit", "supported"]

Options = tuple[tuple[str, str | bool], ...]

PLAIN_REDUCTIONS: Options = (("xla_cpu_experimental_ynn_fusion_type", ""),)
TRACED: Options = (("xla_cpu_use_fusion_emitters", False),)


@functools.cache
def supported(options: Options) -> dict[str, str] | None:
    """The ``compiler_options`` dict of ``options`` that this XLA accepts and ``XLA_FLAGS``
    does not set (``None`` when that leaves none)."""
    flags = os.environ.get("XLA_FLAGS", "")
    user = {f.lstrip("-").split("=")[0] for f in flags.split()}
    keep = {k: v for k, v in options if k not in user and _known(k, v)}
    return keep or None


@functools.cache
def _known(name: str, value: str | bool) -> bool:
    """Whether this XLA accepts the compile option ``name=value`` (a tiny program)."""
    try:
        jax.jit(lambda x: x + 1, compiler_options={name: value}).lower(1.0).compile()
    except Exception:  # an unknown option: XLA's error type differs between versions
        return False
    return True


# the jitted kernels, one per (function, options, static argument names)
KERNELS: dict[tuple[Callable, Options, tuple[str, ...]], Callable] = {}


def _jitted(fun: Callable, options: Options, static: tuple[str, ...]) -> Callable:
    key = (fun, options, static)
    if key not in KERNELS:
        KERNELS[key] = jax.jit(fun, static_argnames=static, compiler_options=supported(options))
    return KERNELS[key]


def jit(fun: Callable, options: Options = (), static_argnames: tuple[str, ...] = ()) -> Callable:
    """``jax.jit(fun, static_argnames=...)`` compiled with ``options`` (module doc). The
    jitted function is made on the first call and kept in :data:`KERNELS`, one per ``(fun,
    options, static_argnames)``, so that
    its compilation cache is shared by every caller."""

    def call(*args: Any, **kwargs: Any) -> Any:
        return _jitted(fun, tuple(options), tuple(static_argnames))(*args, **kwargs)

    return call


class Held:
    """A NumPy array passed to a jitted function as a static argument (hashed by its
    dtype, shape and bytes): inside the trace it stays a concrete float64 array, where a
    traced argument would be rounded to the poses' dtype and lose the concreteness that
    the window engine follows (timestamps, :func:`dqjax.engine.data.prepare`). A program
    is compiled per distinct value, which a caller holds fixed (a loss's timestamps)."""

    __slots__ = ("_key", "value")

    def __init__(self, value: Any) -> None:
        self.value = np.asarray(value)
        self._key = (self.value.dtype.str, self.value.shape, self.value.tobytes())

    def __hash__(self) -> int:
        return hash(self._key)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Held) and self._key == other._key
