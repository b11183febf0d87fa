"""Lazy package attributes (PEP 562): a package names its submodules and functions, and
each is imported on first use, so that ``import dqjax`` (and a command that needs only NumPy,
``dqjax eval``) does not import JAX, optax or scipy before they are needed."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["attach"]


def attach(package: str, names: Mapping[str, str]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for ``package``: each of ``names`` maps to ``".module"``
    (that submodule) or ``".module:attr"`` (an attribute of it), relative to ``package``,
    imported on first access and then kept in the package's namespace."""

    def __getattr__(name: str) -> Any:
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        module, _, attr = names[name].partition(":")
        value = importlib.import_module(module, package)
        if attr:
            value = getattr(value, attr)
        importlib.import_module(package).__dict__[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(importlib.import_module(package).__dict__) | set(names))

    return __getattr__, __dir__
