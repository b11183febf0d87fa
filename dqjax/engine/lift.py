"""The tangent-space lift of a block of windows: every neighbour into the left-trivialised
tangent space at its window's centre, a local fit there, and the fitted point back onto the
manifold.

- ``space="dual"``: ``X_k = log(x_i^-1 x_k)`` (6-D, on DH1, :mod:`dqjax.manifold`), back with
  ``x_i exp(p)``;
- ``space="split"`` (H1 x R3): ``quat.log(r_i^-1 r_k)`` and ``t_k - t_i``, two 3-D problems
  fitted side by side, back with ``r_i exp(p_r)`` and ``t_i + p_t``.

The fit itself is the filter's (:class:`LocalFit`); this module only moves coordinates.
"""

from __future__ import annotations

import dataclasses
from typing import Any, NamedTuple, Protocol

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

from ..geometry import components, dualquat, manifold, quat
from . import windows

__all__ = ["Opts", "LocalFit", "Win", "smooth_block", "toward"]


class Opts(NamedTuple):
    """Static description of one call (hashable: part of a ``jit`` cache key)."""

    offs: tuple[int, ...]  # the gathered window's neighbour offsets
    timed: bool = False  # timestamps given
    placed: bool = True  # False: the paper's projection is known to be asked for (placement 0)
    plain_prior: bool = False  # True: the metric is known to be the default D = I (relative)


class LocalFit(Protocol):
    """What a windowed filter provides to the engine (see :mod:`dqjax.filters`)."""

    space: str
    compiler_options: tuple[tuple[str, str | bool], ...]  # dqjax.engine.compiled

    def blend_of(self, dtype: Any) -> Array: ...

    def fit_blocks(
        self, Xr: Array, Xt: Array, tau: Array, m: Array, *, bw: Array | None, opts: Opts
    ) -> tuple[Array, Array]: ...


@dataclasses.dataclass(frozen=True)
class Win:
    """One call's windows, what every fit of the engine takes (a pytree: ``filt``,
    ``weights`` and ``bw`` are its children, ``opts`` is static and part of a compiled
    program's key): the filter, the window's weights ``(W,)`` per offset of ``opts.offs``,
    the kernel half-width ``bw`` (seconds, or samples without timestamps; ``None``: no time
    kernel; ``(2,)``: one per block; ``(B, k)``: one per sequence; ``(n,)`` or ``(2, n)``:
    one per centre, :func:`~dqjax.engine.windows.per_centre`)."""

    filt: LocalFit
    weights: Array
    bw: Array | None
    opts: Opts

    def replace(self, **changes: Any) -> Win:
        return dataclasses.replace(self, **changes)


jax.tree_util.register_dataclass(Win, data_fields=["filt", "weights", "bw"], meta_fields=["opts"])


def _rot_log(rc: tuple, r: tuple) -> tuple:
    return quat.log_c(quat.mul_c(rc, r))


def _difference(t: tuple, u: tuple) -> tuple:
    return tuple(b - a for a, b in zip(t, u, strict=True))


def smooth_block(
    P: Float[Array, "B S 8"],
    Pt: Float[Array, "B S"] | None,
    m: Float[Array, "W L"],
    win: Win,
    *,
    t_centre: Float[Array, "B L"] | None = None,
    blend: Array | None = None,
) -> Float[Array, "B L 8"]:
    """Smooth the centres of a padded block ``P`` ``(B, L + lo + hi, 8)`` (timestamps ``Pt``
    or ``None``); ``m`` ``(W, L)`` is the block's neighbour mask, ``win`` the call's windows
    (:class:`Win`; its half-width one per centre, if not one for all). The filter fits the
    rotation block ``Xr`` and the translation block ``Xt`` (``(W, 3, n)`` each: in
    ``space="dual"`` the two halves of the dual tangent coordinates) and returns the fitted
    tangent points ``(3, n)`` of each; both are scaled by the filter's blend (0: the input,
    1: the fit) before they go back.

    ``m`` may also be ``(W, B, L)``, a mask per window; ``t_centre`` ``(B, L)``: the times
    the fits are evaluated at (the centres' own by default), the coordinates staying at the
    centre poses (:func:`dqjax.smooth` with ``at=``); ``blend`` ``(2,)``: instead of the
    filter's."""
    P = jnp.asarray(P)
    filt, bw, opts = win.filt, win.bw, win.opts
    lo, hi = windows.reach(opts.offs)
    B, L = P.shape[0], P.shape[1] - lo - hi
    W = m.shape[0]
    m = (m if m.ndim == 3 else jnp.broadcast_to(m[:, None, :], (W, B, L))).reshape(W, -1)
    tau = windows.time_offsets(Pt, opts.offs, B, L, dtype=m.dtype, centre=t_centre)
    cs = components.unstack(P)
    blend = filt.blend_of(P.dtype) if blend is None else blend
    if filt.space == "dual":
        x, nbrs = windows.rows(cs, opts.offs, L)
        X = windows.per_neighbour(manifold.log_at_c, x, nbrs)  # (W, 6, n)
        pr, pt = filt.fit_blocks(X[:, :3], X[:, 3:], tau, m, bw=bw, opts=opts)
        p = windows.split_rows(pr, (B, L)) + windows.split_rows(pt, (B, L))
        p = tuple(c * blend[i // 3] for i, c in enumerate(p))
        return components.stack(manifold.exp_at_c(x, p))
    # split: rotation and translation as two 3-D problems
    r, rn = windows.rows(cs[:4], opts.offs, L)
    t, tn = windows.rows(dualquat.translation_c(cs), opts.offs, L)
    rc = quat.conj_c(r)
    A = windows.per_neighbour(_rot_log, rc, rn)
    T = windows.per_neighbour(_difference, t, tn)
    pr, pt = filt.fit_blocks(A, T, tau, m, bw=bw, opts=opts)
    rot = quat.mul_c(r, quat.exp_c(windows.split_rows(pr * blend[0], (B, L))))
    dt = windows.split_rows(pt * blend[1], (B, L))
    tr = tuple(a + b for a, b in zip(t, dt, strict=True))
    return components.stack(dualquat.from_rt_c(rot, tr))


def toward(
    B: Float[Array, "*b 8"], F: Float[Array, "*b 8"], blend: Float[Array, " 2"], space: str
) -> Float[Array, "*b 8"]:
    """Each pose ``B`` moved toward its fit ``F`` by ``blend`` (rotation, translation) in
    the filter's ``space``, as :func:`smooth_block` moves a centre: ``B exp(blend log(B^-1
    F))`` per block of the dual coordinates, or the rotation ``r_B exp(blend_0 log(r_B^-1
    r_F))`` and the translation ``t_B + blend_1 (t_F - t_B)`` apart (``"split"``)."""
    b, f = components.unstack(B), components.unstack(F)
    if space == "dual":
        p = manifold.log_at_c(b, f)
        p = tuple(c * blend[i // 3] for i, c in enumerate(p))
        return components.stack(manifold.exp_at_c(b, p))
    rb = b[:4]
    step = tuple(c * blend[0] for c in _rot_log(quat.conj_c(rb), f[:4]))
    rot = quat.mul_c(rb, quat.exp_c(step))
    tb, tf = dualquat.translation_c(b), dualquat.translation_c(f)
    tr = tuple(x + blend[1] * (y - x) for x, y in zip(tb, tf, strict=True))
    return components.stack(dualquat.from_rt_c(rot, tr))
