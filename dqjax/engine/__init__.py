"""The window engine: gathers every window of every sequence at once, lifts it into the
tangent space at its centre, hands it to a filter's local fit, and maps the result back.

- :mod:`~dqjax.engine.call`: the settings of one call, passed down as an argument;
- :mod:`~dqjax.engine.data`: the checks of the poses and timestamps every entry point makes;
- :mod:`~dqjax.engine.windows`: offsets, masks, gathered rows, time offsets;
- :mod:`~dqjax.engine.lift`: the dual / split tangent-space lift of a block of windows;
- :mod:`~dqjax.engine.blocks`: blocks of windows with their halo, run one by one through one
  compiled kernel for concrete input, through ``lax.map`` inside a trace;
- :mod:`~dqjax.engine.ragged`: padded batches of trajectories of different lengths;
- :mod:`~dqjax.engine.sharded`: an input sharded over devices, smoothed where it lies
  (``shard_map``, halos by ``ppermute``);
- :mod:`~dqjax.engine.compiled`: how those kernels are compiled (a filter's XLA options).
"""

from . import blocks, call, compiled, data, lift, ragged, sharded, windows

__all__ = ["blocks", "call", "compiled", "data", "lift", "ragged", "sharded", "windows"]
