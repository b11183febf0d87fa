"""Shape checks shared by the public functions (static: they work inside traces)."""

from __future__ import annotations

from typing import Any

__all__ = ["last_axis"]


def last_axis(x: Any, size: int, name: str, func: str) -> None:
    """Raise ``ValueError`` unless ``x`` has a trailing axis of length ``size``."""
    shape = getattr(x, "shape", None)
    if shape is None or len(shape) == 0 or shape[-1] != size:
        raise ValueError(
            f"{func}: {name} must have shape (..., {size}), got shape {tuple(shape or ())}"
        )
