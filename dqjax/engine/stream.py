"""Every window of a batch of sequences through :func:`dqjax.engine.lift.smooth_block`: in
one piece (inside the caller's trace), or streamed in blocks of about :data:`CHUNK` windows
through one compiled kernel (concrete input).
"""

from __future__ import annotations

import contextlib
import contextvars
from collections.abc import Iterator
from typing import IO, Any

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from . import windows
from .lift import LocalFit, Opts, smooth_block

__all__ = ["CHUNK", "progress", "run"]

# Windows per block when streaming concrete input: small enough for the working set of
# the kernel (the (19, 6, CHUNK) tangent coordinates and the per-neighbour weights) to stay
# in a core's L2 cache. Measured on the 2-core CPU, window 19, float32: dual IRLS 173k
# poses/s at 2^16, 200-240k at 2^11-2^13; dual PCA 0.86M at 2^16, 1.2M at 2^13.
CHUNK = 1 << 13


def _block(
    P: Array,
    Pt: Array | None,
    b0: Any,
    a0: Any,
    filt: LocalFit,
    weights: Array,
    bw: Array | None,
    n: int,
    gb: int,
    L: int,
    opts: Opts,
) -> Array:
    """One block of a streamed call: trajectories ``b0 .. b0 + gb``, centres ``a0 .. a0 + L``."""
    lo, hi = windows.reach(opts.offs)
    size = L + lo + hi
    blk = jax.lax.dynamic_slice(P, (b0, a0, 0), (gb, size, 8))
    tblk = None if Pt is None else jax.lax.dynamic_slice(Pt, (b0, a0), (gb, size))
    m = windows.mask(n, opts.offs, weights, P.dtype, a0, L)
    return smooth_block(blk, tblk, m, filt, bw, opts)


_PROGRESS: contextvars.ContextVar[tuple[str, IO[str] | None] | None] = contextvars.ContextVar(
    "dqjax_stream_progress", default=None
)


@contextlib.contextmanager
def progress(desc: str = "smoothing", file: IO[str] | None = None) -> Iterator[None]:
    """Within this context a streamed call of more than one block shows a progress bar
    (tqdm, in poses) as its blocks complete; each block is then waited for before the next
    is dispatched. On ``file`` when given, else on stderr and only when stderr is a
    terminal. (The command line's ``smooth`` uses it; ``--quiet`` turns it off.)"""
    token = _PROGRESS.set((desc, file))
    try:
        yield
    finally:
        _PROGRESS.reset(token)


_block_jit = jax.jit(_block, static_argnames=("n", "gb", "L", "opts"))


def run(
    Q: Float[Array, "*batch N 8"],
    t: Float[Array, "*batch N"] | None,
    filt: LocalFit,
    weights: Float[Array, " W"],
    bw: Array | None,
    opts: Opts,
    stream: bool,
) -> Float[Array, "*batch N 8"]:
    """Smooth every window of ``Q`` with the filter ``filt``; ``weights`` ``(W,)`` are the
    window's weights per offset of ``opts.offs``, ``bw`` the kernel half-width."""
    shape = Q.shape
    n = shape[-2]
    lo, hi = windows.reach(opts.offs)
    Qf = Q.reshape(-1, n, 8)
    tf = None if t is None else jnp.broadcast_to(t, shape[:-1]).reshape(-1, n)
    b = Qf.shape[0]
    if not stream:
        m = windows.mask(n, opts.offs, weights, Q.dtype)
        Pt = None if tf is None else windows.pad(tf, lo, hi)
        return smooth_block(windows.pad(Qf, lo, hi), Pt, m, filt, bw, opts).reshape(shape)
    L = min(n, CHUNK)
    gb = min(b, max(1, CHUNK // L))
    nb, na = -(-b // gb), -(-n // L)
    # pad the batch to a multiple of gb and the sequence to a multiple of L (edge values)
    P = windows.pad(Qf, lo, hi, nb * gb - b, na * L - n)
    Pt = None if tf is None else windows.pad(tf, lo, hi, nb * gb - b, na * L - n)
    args = (filt, weights, bw)
    block = lambda i, j: _block_jit(P, Pt, i * gb, j * L, *args, n=n, gb=gb, L=L, opts=opts)
    bar = _PROGRESS.get()
    pb = None
    if bar is not None and nb * na > 1:
        from tqdm.auto import tqdm

        desc, file = bar
        pb = tqdm(
            total=b * n, desc=desc, unit="pose", unit_scale=True, file=file,
            disable=None if file is None else False,
        )  # fmt: skip

    def done(i: int, j: int) -> Array:
        r = block(i, j)
        if pb is not None:  # the bar shows completed blocks
            r.block_until_ready()
            pb.update(min(gb, b - i * gb) * min(L, n - j * L))
        return r

    try:
        out = [jnp.concatenate([done(i, j) for j in range(na)], axis=1) for i in range(nb)]
    finally:
        if pb is not None:
            pb.close()
    return jnp.concatenate(out, axis=0)[:b, :n].reshape(shape)
