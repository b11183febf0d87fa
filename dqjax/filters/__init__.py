"""The filters: one pytree class per method, each owning its settings (static, a ``jit``
cache key), its learnable leaves and their validation.

- :class:`Auto` (the default): the data-only choice of each block's :class:`Loess` (the
  least predicted relative pose error, a block left alone without evidence of a gain);
- :class:`Loess`: robust local regression against time;
- :class:`PCA`, :class:`WPCA`, :class:`IRLS`: the paper's principal-line filters;
- :class:`Kalman`: the paper's constant-velocity baseline;
- the windows of the windowed filters: :class:`Fixed` poses, a learnable :class:`Soft`
  window, or a half-width in :class:`Seconds` (``Loess(window=Seconds(0.3))``; the short
  forms ``window=19``, ``max_window=`` and ``bandwidth=`` build them).

``dqjax.smooth(Q, filt)`` applies one; :func:`make` is the string form
(``make("irls", window=11)``). A filter built with no arguments is the method's default.
``jax.grad`` of a loss of ``smooth(Q, filt)`` with respect to ``filt`` is a filter-shaped
pytree, and ``optax.apply_updates(filt, updates)`` gives the next filter. :func:`save` and
:func:`load` keep a (tuned) filter in a JSON file.
"""

from .aliases import METHODS, make
from .auto import Auto, BlockChoice, Choice
from .base import Filter
from .kalman import Kalman
from .lines import IRLS, PCA, WPCA
from .loess import Loess
from .store import load, save
from .windowed import DEFAULT_WINDOW, SPACES, Windowed
from .windowing import Fixed, Seconds, Soft, Window

__all__ = [
    "Filter",
    "Auto",
    "Choice",
    "BlockChoice",
    "Windowed",
    "PCA",
    "WPCA",
    "IRLS",
    "Loess",
    "Kalman",
    "Window",
    "Fixed",
    "Soft",
    "Seconds",
    "make",
    "save",
    "load",
    "METHODS",
    "SPACES",
    "DEFAULT_WINDOW",
]
