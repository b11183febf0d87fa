"""dqjax: rigid-body poses as unit dual quaternions in JAX, and manifold pose filters."""

from . import dualquat, kalman, manifold, pca, quat, series, windows
from .smooth import smooth

__version__ = "0.1.0"

__all__ = [
    "dualquat",
    "kalman",
    "manifold",
    "pca",
    "quat",
    "series",
    "smooth",
    "windows",
    "__version__",
]
