"""The settings of one :func:`dqjax.smooth` call, built once there and passed down to the
filter and the engine as an argument (no hidden state: the same filter may run in two
calls at once, on two threads, with two settings)."""

from __future__ import annotations

from typing import IO, Any, NamedTuple

__all__ = ["Call"]


class Call(NamedTuple):
    """``concrete``: the poses, their timestamps and the filter's leaves are all concrete,
    not traced (the kernels can then be compiled once and the windows run block by block;
    decided once where the call enters, :func:`dqjax.smooth`, with :func:`dqjax.checks.known`);
    ``sharding``: where a traced ``Q`` lies (a ``NamedSharding``, or a ``PartitionSpec`` over
    the mesh of ``jax.set_mesh``; ``None``: from its type, or unknown); ``progress``:
    ``(description, file)`` of a progress bar over the blocks (``file`` ``None``:
    stderr, where it is a terminal), or ``None``;
    ``lengths``: the valid length of each trajectory of a padded batch, its padding filled
    (:mod:`dqjax.engine.ragged`), or ``None``; ``centres``: ``(a0, L)``, only the centres
    ``a0 .. a0 + L`` of each sequence are smoothed (``a0`` traced, ``L`` static: a stream's
    newest, :mod:`dqjax.online`), the result ``(..., L, 8)``, for the windowed filters
    inside a trace; ``None``: every centre. ``lead``: how many samples after its centre a
    window reaches at most (a fixed-lag stream's lag), ``None``: the window's own reach."""

    concrete: bool = True
    sharding: Any = None
    progress: tuple[str, IO[str] | None] | None = None
    lengths: Any = None
    centres: Any = None
    lead: int | None = None
