"""dqjax's free functions compiled as one program per call signature, for the tests.

An eager call runs each JAX primitive as a program of its own (one ``dualquat.log`` is about
20, and its eager Jacobian a few hundred), so a test that calls the geometry eagerly on a
few shapes and both dtypes compiles hundreds of tiny programs. ``Jitted(module).f(*args)``
is ``module.f(*args)`` under one ``jax.jit``: its array arguments (NumPy or JAX arrays,
NumPy scalars) traced, every other argument (ints, floats, tuples, dtypes, strings, None)
static. Errors that depend only on shapes are raised as the eager call raises them."""

from __future__ import annotations

from types import ModuleType
from typing import Any

import jax
import numpy as np

from dqjax import dualquat, quat

__all__ = ["Jitted", "jdq", "jquat", "jit_call"]


def _traced(x: Any) -> bool:
    return isinstance(x, (np.ndarray, np.generic, jax.Array))


_PROGRAMS: dict[tuple, Any] = {}


def jit_call(fn: Any, *args: Any, **kwargs: Any) -> Any:
    """``fn(*args, **kwargs)`` as one jitted program (module doc), kept per ``fn`` and per
    the values of its static arguments."""
    static = tuple((i, a) for i, a in enumerate(args) if not _traced(a))
    static_kw = tuple(sorted((k, v) for k, v in kwargs.items() if not _traced(v)))
    dyn_kw = tuple(sorted(k for k, v in kwargs.items() if _traced(v)))
    key = (fn, len(args), static, static_kw, dyn_kw)
    prog = _PROGRAMS.get(key)
    if prog is None:
        fixed, n = dict(static), len(args)

        def body(dyn: list, dkw: dict) -> Any:
            it = iter(dyn)
            full = [fixed[i] if i in fixed else next(it) for i in range(n)]
            return fn(*full, **dict(static_kw), **dkw)

        prog = _PROGRAMS[key] = jax.jit(body)
    dyn = [a for a in args if _traced(a)]
    return prog(dyn, {k: kwargs[k] for k in dyn_kw})


class Jitted:
    """A module's functions, each call one jitted program (:func:`jit_call`)."""

    def __init__(self, module: ModuleType) -> None:
        self._module = module

    def __getattr__(self, name: str) -> Any:
        fn = getattr(self._module, name)
        if not callable(fn):
            return fn
        return lambda *args, **kwargs: jit_call(fn, *args, **kwargs)


jdq = Jitted(dualquat)
jquat = Jitted(quat)
