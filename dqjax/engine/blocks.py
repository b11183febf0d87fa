"""Every window of a batch of sequences through :func:`dqjax.engine.lift.smooth_block`, in
blocks of about :data:`CHUNK` windows with their halo, so that the working set stays in
cache and the memory of a long sequence is bounded: run one block at a time through
one compiled kernel (concrete input), or, inside the caller's trace (``jit``, ``vmap``,
``grad``), the same blocks through :func:`jax.lax.map`, each checkpointed for the gradient.
A batch that fits one block is one piece.
"""

from __future__ import annotations

import functools
from typing import IO, Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from ..checks import device_array
from . import compiled, ragged, windows
from .lift import Win, smooth_block

__all__ = ["CHUNK", "bucket", "layout", "map_blocks", "run"]

CHUNK = 1 << 13
"""Windows per block when streaming concrete input: small enough for the kernel's working
set (the ``(19, 6, CHUNK)`` tangent coordinates and the per-neighbour weights) to stay in a
core's L2 cache (the measurements: ``benchmarks/README.md``)."""

TRACED = 1 << 12
"""Windows per block inside a trace (:func:`traced_layout`): a gradient holds a block's
intermediates for its backward pass (with blocks of :data:`CHUNK` windows its cost per
pose at 16,000 and 64,000 poses was 2.5-3 times that at 1,000); inside the caller's ``jit``
a loop's body runs on one thread, and its fusions use a second core only when they are
large: blocks of 4,096 ran ``PCA(19)``, ``IRLS(19)`` and ``Loess()`` 1.1-1.6 times as fast
as blocks of 2,048, their gradient no slower (``benchmarks/README.md``, issue 57)."""


def _block(
    blk: Array, tblk: Array | None, win: Win, *, a0: Any, n: Any, rows: Array | None, L: int
) -> Array:
    """One block of a call: the padded poses ``blk`` ``(gb, L + lo + hi, 8)`` (and
    timestamps) of the centres ``a0 .. a0 + L`` of sequences of ``n`` poses (``rows``
    ``(gb,)``: the valid length of each, :mod:`dqjax.engine.ragged`). ``a0`` and ``n`` are
    traced and the block is sliced by the caller, so that one compiled kernel serves every
    block, batch size and sequence length with the same block shape."""
    m = windows.mask(n, win.opts.offs, win.weights, blk.dtype, start=a0, length=L, rows=rows)
    return smooth_block(blk, tblk, m, win.replace(bw=windows.per_centre(win.bw, L)))


def per_sequence(bw: Any, lengths: Any, *, b: int, rows: int, n: int, xp: Any) -> tuple[Any, Any]:
    """The kernel half-width of each of ``b`` sequences ``(rows, k)`` where it is one per
    sequence (else as it is) and their valid lengths ``(rows,)`` (or ``None``), the batch
    padded to ``rows``: a padded row is a whole sequence of ``n`` poses with the last
    one's half-width."""
    if bw is not None and jnp.ndim(bw) >= 2:
        bw = jnp.reshape(jnp.asarray(bw), (b, -1))
        bw = jnp.concatenate([bw, jnp.repeat(bw[-1:], rows - b, axis=0)])
    if lengths is not None:
        r = xp.asarray(ragged.row_lengths(lengths, b), np.int32)
        lengths = xp.concatenate([r, xp.full(rows - b, n, np.int32)])
    return bw, lengths


