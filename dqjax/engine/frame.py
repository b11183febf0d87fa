"""Poses far from the origin: smoothing in a frame near the trajectory.

Every filter commutes with a change of the world frame (a rigid motion of the whole
trajectory), so it can run on poses expressed relative to a reference near them and be
moved back afterwards. That matters for precision, not for the mathematics: float32 carries
about seven digits, so at georeferenced coordinates (UTM: millions of metres) its spacing is
half a metre, far coarser than a stationary camera's millimetre steps.

:func:`localize` moves each trajectory of a float64 NumPy input by a pure translation to the
centre of its positions' bounding box (exactly, in float64), so that the filter sees its
local motion only; :meth:`Local.restore` moves the result back in float64. This is done
where JAX computes in float32 (``jax_enable_x64`` off); with x64 on the input's own float64
is kept. The rotation block is not touched. :func:`check_precision` warns where a float32
array already lies too far out for its motion (its digits are gone before dqjax sees it).
NumPy, and JAX's x64 flag.
"""

from __future__ import annotations

import warnings
from typing import Any, NamedTuple

import jax
import numpy as np

from ..geometry import algebra
from ..geometry.components import stack, unstack

__all__ = ["Local", "localize", "wants_local", "check_precision", "FAR", "CHECKED"]

#: A float32 array whose coordinates' rounding is above this fraction of its median step
#: between poses gets a warning (:func:`check_precision`).
FAR = 0.01
#: How many poses of each trajectory :func:`check_precision` reads.
CHECKED = 1 << 16


class Local(NamedTuple):
    """Poses moved near the origin: ``Q`` ``(..., N, 8)`` float64, the translation
    ``centre`` ``(..., 1, 3)`` that was taken off each trajectory (length units), and the
    ``source`` poses as given."""

    Q: np.ndarray
    centre: np.ndarray
    source: np.ndarray

    def restore(self, S: Any) -> np.ndarray:
        """Poses ``S`` ``(..., M, 8)`` (the result of a filter on :attr:`Q`) moved back by
        the centre, in float64. ``S`` is first projected onto the manifold in float64: a
        float32 rotation is unit to 1e-7 only, and that error would scale the centre's
        translation (half a metre at 5e6 m)."""
        S = np.asarray(S)
        out = _moved(_unit(S.astype(np.float64)), self.centre)
        if S.shape == self.Q.shape:  # a pose the filter left as it is stays the input's
            same = np.all(S == self.Q.astype(S.dtype), axis=-1, keepdims=True)
            out = np.where(same, self.source, out)
        return out


def _unit(Q: np.ndarray) -> np.ndarray:
    """The projection of ``Q`` ``(..., 8)`` onto the unit dual quaternions:
    ``r <- r / |r|``, ``s <- s / |r| - (r . s) r / |r|^3``."""
    r, s = Q[..., :4], Q[..., 4:]
    n = np.sqrt(np.sum(r * r, axis=-1, keepdims=True))
    rs = np.sum(r * s, axis=-1, keepdims=True)
    return np.concatenate([r / n, s / n - rs * r / n**3], axis=-1)


def _moved(Q: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Poses ``Q`` ``(..., N, 8)`` translated by ``c`` ``(..., 1, 3)`` in the world frame:
    ``s <- s + 1/2 (0, c) r``."""
    comps = unstack(Q)
    r = comps[:4]
    cq = (np.zeros_like(c[..., 0]), c[..., 0], c[..., 1], c[..., 2])
    ds = algebra.qmul_c(cq, r)
    return stack(r + tuple(s + 0.5 * d for s, d in zip(comps[4:], ds, strict=True)))


def _positions(Q: np.ndarray) -> np.ndarray:
    return stack(algebra.translation_c(unstack(Q)))


def wants_local(Q: Any) -> bool:
    """Whether :func:`localize` applies: JAX computes in float32 (``jax_enable_x64`` off)
    and ``Q`` is a float64 NumPy array (not a JAX array, which keeps its own dtype and
    placement) of poses ``(..., N, 8)``, all finite. With x64 on, the filters work in the
    input's float64 and commute with a change of the world frame to rounding already."""
    return (
        not jax.config.jax_enable_x64
        and isinstance(Q, np.ndarray)
        and Q.dtype == np.float64
        and Q.ndim >= 2
        and Q.shape[-1] == 8
        and bool(np.all(np.isfinite(Q)))
    )


def localize(Q: np.ndarray) -> Local:
    """Each trajectory of ``Q`` ``(..., N, 8)`` (float64) moved by a pure translation so
    that the centre of its positions' bounding box is the origin (module doc)."""
    p = _positions(Q)
    c = 0.5 * (p.max(axis=-2, keepdims=True) + p.min(axis=-2, keepdims=True))
    return Local(_moved(Q, -c), c, Q)


def check_precision(Q: Any, func: str) -> None:
    """Warn where a concrete float32 array ``Q`` ``(..., N, 8)`` lies so far from the origin
    that the rounding of its coordinates is above :data:`FAR` of its median step between
    poses: its local motion is already lost to float32."""
    if getattr(Q, "dtype", None) != np.float32 or Q.ndim < 2 or Q.shape[-2] < 2:
        return
    if not isinstance(Q, np.ndarray):  # a JAX array: only where it is whole on this host
        if not getattr(Q, "is_fully_addressable", False) or len(Q.sharding.device_set) > 1:
            return
    with jax.ensure_compile_time_eval():  # a closed-over array inside a trace stays concrete
        part = Q[..., :CHECKED, :]
    p = _positions(np.asarray(part, np.float64))  # a stretch tells
    far = float(np.max(np.abs(p)))
    steps = np.linalg.norm(np.diff(p, axis=-2), axis=-1)
    steps = steps[steps > 0]
    if not steps.size:
        return
    rounding = far * float(np.finfo(np.float32).eps)
    if rounding > FAR * float(np.median(steps)):
        warnings.warn(
            f"{func}: the poses are float32 and lie up to {far:.3g} length units from the "
            f"origin, where float32 rounds positions to {rounding:.2g}, more than "
            f"{100 * FAR:g} % of the median step between poses ({float(np.median(steps)):.2g}): "
            "pass them as a float64 NumPy array (dqjax then smooths relative to the "
            "trajectory, in float64 where it matters) or move the world frame near them",
            stacklevel=3,
        )
