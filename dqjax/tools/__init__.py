"""Tools around the filters: trajectory files (:mod:`~dqjax.tools.io`), errors
(:mod:`~dqjax.tools.metrics`), the paper's synthetic protocol (:mod:`~dqjax.tools.synthetic`)
and figures (:mod:`~dqjax.tools.plot`, matplotlib imported only when a figure is drawn).
Re-exported at the top level (``dqjax.io``, ...). :mod:`~dqjax.tools.compilation` (the
persistent compilation cache and faster-compiling XLA flags, for programs that start JAX:
the command line, the tests) is imported by name."""

from . import io, metrics, plot, synthetic

__all__ = ["io", "metrics", "plot", "synthetic"]
