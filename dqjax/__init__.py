"""dqjax: rigid-body poses as unit dual quaternions in JAX, and manifold pose filters."""

from . import dualquat, io, kalman, manifold, metrics, pca, quat, series, synthetic, tune, windows
from .params import SmootherParams
from .smooth import smooth

__version__ = "0.1.0"

__all__ = [
    "SmootherParams",
    "dualquat",
    "io",
    "metrics",
    "synthetic",
    "tune",
    "kalman",
    "manifold",
    "pca",
    "quat",
    "series",
    "smooth",
    "windows",
    "__version__",
]
