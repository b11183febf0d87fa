"""Sums over the window axis of the fits' ``(W, ...)`` arrays (:mod:`dqjax.fits.lines`,
:mod:`dqjax.fits.loess`).

- :func:`fold`: the window sums of several terms at once, as one accumulating
  :func:`jax.lax.fori_loop` over the neighbours, each term computed from the neighbour's
  slices inside the loop. The form of the fits' sums over neighbours: its graph does not
  grow with the window, no ``(W, d, n)`` product is materialised, and XLA compiles it to
  plain vectorised loops over ``n`` under any compile options. Reductions over the stacked
  window axis are what jaxlib 0.10.2's CPU "YNN" fusions take by default, and those ran
  many times slower; written-out adds of slices are fused by XLA into every consumer, which
  then adds the window up again per neighbour (``W^2`` work) and grows the graph with ``W``.
  The loop runs the fits two to five times faster (``benchmarks/README.md``).
- :func:`wsum` and :func:`spread`: a sum over the window axis and a copy along it, each a
  :func:`jax.lax.scan` over the neighbours, for the hand-written derivatives
  (:mod:`dqjax.fits.loess`): the transpose of one is the other, a loop, where XLA's own pair
  (a broadcast, a reduction over the window) puts the reduction on the CPU's slow fusions
  (a ``(19, 12, 16000)`` sum: 17 ms, the loop 0.5 ms; jaxlib 0.10.2, this machine).
- :func:`ksum`: a sum over a small static axis (a pose's ``d`` coordinates) as unrolled
  adds.
"""

from __future__ import annotations

import functools
import operator
from collections.abc import Callable, Iterable

import jax
import jax.numpy as jnp
from jaxtyping import Array

__all__ = ["fold", "ksum", "add", "wsum", "spread"]


def add(xs: Iterable[Array]) -> Array:
    """``xs[0] + xs[1] + ...`` (unrolled)."""
    return functools.reduce(operator.add, xs)


def fold(terms: Callable[[tuple[Array, ...]], tuple[Array, ...]], *xs: Array) -> tuple[Array, ...]:
    """``sum_k terms((x[k] for x in xs))`` over the leading (window) axis ``k`` of the
    arrays ``xs`` ``(W, ...)``: a tuple of sums of fixed shapes, accumulated in one
    ``fori_loop`` (module doc). ``terms`` sees the neighbour's slices only (it must not close
    over traced values: pass them in ``xs``, broadcast along the window where shared).

    Its derivative is the same sum taken over the stacked window axis (the terms' JVP
    mapped over ``W`` and reduced), so that reverse mode transposes one broadcast, not a
    loop of ``W`` small steps; XLA's CPU fusions slow that reduction down, which is why
    :class:`~dqjax.filters.Loess` compiles its programs without them
    (:mod:`dqjax.engine.compiled`)."""
    return _fold(terms, xs)


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def _fold(terms: Callable, xs: tuple[Array, ...]) -> tuple[Array, ...]:
    at = lambda k: tuple(x[k] for x in xs)
    step = lambda k, acc: tuple(a + b for a, b in zip(acc, terms(at(k)), strict=True))
    return jax.lax.fori_loop(1, xs[0].shape[0], step, tuple(terms(at(0))))


@_fold.defjvp
def _fold_jvp(terms: Callable, primals: tuple, tangents: tuple) -> tuple:
    (xs,), (dxs,) = primals, tangents
    each = jax.vmap(lambda s, ds: jax.jvp(terms, (s,), (ds,))[1])(xs, dxs)
    return _fold(terms, xs), tuple(jnp.sum(d, axis=0) for d in each)


@jax.custom_jvp
def ksum(a: Array) -> Array:
    """Sum over the leading (small, static) axis as unrolled adds; its derivative is the
    plain reduction (one op, whose transpose is one broadcast: differentiating the unrolled
    form gives one slice per entry, each transposed into a zero-padded full-size array)."""
    return add([a[k] for k in range(a.shape[0])])


@ksum.defjvp
def _ksum_jvp(primals: tuple[Array], tangents: tuple[Array]) -> tuple[Array, Array]:
    (a,), (da,) = primals, tangents
    return ksum(a), jnp.sum(da, axis=0)


def wsum(x: Array) -> Array:
    """``sum_k x[k]`` over the leading (window) axis of ``x`` ``(W, ...)``, as a loop over
    the neighbours (its transpose is :func:`spread`; module doc)."""
    step = lambda acc, xk: (acc + xk, None)
    return jax.lax.scan(step, jnp.zeros(x.shape[1:], x.dtype), x)[0]


def spread(x: Array, W: int) -> Array:
    """``x`` copied ``W`` times along a new leading axis ``(W, ...)``, as a loop (its
    transpose is :func:`wsum`)."""
    return jax.lax.scan(lambda c, _: (c, c), x, None, length=W)[1]
