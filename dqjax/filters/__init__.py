"""The filters: one pytree class per method, each owning its settings (static, a ``jit``
cache key), its learnable leaves and their validation.

- :class:`Loess` (the default): robust local regression against time;
- :class:`PCA`, :class:`WPCA`, :class:`IRLS`: the paper's principal-line filters;
- :class:`Kalman`: the paper's constant-velocity baseline.

``dqjax.smooth(Q, filt)`` applies one; :func:`make` is the string form
(``make("irls", window=11)``). A filter built with no arguments is the method's default.
``jax.grad`` of a loss of ``smooth(Q, filt)`` with respect to ``filt`` is a filter-shaped
pytree, and ``optax.apply_updates(filt, updates)`` gives the next filter.
"""

from .aliases import METHODS, make
from .base import Filter
from .kalman import Kalman
from .lines import IRLS, PCA, WPCA
from .loess import Loess
from .window import DEFAULT_WINDOW, SPACES, Windowed

__all__ = [
    "Filter",
    "Windowed",
    "PCA",
    "WPCA",
    "IRLS",
    "Loess",
    "Kalman",
    "make",
    "METHODS",
    "SPACES",
    "DEFAULT_WINDOW",
]
