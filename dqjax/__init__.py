"""dqjax: rigid-body poses as unit dual quaternions in JAX, and manifold pose filters.

Layers, each importing only the ones before it (``tests/test_layers.py`` keeps it so):

- ``dqjax.geometry`` (``quat``, ``dualquat``, ``series``, ``manifold``, ``align``): the
  algebra, and matching and aligning two trajectories;
- ``dqjax.tools`` (``io``, ``metrics``, ``consistency``, ``samples``, ``synthetic``,
  ``plot``): files, errors, how well a covariance holds, and figures, in NumPy;
- ``dqjax.engine``: windows, the tangent-space lift, streaming;
- ``dqjax.fits``: principal lines, loess, the Kalman baseline;
- ``dqjax.filters`` and :func:`dqjax.smooth`: the filters as objects, and the entry point;
  ``dqjax.online``: a fixed-lag stream;
- ``dqjax.tune``: learning a filter from ground truth (optax);
- the command line.

Every name below is imported on first use (:mod:`dqjax._lazy`): ``import dqjax`` starts no
compiler and imports JAX only when a JAX computation is asked for.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._lazy import attach

__version__ = "0.1.0"
"""The package's version."""

_NAMES = {
    "components": ".geometry.components",
    "dualquat": ".geometry.dualquat",
    "manifold": ".geometry.manifold",
    "quat": ".geometry.quat",
    "series": ".geometry.series",
    "engine": ".engine",
    "filters": ".filters",
    "fits": ".fits",
    "geometry": ".geometry",
    "tools": ".tools",
    "tune": ".tune",
    "io": ".tools.io",
    "metrics": ".tools.metrics",
    "consistency": ".tools.consistency",
    "plot": ".tools.plot",
    "samples": ".tools.samples",
    "synthetic": ".tools.synthetic",
    "smooth": ".smoothing:smooth",
    "smooth_many": ".fleet:smooth_many",
    "online": ".online",
    "use_cache": ".tools.compilation:use_cache",
}
__getattr__, __dir__ = attach(__name__, _NAMES)
__all__ = [
    "components",
    "consistency",
    "dualquat",
    "engine",
    "filters",
    "fits",
    "geometry",
    "io",
    "manifold",
    "metrics",
    "online",
    "plot",
    "quat",
    "samples",
    "series",
    "smooth",
    "smooth_many",
    "synthetic",
    "tools",
    "tune",
    "use_cache",
    "__version__",
]

if TYPE_CHECKING:
    from . import engine, filters, fits, geometry, online, tools, tune
    from .fleet import smooth_many
    from .geometry import components, dualquat, manifold, quat, series
    from .smoothing import smooth
    from .tools import consistency, io, metrics, plot, samples, synthetic
    from .tools.compilation import use_cache
