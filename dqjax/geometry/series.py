"""Taylor-guarded special functions shared by the quaternion and dual-quaternion maps.

Every function here evaluates a ratio that is ``0/0`` at the origin (``sin(x)/x`` and
friends) as a function of a *squared* argument, so that it is smooth and has finite,
correct gradients at zero. Near zero a truncated Maclaurin series is used; far from zero
the closed form. Both branches are evaluated and merged with the *safe-where* trick: the
argument fed to the closed form is replaced by a harmless value inside the series region,
so the discarded branch never produces ``inf``/``nan`` that would poison the gradient.

The switch point is chosen per dtype: it is the largest argument at which the first
*omitted* series term is below ``eps * |c_0|`` (``eps`` the dtype's machine epsilon), so the
truncation error at the switch is below one ulp of the value. Coefficients are exact
rationals computed at import.
"""

from __future__ import annotations

from collections.abc import Callable
from fractions import Fraction
from math import factorial

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .algebra import safe_norm

__all__ = [
    "sinc_sq",
    "cos_sq",
    "gamma_sq",
    "asin_ratio",
    "asin_beta",
    "safe_norm",
    "threshold",
]

_TERMS = 8  # series terms kept (c_0 .. c_7); c_8 is the first omitted one


def _cos() -> list[Fraction]:
    return [Fraction((-1) ** n, factorial(2 * n)) for n in range(_TERMS + 1)]


def _sinc() -> list[Fraction]:
    # sin(x)/x = sum (-1)^n x^(2n) / (2n+1)!
    return [Fraction((-1) ** n, factorial(2 * n + 1)) for n in range(_TERMS + 1)]


def _gamma() -> list[Fraction]:
    # (x cos x - sin x)/x^3 = sum_{n>=1} (-1)^n 2n/(2n+1)! x^(2n-2)
    return [
        Fraction((-1) ** (n + 1) * 2 * (n + 1), factorial(2 * n + 3)) for n in range(_TERMS + 1)
    ]


def _asin_ratio() -> list[Fraction]:
    # asin(s)/s = sum (2n)! / (4^n (n!)^2 (2n+1)) s^(2n)
    return [
        Fraction(factorial(2 * n), 4**n * factorial(n) ** 2 * (2 * n + 1))
        for n in range(_TERMS + 2)
    ]


def _sqrt_one_minus() -> list[Fraction]:
    # sqrt(1 - y) = sum binom(1/2, n) (-y)^n
    out, c = [], Fraction(1)
    for n in range(_TERMS + 2):
        out.append(c * (-1) ** n)
        c = c * (Fraction(1, 2) - n) / (n + 1)
    return out


def _asin_beta() -> list[Fraction]:
    # beta = (phi cos(phi) - sin(phi)) / sin(phi)^3 with s = sin(phi), y = s^2:
    # phi = s A(y), cos(phi) = C(y)  =>  beta = (A(y) C(y) - 1) / y.
    a, c = _asin_ratio(), _sqrt_one_minus()
    prod = [sum(a[i] * c[n - i] for i in range(n + 1)) for n in range(_TERMS + 2)]
    assert prod[0] == 1
    return prod[1 : _TERMS + 2]


def _thresholds(coeffs: list[Fraction], cap: float) -> dict[str, float]:
    """Switch point per dtype: |c_K| y^K <= eps |c_0| with y the squared argument.

    ``cap`` bounds the switch point from above: past it the closed form is accurate to a few
    ulps anyway, and a shorter series range keeps Horner's rounding error small.
    """
    out = {}
    c0, ck = abs(float(coeffs[0])), abs(float(coeffs[_TERMS]))
    for name in ("float32", "float64", "float16", "bfloat16"):
        eps = float(jnp.finfo(name).eps)
        out[name] = min(cap, (eps * c0 / ck) ** (1.0 / _TERMS))
    return out


class _Series:
    def __init__(self, coeffs: list[Fraction], cap: float = 1.0):
        self.coeffs = [float(c) for c in coeffs[:_TERMS]]
        self.exact = coeffs
        self.thresholds = _thresholds(coeffs, cap)

    def poly(self, y: Array) -> Array:
        acc = jnp.full_like(y, self.coeffs[-1])
        for c in reversed(self.coeffs[:-1]):
            acc = acc * y + c
        return acc

    def threshold(self, dtype: np.dtype) -> float:
        return self.thresholds[jnp.dtype(dtype).name]


SERIES = {
    "cos": _Series(_cos()),
    "sinc": _Series(_sinc()),
    "gamma": _Series(_gamma()),
    "asin_ratio": _Series(_asin_ratio()),
    "asin_beta": _Series(_asin_beta()),
}


def threshold(name: str, dtype: np.dtype) -> float:
    """Switch point (on the squared argument) of series ``name`` for ``dtype``."""
    return SERIES[name].threshold(dtype)


def _guarded(
    name: str, y: Array, closed: Callable[[Array], Array], safe_value: float = 1.0
) -> Array:
    s = SERIES[name]
    small = y < s.threshold(y.dtype)
    y_safe = jnp.where(small, jnp.asarray(safe_value, y.dtype), y)
    return jnp.where(small, s.poly(y), closed(y_safe))


def cos_sq(x2: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """``cos(sqrt(x2))``, smooth at ``x2 = 0``."""
    return _guarded("cos", x2, lambda y: jnp.cos(jnp.sqrt(y)))


def sinc_sq(x2: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """``sin(x)/x`` with ``x = sqrt(x2)``, smooth at ``x2 = 0``."""

    def closed(y: Array) -> Array:
        x = jnp.sqrt(y)
        return jnp.sin(x) / x

    return _guarded("sinc", x2, closed)


def gamma_sq(x2: Float[Array, "*b"]) -> Float[Array, "*b"]:
    """``(x cos x - sin x)/x^3`` with ``x = sqrt(x2)``; ``-1/3`` at zero."""

    def closed(y: Array) -> Array:
        x = jnp.sqrt(y)
        return (x * jnp.cos(x) - jnp.sin(x)) / (x * y)

    return _guarded("gamma", x2, closed)


def asin_ratio(
    y: Float[Array, "*b"], phi: Float[Array, "*b"], s: Float[Array, "*b"]
) -> Float[Array, "*b"]:
    """``phi / sin(phi)`` given ``y = sin(phi)^2``, plus ``phi`` and ``s = sin(phi)`` for
    the closed form (only read outside the series region)."""
    ser = SERIES["asin_ratio"]
    small = y < ser.threshold(y.dtype)
    s_safe = jnp.where(small, jnp.ones_like(s), s)
    return jnp.where(small, ser.poly(y), phi / s_safe)


def asin_beta(
    y: Float[Array, "*b"], phi: Float[Array, "*b"], s: Float[Array, "*b"], c: Float[Array, "*b"]
) -> Float[Array, "*b"]:
    """``(phi cos(phi) - sin(phi)) / sin(phi)^3`` given ``y = sin(phi)^2``; ``-1/3`` at zero."""
    ser = SERIES["asin_beta"]
    small = y < ser.threshold(y.dtype)
    s_safe = jnp.where(small, jnp.ones_like(s), s)
    return jnp.where(small, ser.poly(y), (phi * c - s_safe) / (s_safe * s_safe * s_safe))
