"""Component form: an array ``(..., c)`` as a tuple of ``c`` arrays ``(...)``.

The algebra of :mod:`dqjax.quat` and :mod:`dqjax.dualquat` is written once on component
tuples (``*_c`` functions); the public functions unpack the trailing axis, call them and
stack the result. The filters call the component functions directly on structure-of-arrays
data, which XLA vectorises far better on CPU than strided trailing-axis slices.
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array

__all__ = ["unstack", "stack", "Comps"]

Comps = tuple  # tuple of arrays of one shape


def unstack(x: Array, axis: int = -1) -> Comps:
    """``(..., c)`` -> tuple of ``c`` arrays (``axis`` selects the component axis)."""
    x = jnp.moveaxis(x, axis, 0) if axis not in (-1, x.ndim - 1) else x
    if axis in (-1, x.ndim - 1):
        return tuple(x[..., i] for i in range(x.shape[-1]))
    return tuple(x[i] for i in range(x.shape[0]))


def stack(cs: Comps, axis: int = -1) -> Array:
    """Inverse of :func:`unstack`."""
    return jnp.stack(jnp.broadcast_arrays(*cs), axis=axis)
