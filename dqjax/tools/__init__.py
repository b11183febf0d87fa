"""Tools around the filters: trajectory files (:mod:`~dqjax.tools.io`), errors
(:mod:`~dqjax.tools.metrics`, NumPy), how well a covariance holds
(:mod:`~dqjax.tools.consistency`, the NEES), the paper's synthetic protocol
(:mod:`~dqjax.tools.synthetic`), a real sample shipped with the package
(:mod:`~dqjax.tools.samples`) and figures (:mod:`~dqjax.tools.plot`, matplotlib imported
only when a figure is drawn). Re-exported at the top level (``dqjax.io``, ...) and imported
on first use. :mod:`~dqjax.tools.compilation` (the persistent compilation cache and
faster-compiling XLA flags, for programs that start JAX: the command line, the tests) is
imported by name."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._lazy import attach

_NAMES = {
    m: f".{m}"
    for m in ("consistency", "io", "metrics", "plot", "samples", "synthetic", "compilation")
}
__getattr__, __dir__ = attach(__name__, _NAMES)
__all__ = ["compilation", "consistency", "io", "metrics", "plot", "samples", "synthetic"]

if TYPE_CHECKING:
    from . import compilation, consistency, io, metrics, plot, samples, synthetic
