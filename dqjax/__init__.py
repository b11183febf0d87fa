"""dqjax: rigid-body poses as unit dual quaternions in JAX, and manifold pose filters.

Layers, each importing only the ones above it:

- ``dqjax.geometry`` (``quat``, ``dualquat``, ``series``, ``manifold``): the algebra;
- ``dqjax.engine``: windows, the tangent-space lift, streaming;
- ``dqjax.fits``: principal lines, loess, the Kalman baseline;
- ``dqjax.filters`` and :func:`dqjax.smooth`: the filters as objects, and the entry point;
- ``dqjax.tune``: learning a filter from ground truth (optax);
- ``dqjax.tools`` (``io``, ``metrics``, ``synthetic``, ``plot``) and the command line.
"""

from . import engine, filters, fits, geometry, tools, tune
from .geometry import components, dualquat, manifold, quat, series
from .smoothing import smooth
from .tools import io, metrics, plot, synthetic

__version__ = "0.1.0"

__all__ = [
    "components",
    "dualquat",
    "engine",
    "filters",
    "fits",
    "geometry",
    "io",
    "manifold",
    "metrics",
    "plot",
    "quat",
    "series",
    "smooth",
    "synthetic",
    "tools",
    "tune",
    "__version__",
]
