"""Tools around the filters: trajectory files (:mod:`~dqjax.tools.io`), errors
(:mod:`~dqjax.tools.metrics`), the paper's synthetic protocol (:mod:`~dqjax.tools.synthetic`)
and figures (:mod:`~dqjax.tools.plot`, matplotlib imported only when a figure is drawn).
Re-exported at the top level (``dqjax.io``, ...)."""

from . import io, metrics, plot, synthetic

__all__ = ["io", "metrics", "plot", "synthetic"]
