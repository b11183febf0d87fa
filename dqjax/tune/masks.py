"""Which of a filter's leaves :func:`dqjax.tune.fit` holds at their starting values.

``freeze`` is a mask pytree, as optax's masks are: a filter-shaped pytree whose leaves are
``True`` (hold the whole leaf), ``False`` (learn it) or a boolean array of the leaf's shape
(hold some elements), e.g. ``jax.tree_util.tree_map(lambda _: False, f).replace(L=True)``.
The string form is a thin alias: a sequence of leaf names (:attr:`~dqjax.filters.Filter.
leaf_names`; ``"window"`` for every leaf of the window), each optionally with one element
(``"blend[0]"``: the rotation's blend).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..filters import Filter

__all__ = ["held", "frozen"]


def _names(path: tuple[Any, ...]) -> tuple[str, ...]:
    return tuple(getattr(k, "name", str(k)) for k in path)


def held(filt: Filter, freeze: Any) -> Any | None:
    """The mask pytree (like ``filt``, float leaves: ``1`` learn, ``0`` hold) of ``freeze``
    (module doc); ``None`` where nothing is held."""
    leaves, tree = jax.tree_util.tree_flatten_with_path(filt)
    if isinstance(freeze, str):
        freeze = (freeze,)
    if isinstance(freeze, Sequence):
        masks = _from_names(filt, leaves, freeze)
    else:
        given = jax.tree_util.tree_structure(freeze)
        if given != tree:
            raise ValueError(
                f"fit: freeze must be a mask shaped like the filter ({tree}), got {given}"
            )
        masks = []
        for (path, x), m in zip(leaves, jax.tree_util.tree_leaves(freeze), strict=True):
            try:
                masks.append(1.0 - np.broadcast_to(np.asarray(m, bool), np.shape(x)))
            except ValueError:
                name = ".".join(_names(path))
                raise ValueError(
                    f"fit: freeze's mask of {name} has shape {np.shape(m)}; the leaf has "
                    f"{np.shape(x)}"
                ) from None
    if all(np.all(m == 1) for m in masks):
        return None
    cast = [jnp.asarray(m, x.dtype) for m, (_, x) in zip(masks, leaves, strict=True)]
    return jax.tree_util.tree_unflatten(tree, cast)


def _from_names(filt: Filter, leaves: list[Any], freeze: Sequence[str]) -> list[np.ndarray]:
    masks = [np.ones(np.shape(x)) for _, x in leaves]
    known = set(filt.leaf_names) | {"window"}
    for item in freeze:
        name, _, rest = item.partition("[")
        hits = [k for k, (p, _) in enumerate(leaves) if name in _names(p)]
        if name not in known or not hits:
            raise ValueError(
                f"fit: freeze names unknown leaves [{item!r}]; the leaves of "
                f"{type(filt).__name__} are {sorted(filt.leaf_names)}"
            )
        for k in hits:
            if not rest:
                masks[k][...] = 0
                continue
            try:
                masks[k][int(rest.rstrip("]"))] = 0
            except (ValueError, IndexError):
                raise ValueError(
                    f"fit: freeze {item!r}: {name} has shape {masks[k].shape}"
                ) from None
    return masks


def frozen(opt: optax.GradientTransformation, filt: Filter, freeze: Any) -> Any:
    """``opt`` with zero updates where ``freeze`` holds ``filt``'s leaves (module doc)."""
    mask = held(filt, freeze)
    if mask is None:
        return opt
    zero = optax.stateless(lambda u, _: jax.tree_util.tree_map(lambda a, b: a * b, u, mask))
    return optax.chain(opt, zero)