def bucket(n: int) -> int:
    """The block length of a concrete sequence of ``n`` poses: the next power of two (at
    least 32) up to 1,024, then the next multiple of 1,024, at most :data:`CHUNK`. The
    kernel is compiled per block length, not per sequence length, so sequences of nearby
    lengths share one compilation (the padding costs at most as much again below 1,024
    poses, at most half as much again above)."""
    if n <= 1024:
        L = max(32, 1 << (max(n, 1) - 1).bit_length())
    else:
        L = -(-n // 1024) * 1024
    return min(L, CHUNK)


def layout(n: int, b: int = 1) -> tuple[int, int]:
    """The blocks of ``b`` concrete sequences of ``n`` poses: ``(L, gb)``, centres per block
    along the sequence (:func:`bucket` of an equal share of the sequence, so that 10,000
    poses are two blocks of 5,120, not of 8,192) and sequences per block (an equal share
    of the batch, so that 9 sequences of 1,000 are two blocks of 5, not of 8)."""
    return _per_block(bucket(-(-n // -(-n // CHUNK))), b, CHUNK)


def traced_layout(n: int, b: int = 1) -> tuple[int, int]:
    """The blocks of ``b`` sequences of ``n`` poses inside a trace: ``(L, gb)`` as
    :func:`layout` gives, of at most about :data:`TRACED` windows each, their length an
    equal share of the sequence rounded up to a multiple of 32 (the caller's shapes are
    fixed: no power-of-two buckets, whose padding a trace would pay for each call)."""
    share = -(-n // -(-n // TRACED))
    return _per_block(32 * -(-share // 32), b, TRACED)


def _per_block(L: int, b: int, cap: int) -> tuple[int, int]:
    """``(L, gb)``: blocks of ``L`` centres, each of ``gb`` of the ``b`` sequences (an equal
    share of the batch, at most ``cap // L`` and at least one)."""
    most = max(1, cap // L)
    return L, -(-b // -(-b // most))


def map_blocks(
    P: Array,
    Pt: Array | None,
    win: Win,
    *,
    n: Any,
    L: int,
    gb: int,
    start: Any = 0,
    rows: Array | None = None,
) -> Array:
    """Inside a trace: the blocks of the padded ``P`` ``(nb * gb, na * L + lo + hi, 8)``
    (and timestamps ``Pt``), each with its halo, gathered into one stacked array and smoothed
    one after the other by :func:`jax.lax.map` over the same :func:`_block` as the eager
    path, so that a long sequence under ``jit`` keeps the block's working set in cache.
    Each block is checkpointed (:func:`jax.checkpoint`): a gradient keeps only the blocks'
    inputs and recomputes one block's forward pass at a time, so its memory grows with the
    sequence as the forward pass's does. ``win``: the call's windows; ``P``'s first
    centre is the sequence's pose ``start`` (a shard of a longer sequence of ``n`` poses,
    :mod:`dqjax.engine.sharded`; both may be traced); ``rows`` ``(nb * gb,)``: each
    sequence's valid length (or ``None``). Returns ``(nb * gb, na * L, 8)``."""
    lo, hi = windows.reach(win.opts.offs)
    size = L + lo + hi
    nb, na = P.shape[0] // gb, (P.shape[1] - lo - hi) // L

    def blocks(x: Array) -> Array:  # (nb * gb, S, ...) -> (nb * na, gb, size, ...)
        y = overlapping(x, L, size)  # (nb * gb, na, size, ...)
        y = y.reshape((nb, gb, na, size) + x.shape[2:])
        return jnp.swapaxes(y, 1, 2).reshape((nb * na, gb, size) + x.shape[2:])

    a0 = start + jnp.asarray(np.tile(L * np.arange(na), nb), jnp.int32)
    length = jnp.asarray(n, jnp.int32)

    bw = win.bw
    per_row = bw is not None and jnp.ndim(bw) == 2  # (nb * gb, k): per sequence

    @functools.partial(jax.checkpoint, prevent_cse=False)
    def one(x: tuple) -> Array:
        blk, tblk, a, r, h = x
        w = win.replace(bw=h) if per_row else win
        return _block(blk, tblk, w, a0=a, n=length, rows=r, L=L)

    r = None
    if rows is not None:  # (nb * gb,) -> (nb * na, gb), the rows of each block
        r = jnp.repeat(jnp.asarray(rows, jnp.int32).reshape(nb, 1, gb), na, axis=1)
        r = r.reshape(nb * na, gb)
    h = None
    if per_row:  # (nb * gb, k) -> (nb * na, gb, k)
        h = jnp.repeat(jnp.asarray(bw).reshape(nb, 1, gb, -1), na, axis=1)
        h = h.reshape(nb * na, gb, -1)
    xs = (blocks(P), None if Pt is None else blocks(Pt), a0, r, h)
    out = jax.lax.map(one, xs)  # (nb * na, gb, L, 8)
    out = jnp.swapaxes(out.reshape(nb, na, gb, L, 8), 1, 2)
    return out.reshape(nb * gb, na * L, 8)


def overlapping(x: Array, L: int, size: int) -> Array:
    """The blocks ``x[:, j L : j L + size]`` of ``x`` ``(B, na L + size - L, ...)`` side by
    side, ``(B, na, size, ...)``, made of reshaped slices (no gather): the transpose of a
    gather is a scatter-add, which on CPU made a gradient's cost per pose grow with the
    sequence (three times as much at 16,000 poses as at 1,000)."""
    na = (x.shape[1] - size) // L + 1
    k = -(-size // L)  # the blocks' rows of L that each block spans
    tail = [(0, 0)] * x.ndim
    tail[1] = (0, (na + k - 1) * L - x.shape[1])
    y = jnp.pad(x, tail)
    rows = (x.shape[0], na, L) + x.shape[2:]
    parts = [y[:, i * L : (i + na) * L].reshape(rows) for i in range(k)]
    return jnp.concatenate(parts, axis=2)[:, :, :size]


def run(
    Q: Float[Array, "*batch N 8"],
    t: Float[Array, "*batch N"] | None,
    win: Win,
    *,
    concrete: bool,
    progress: tuple[str, IO[str] | None] | None = None,
    lengths: Any = None,
) -> Float[Array, "*batch N 8"]:
    """Smooth every window of ``Q`` with the call's windows ``win`` (:class:`Win`): run
    through one compiled kernel block by block where ``concrete``, else traced. A concrete
    call of more than one block with ``progress`` ``(description, file)`` shows a progress
    bar (tqdm, in poses) as its blocks complete, each block then waited for before the next
    is dispatched; on ``file``, else on stderr where it is a terminal. ``lengths``
    ``batch``: the valid length of each sequence of a padded batch whose padding is filled
    (:mod:`dqjax.engine.ragged`), or ``None``."""
    shape = Q.shape
    n = shape[-2]
    lo, hi = windows.reach(win.opts.offs)
    # concrete input on the host (CPU) is staged in NumPy: the padding, the blocks' slices
    # and the result's assembly then cost no small compilations of their own
    host = concrete and _on_host(Q)
    xp = np if host else jnp
    Qf = xp.asarray(Q).reshape(-1, n, 8)
    # on the host the times keep their precision until each block's own offsets are taken
    tt = None if t is None else (xp.asarray(t) if host else jnp.asarray(t, Q.dtype))
    tf = None if tt is None else xp.broadcast_to(tt, shape[:-1]).reshape(-1, n)
    b = Qf.shape[0]
    if not concrete:  # traced: one compiled core (module doc), blocks or one piece
        L, gb = traced_layout(n, b)
        core = compiled.jit(_traced, (), ("L", "gb"))
        return core(Qf, tf, win, lengths, L=L, gb=gb).reshape(shape)
    L, gb = layout(n, b)
    nb, na = -(-b // gb), -(-n // L)
    # pad the batch to a multiple of gb and the sequence to a multiple of L (edge values)
    P = windows.pad(Qf, lo, hi, nb * gb - b, na * L - n)
    Pt = None if tf is None else windows.pad(tf, lo, hi, nb * gb - b, na * L - n)
    bw, rows = per_sequence(win.bw, lengths, b=b, rows=nb * gb, n=n, xp=xp)
    kernel = compiled.jit(_block, win.filt.compiler_options, ("L",))
    length, lens, size = np.int32(n), rows, L + lo + hi

    def block(i: int, j: int) -> Array:
        rows, cols = slice(i * gb, (i + 1) * gb), slice(j * L, j * L + size)
        tblk = None
        if Pt is not None:
            # timestamps from the block's first centre, taken in their own precision
            # before the kernel's dtype (the fits see time differences only): float32
            # offsets from a long sequence's start would round (1e-3 s at 10,000 s)
            tblk = Pt[rows, cols]
            tblk = (tblk - tblk[:, lo : lo + 1]).astype(P.dtype)
        r = None if lens is None else lens[rows]
        h = bw[rows] if bw is not None and jnp.ndim(bw) == 2 else bw
        w = win.replace(bw=h)
        return kernel(P[rows, cols], tblk, w, a0=np.int32(j * L), n=length, rows=r, L=L)

    pb = _bar(b * n, progress) if nb * na > 1 else None
    return _assemble(block, (nb, na, gb, L), shape, host=host, dtype=P.dtype, bar=pb)


def _assemble(
    block: Any, grid: tuple[int, int, int, int], shape: tuple[int, ...], *, host: bool,
    dtype: Any, bar: Any,
) -> Array:  # fmt: skip
    """The results of the blocks ``block(i, j)`` (``grid``: ``nb`` by ``na`` blocks of
    ``gb`` sequences and ``L`` centres) as the poses of ``shape`` ``(*batch, n, 8)``, the
    blocks dispatched in turn; ``bar`` (or ``None``) shows each one as it completes (then
    waited for). On the ``host`` each block is copied into the result as the next one runs,
    so that at most two blocks' buffers are held beside it; else the blocks are joined on
    their device."""
    nb, na, gb, L = grid
    n = shape[-2]
    b = int(np.prod(shape[:-2], dtype=np.int64))

    def done(i: int, j: int) -> Array:
        r = block(i, j)
        if bar is not None:  # the bar shows completed blocks
            r.block_until_ready()
            bar.update(min(gb, b - i * gb) * min(L, n - j * L))
        return r

    if not host:
        try:
            parts = [[done(i, j) for j in range(na)] for i in range(nb)]
        finally:
            if bar is not None:
                bar.close()
        out = jnp.concatenate([jnp.concatenate(row, axis=1) for row in parts], axis=0)
        return out[:b, :n].reshape(shape)
    res = np.empty((b, n, 8), dtype)
    pending: list[tuple[int, int, Array]] = []

    def land(i: int, j: int, r: Array) -> None:
        bi, aj = min(gb, b - i * gb), min(L, n - j * L)
        res[i * gb : i * gb + bi, j * L : j * L + aj] = np.asarray(r)[:bi, :aj]

    try:
        for i in range(nb):
            for j in range(na):
                pending.append((i, j, done(i, j)))
                if len(pending) > 1:
                    land(*pending.pop(0))
        for p in pending:
            land(*p)
    finally:
        if bar is not None:
            bar.close()
    return device_array(res.reshape(shape))


def _traced(Qf: Array, tf: Array | None, win: Win, lengths: Any, *, L: int, gb: int) -> Array:
    """:func:`run` of the sequences ``Qf`` ``(b, n, 8)`` inside a trace (one jitted function:
    under ``grad`` or ``vmap`` outside ``jit`` its forward and backward passes are each one
    compiled program, not one per operation; inside the caller's ``jit`` it is inlined).
    One block's worth in one piece (the blocks' rounding would pad 5 sequences of 1,357
    poses to 12,288), else blocks of ``(gb, L)`` centres through :func:`map_blocks`."""
    b, n = Qf.shape[:2]
    nb, na = -(-b // gb), -(-n // L)
    if nb * na == 1 or b * n <= TRACED:
        return _one_piece(Qf, tf, win, lengths)
    lo, hi = windows.reach(win.opts.offs)
    P = windows.pad(Qf, lo, hi, nb * gb - b, na * L - n)
    Pt = None if tf is None else windows.pad(tf, lo, hi, nb * gb - b, na * L - n)
    bw, rows = per_sequence(win.bw, lengths, b=b, rows=nb * gb, n=n, xp=jnp)
    out = map_blocks(P, Pt, win.replace(bw=bw), n=n, L=L, gb=gb, rows=rows)
    return out[:b, :n]


def _one_piece(Qf: Array, tf: Array | None, win: Win, lengths: Any) -> Array:
    """:func:`run` of the sequences ``Qf`` ``(b, n, 8)`` inside a trace, in one piece."""
    b, n = Qf.shape[:2]
    lo, hi = windows.reach(win.opts.offs)
    bw, rows = per_sequence(win.bw, lengths, b=b, rows=b, n=n, xp=jnp)
    m = windows.mask(n, win.opts.offs, win.weights, Qf.dtype, rows=rows)
    Pt = None if tf is None else windows.pad(tf, lo, hi)
    w = win.replace(bw=windows.per_centre(bw, n))
    return smooth_block(windows.pad(Qf, lo, hi), Pt, m, w)


def some(
    Q: Float[Array, "*batch N 8"],
    t: Float[Array, "*batch N"] | None,
    win: Win,
    *,
    lengths: Any,
    a0: Any,
    L: int,
) -> Float[Array, "*batch L 8"]:
    """:func:`run` of the centres ``a0 .. a0 + L`` of each sequence only (``a0`` traced),
    inside a trace: their block sliced out of the padded sequences, one kernel call (a
    stream's newest poses, :mod:`dqjax.online`)."""
    n = Q.shape[-2]
    Qf = jnp.asarray(Q).reshape(-1, n, 8)
    b = Qf.shape[0]
    tf = None if t is None else jnp.broadcast_to(jnp.asarray(t, Q.dtype), Q.shape[:-1])
    tf = None if tf is None else tf.reshape(-1, n)
    lo, hi = windows.reach(win.opts.offs)
    bw, rows = per_sequence(win.bw, lengths, b=b, rows=b, n=n, xp=jnp)
    cut = lambda x: jax.lax.dynamic_slice_in_dim(windows.pad(x, lo, hi), a0, L + lo + hi, 1)
    tblk = None if tf is None else cut(tf)
    out = _block(cut(Qf), tblk, win.replace(bw=bw), a0=a0, n=n, rows=rows, L=L)
    return out.reshape(Q.shape[:-2] + (L, 8))


def _bar(total: int, bar: tuple[str, IO[str] | None] | None) -> Any:
    """The progress bar ``(description, file)`` over ``total`` poses, or ``None``."""
    if bar is None:
        return None
    from tqdm.auto import tqdm

    desc, file = bar
    return tqdm(total=total, desc=desc, unit="pose", unit_scale=True, file=file,
                disable=None if file is None else False)  # fmt: skip


def _on_host(x: Any) -> bool:
    """Whether ``x`` is a NumPy array or a JAX array on CPU devices only."""
    devices = getattr(x, "devices", None)
    return devices is None or all(d.platform == "cpu" for d in devices())
