"""Component form: an array ``(..., c)`` as a tuple of ``c`` arrays ``(...)``.

The algebra of :mod:`dqjax.quat` and :mod:`dqjax.dualquat` is written once on component
tuples (``*_c`` functions, :mod:`.algebra`); the public functions unpack the trailing axis,
call them and stack the result. The filters call the component functions directly on
structure-of-arrays data, which XLA vectorises far better on CPU than strided trailing-axis
slices. Any array library of the array API standard (JAX, NumPy) works: the result is of
the input's library (:func:`namespace`).
"""

from __future__ import annotations

from typing import Any

import array_api_compat

__all__ = ["unstack", "stack", "namespace", "Comps"]

Comps = tuple  # tuple of arrays of one shape
"""A tuple of component arrays of one shape (the structure-of-arrays form)."""


def namespace(*xs: Any) -> Any:
    """The array namespace of the arguments: ``jax.numpy`` where any is a JAX array or
    tracer (NumPy arrays beside it are constants), else that of the arrays (NumPy's for
    NumPy arrays); Python numbers are left out."""
    arrays = [x for x in xs if not isinstance(x, (bool, int, float, complex))]
    if any(array_api_compat.is_jax_array(x) for x in arrays):
        import jax.numpy as jnp

        return jnp
    return array_api_compat.array_namespace(*arrays)


def unstack(x: Any, axis: int = -1) -> Comps:
    """``(..., c)`` -> tuple of ``c`` arrays (``axis`` selects the component axis)."""
    if axis in (-1, x.ndim - 1):
        return tuple(x[..., i] for i in range(x.shape[-1]))
    x = namespace(x).moveaxis(x, axis, 0)
    return tuple(x[i] for i in range(x.shape[0]))


def stack(cs: Comps, axis: int = -1) -> Any:
    """Inverse of :func:`unstack`."""
    xp = namespace(*cs)
    return xp.stack(xp.broadcast_arrays(*cs), axis=axis)
