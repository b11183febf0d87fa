"""Tools around the filters: trajectory files (:mod:`~dqjax.tools.io`), errors
(:mod:`~dqjax.tools.metrics`) and the paper's synthetic protocol
(:mod:`~dqjax.tools.synthetic`). Re-exported at the top level (``dqjax.io``, ...)."""

from . import io, metrics, synthetic

__all__ = ["io", "metrics", "synthetic"]
