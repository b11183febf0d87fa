"""The geometry layer: quaternions, unit dual quaternions and their exp/log, written once as
free functions over arrays with any leading batch axes.

- :mod:`~dqjax.geometry.components`: the component (structure-of-arrays) form the algebra is
  written on;
- :mod:`~dqjax.geometry.series`: the small-angle series and their per-dtype switch points;
- :mod:`~dqjax.geometry.quat`, :mod:`~dqjax.geometry.dualquat`: the algebra, exp and log;
- :mod:`~dqjax.geometry.manifold`: exp/log at a base point (left-trivialised tangent spaces).

Each module is re-exported at the top level (``from dqjax import dualquat``).
"""

from . import components, dualquat, manifold, quat, series

__all__ = ["components", "dualquat", "manifold", "quat", "series"]
