"""Riemannian exp/log at a base point, in left-trivialised 6-D coordinates.

The paper's eqs. (16)-(17) move a neighbour ``y`` into the tangent space at ``x`` through the
identity: ``log_x(y) = x log(x^-1 y)``. Left multiplication by ``x`` is not an isometry of
R^8 when ``x`` translates, so dqjax keeps the left-trivialised coordinates
``log(x^-1 y)`` (a 6-vector, see :func:`dqjax.dualquat.log`) and maps back with
``x exp(v)``.
"""

from __future__ import annotations

from jaxtyping import Array, Float

from . import dualquat
from .components import Comps

__all__ = ["log_at", "exp_at", "log_at_c", "exp_at_c"]


def log_at_c(x: Comps, y: Comps) -> Comps:
    """:func:`log_at` on component tuples (8 -> 6)."""
    return dualquat.log_c(dualquat.mul_c(dualquat.conj_c(x), y))


def exp_at_c(x: Comps, v: Comps) -> Comps:
    """:func:`exp_at` on component tuples."""
    return dualquat.mul_c(x, dualquat.exp_c(v))


def log_at(x: Float[Array, "*batch 8"], y: Float[Array, "*batch 8"]) -> Float[Array, "*batch 6"]:
    """``log(x^-1 y)``: unit poses ``y`` in the tangent space at unit poses ``x``."""
    return dualquat.log(dualquat.mul(dualquat.conj(x), y))


def exp_at(x: Float[Array, "*batch 8"], v: Float[Array, "*batch 6"]) -> Float[Array, "*batch 8"]:
    """``x exp(v)``: tangent vectors ``v`` at unit poses ``x`` back onto the manifold."""
    return dualquat.mul(x, dualquat.exp(v))
