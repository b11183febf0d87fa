"""The geometry layer: quaternions, unit dual quaternions and their exp/log, written once as
free functions over arrays with any leading batch axes.

- :mod:`~dqjax.geometry.components`: the component (structure-of-arrays) form the algebra is
  written on;
- :mod:`~dqjax.geometry.algebra`: the products, the angle, the pose distance and the
  relative pose error over any array library (JAX or NumPy), shared by the losses and the
  evaluation;
- :mod:`~dqjax.geometry.series`: the small-angle series and their per-dtype switch points;
- :mod:`~dqjax.geometry.quat`, :mod:`~dqjax.geometry.dualquat`: the algebra, exp and log;
- :mod:`~dqjax.geometry.manifold`: exp/log at a base point (left-trivialised tangent spaces);
- :mod:`~dqjax.geometry.align`: an estimate matched to its ground truth by time, and aligned
  (Umeyama), for both the evaluation and the losses.

Each module is re-exported at the top level (``from dqjax import dualquat``) and imported on
first use.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._lazy import attach

_MODULES = ("algebra", "align", "components", "dualquat", "manifold", "quat", "series")
_NAMES = {m: f".{m}" for m in _MODULES}
__getattr__, __dir__ = attach(__name__, _NAMES)
__all__ = ["algebra", "align", "components", "dualquat", "manifold", "quat", "series"]

if TYPE_CHECKING:
    from . import algebra, align, components, dualquat, manifold, quat, series
