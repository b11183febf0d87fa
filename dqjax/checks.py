"""Shape checks shared by the public functions (static: they work inside traces)."""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
from jaxtyping import Array

__all__ = ["last_axis", "float_array"]


def last_axis(x: Any, size: int, name: str, func: str) -> None:
    """Raise ``ValueError`` unless ``x`` has a trailing axis of length ``size``."""
    shape = getattr(x, "shape", None)
    if shape is None or len(shape) == 0 or shape[-1] != size:
        raise ValueError(
            f"{func}: {name} must have shape (..., {size}), got shape {tuple(shape or ())}"
        )


def float_array(x: Any, size: int, name: str, func: str) -> Array:
    """``x`` as a floating JAX array (integers become the default float) with a trailing
    axis of length ``size``."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    last_axis(x, size, name, func)
    return x
