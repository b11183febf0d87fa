"""The data-only choice of each block's bandwidth (:class:`Auto`, the default filter).

No ground truth is needed. For each trajectory and each block (rotation, translation):

1. Leave-one-out cross-validation of :class:`~dqjax.filters.Loess` (degree 2, split space):
   every pose is predicted from its neighbours alone, at each kernel half-width of a grid
   (``halfwidths`` times the median time step, plus one step), and the prediction error of
   the block is measured pose by pose (rotation angle in radians, translation distance in
   length units). The score of a half-width is the mean squared error over the poses, the
   largest ``trim`` fraction left out (outliers predict badly at every half-width).
2. The evidence of noise: the best half-width must predict better than the narrowest by at
   least 1 %; otherwise averaging shows no benefit and the block is left as it is (an
   exactly sampled motion, for one). A stricter test (twice the paired standard error of
   the difference) would leave the translation of the EuRoC VIO estimates alone, where its
   3-8 % gain is real: smoothing it lowers the one-frame RPE by a quarter. With evidence,
   the one-standard-error rule: the widest half-width whose score is within one standard
   error (of the mean) of the best score.
3. A rotation whose apparent noise (the RMS leave-one-out error at the best half-width) is
   below ``rotation_floor`` is left as it is. Data alone cannot tell white noise from true
   motion at the sampling rate: the rotation of a visual-inertial estimate follows the IMU
   (0.03 degrees per frame on EuRoC), and what looks like noise there is true motion that
   smoothing removes (EuRoC: several times worse rotation RPE at any bandwidth). The floor
   (default 0.25 degrees, an order of magnitude above such estimators' frame-to-frame
   precision) is the prior that keeps it. A translation floor has units and is ``None``
   (off) unless given.

The output is :meth:`Loess.run` with the chosen bandwidths and a blend of ``0`` (left alone)
or ``1`` (smoothed) per block; :meth:`Auto.choose` returns the choice and its evidence, and
``Auto`` as a filter applies it. The choice needs concrete data: it cannot run inside
``jit``/``grad``/``vmap`` (choose first, then trace the chosen :class:`Loess`).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from ..checks import is_concrete
from ..engine import compiled, sharded, stream
from ..engine.data import prepare
from ..geometry import dualquat
from . import choice as evidence
from .base import Filter
from .choice import BlockChoice, Choice
from .loess import Loess
from .window import median_step

__all__ = ["Auto", "Choice", "BlockChoice", "HALFWIDTHS", "ROTATION_FLOOR"]

HALFWIDTHS = (1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0)
ROTATION_FLOOR = math.radians(0.25)


def _assemble(rot: Array, trans: Array) -> Array:
    """Poses ``(N, 8)`` with the rotation of ``rot`` and the translation of ``trans``."""
    return dualquat.from_rt(rot[:, :4], dualquat.translation(trans))


# Poses (trajectories times candidates) per group of short trajectories chosen together.
GROUP_POSES = 1 << 20


def _sq_errors(fit: Array, Q: Array) -> list[np.ndarray]:
    """The squared errors ``(..., N)`` of the fits against ``Q`` per block (rotation angle,
    translation distance), float64, in one compiled call."""
    return [
        np.asarray(e, np.float64) ** 2
        for e in jax.device_get(compiled.jit(dualquat.distance)(fit, Q))
    ]


def _padded(n: int, rows: int, like: int) -> int:
    """The smallest row count ``>= rows`` whose streamed blocks (of ``n`` poses) hold as
    many trajectories as those of ``like`` rows, so that one compiled kernel serves both;
    ``like`` itself where none below it does."""
    gb = stream.layout(n, like)[1]
    for size in range(-(-rows // gb) * gb, like, gb):
        if stream.layout(n, size)[1] == gb:
            return size
    return like


class Auto(Filter):
    """The data-only choice of each block's bandwidth (module doc); the default filter of
    :func:`dqjax.smooth`.

    Args:
      halfwidths: the grid, in median time steps (the kernel half-width is ``h + 1``
        steps).
      degree: of the local polynomial (default 2).
      rotation_floor: radians; a rotation with less apparent noise is left alone (default
        0.25 degrees); ``0`` turns it off.
      translation_floor: length units, or ``None`` (default: off).
      trim: the fraction of the largest errors left out of each score (default 0.05).

    The fit is in the split space (rotation and translation fitted apart, so each block
    takes its own bandwidth).
    """

    _static = ("halfwidths", "degree", "rotation_floor", "translation_floor", "trim")
    _leaves = ()

    def __init__(
        self,
        halfwidths: tuple[float, ...] = HALFWIDTHS,
        *,
        degree: int = 2,
        rotation_floor: float = ROTATION_FLOOR,
        translation_floor: float | None = None,
        trim: float = 0.05,
    ) -> None:
        hw = tuple(float(h) for h in halfwidths)
        if len(hw) < 2 or any(not h > 0 for h in hw) or list(hw) != sorted(set(hw)):
            raise ValueError(
                "Auto: halfwidths must be at least two increasing positive numbers, got "
                f"{halfwidths!r}"
            )
        for name, v in (
            ("rotation_floor", rotation_floor),
            ("translation_floor", translation_floor),
        ):
            if v is not None and not (np.isfinite(v) and v >= 0):
                raise ValueError(f"Auto: {name} must be a non-negative number, got {v!r}")
        if not 0 <= trim < 0.5:
            raise ValueError(f"Auto: trim must be within [0, 0.5), got {trim!r}")
        Loess(3, degree=degree)  # validates the degree
        self._set(
            halfwidths=hw,
            degree=int(degree),
            rotation_floor=float(rotation_floor),
            translation_floor=None if translation_floor is None else float(translation_floor),
            trim=float(trim),
        )

    def choose(
        self,
        Q: ArrayLike,
        timestamps: ArrayLike | None = None,
        *,
        normalize: bool = False,
    ) -> Choice | list[Choice]:
        """The choice for poses ``Q`` ``(N, 8)`` (one :class:`Choice`) or ``(..., N, 8)``
        (a list, one per trajectory in row-major order), timestamps ``(..., N)`` seconds."""
        Qc, t, concrete = prepare(Q, timestamps, normalize, func="Auto.choose")
        if not concrete or (t is not None and not is_concrete(t)):
            raise ValueError("Auto.choose: needs concrete poses and timestamps (not traced)")
        out = [c for c, _ in self._choices(Qc, t)]
        return out[0] if Qc.ndim == 2 else out

    def choose_and_smooth(
        self, Q: ArrayLike, timestamps: ArrayLike | None = None, *, normalize: bool = False
    ) -> tuple[Array, Choice | list[Choice]]:
        """The smoothed poses and :meth:`choose`'s result, from one pass over the data (what
        ``dqjax.smooth(Q, Auto(), timestamps=t)`` returns, and the choice it made)."""
        Qc, t, concrete = prepare(Q, timestamps, normalize, func="Auto.choose_and_smooth")
        if not concrete or (t is not None and not is_concrete(t)):
            raise ValueError("Auto.choose_and_smooth: needs concrete poses and timestamps")
        both = self._choices(Qc, t)
        out = jnp.stack([o for _, o in both]).reshape(Qc.shape)
        cs = [c for c, _ in both]
        return out, (cs[0] if Qc.ndim == 2 else cs)

    def _choices(self, Q: Array, t: Array | None) -> list[tuple[Choice, Array]]:
        """The choice and the smoothed poses of each trajectory of ``Q`` ``(..., N, 8)``.

        Short sequences (several trajectories' candidates to a streamed block) are chosen
        in groups (:meth:`_group`: every trajectory's candidates in one call, then the
        chosen fits in one more); a long or sharded one alone (:meth:`_one`)."""
        n = Q.shape[-2]
        Qf = Q.reshape(-1, n, 8)
        tf = None if t is None else np.broadcast_to(np.asarray(t), Q.shape[:-1]).reshape(-1, n)
        B = Qf.shape[0]
        K = len(self._grid(n)[1])
        if sharded.spec_of(Q) is not None or stream.layout(n, K)[1] == 1:
            return [self._one(Qf[b], None if tf is None else tf[b]) for b in range(B)]
        Qn = np.asarray(jax.device_get(Qf))
        size = max(1, GROUP_POSES // (K * n))  # trajectories per group
        out: list[tuple[Choice, Array]] = []
        for g in range(0, B, size):
            out += self._group(Qn[g : g + size], None if tf is None else tf[g : g + size])
        return out

    def _grid(self, n: int) -> tuple[int, list[float]]:
        """The gathered window and the half-widths (in steps) that fit in it, for ``n``
        poses."""
        reach = int(math.ceil(self.halfwidths[-1] + 1))
        win = min(2 * reach + 1, n if n % 2 else n - 1)
        hw = [h for h in self.halfwidths if h + 1 <= max((win - 1) / 2, self.halfwidths[0] + 1)]
        if win < 7 or len(hw) < 2:
            raise ValueError(f"Auto: N = {n} poses are too few to choose a bandwidth (need 7)")
        return win, hw

    @property
    def _floors(self) -> tuple[float | None, float | None]:
        return (self.rotation_floor, self.translation_floor)

    def _base(self, n: int, bandwidth: float, dtype: Any) -> Loess:
        return Loess(
            3,
            degree=self.degree,
            space="split",
            bandwidth=bandwidth,
            max_window=self._grid(n)[0],
            dtype=dtype,
        )

    def _finish(
        self, base: Loess, Q: Array, fits: dict[int, Array], blocks: list, rows: list, step: float
    ) -> tuple[Choice, Array]:
        """The choice and the output of one trajectory from its chosen fits ``fits`` (by
        row)."""
        rot = fits[rows[0]] if blocks[0].smoothed else Q
        out = compiled.jit(_assemble)(rot, fits[rows[1]] if blocks[1].smoothed else Q)
        filt = base.replace(
            bandwidth=np.asarray([blocks[0].bandwidth, blocks[1].bandwidth], Q.dtype),
            blend=np.asarray([float(blocks[0].smoothed), float(blocks[1].smoothed)], Q.dtype),
        )
        return Choice(filt, blocks[0], blocks[1], step), out

    def _group(self, Q: np.ndarray, t: np.ndarray | None) -> list[tuple[Choice, Array]]:
        """The choices of ``G`` short trajectories ``Q`` ``(G, N, 8)``: the leave-one-out
        fits of every trajectory at every half-width in one streamed call, then only the
        chosen fits (at most two a trajectory) in one more, their rows padded so that the
        same compiled kernel serves both.

        One base bandwidth serves every trajectory and half-width: the first trajectory's
        narrowest, ``b_0``; candidate ``k`` of trajectory ``g`` (half-width ``b_gk``) is
        ``b_0`` on the times ``t_g * b_0 / b_gk`` (the kernel sees ``tau / bandwidth``, and
        the local polynomial is free of the time unit), the times of :meth:`_one` for the
        first trajectory and any of the same step."""
        G, n = Q.shape[:2]
        _, hw = self._grid(n)
        K = len(hw)
        steps = [
            1.0 if t is None else float(median_step(np.asarray(t[g], np.float64))) for g in range(G)
        ]
        bws = [np.asarray([(h + 1) * steps[g] for h in hw]) for g in range(G)]
        bw0 = float(bws[0][0])
        base = self._base(n, bw0, Q.dtype)
        tt = np.arange(n, dtype=np.float64) if t is None else np.asarray(t, np.float64)
        rows_t = [
            (tt if t is None else tt[g]) * (bw0 / bws[g][k]) for g in range(G) for k in range(K)
        ]
        tk = np.stack(rows_t)  # (G * K, N), float64 (the blocks take their own offsets)
        Qk = np.repeat(Q, K, axis=0)  # (G * K, N, 8)
        errs = _sq_errors(base.run(Qk, tk, True, centre=0.0), Qk)
        picks, chosen = [], set()
        for g in range(G):
            sc, ses = evidence.scores([e[g * K : (g + 1) * K] for e in errs], self.trim)
            blocks, rows = evidence.decide(sc, ses, bws[g], self._floors)
            picks.append((blocks, rows))
            chosen |= {g * K + k for k, bl in zip(rows, blocks, strict=True) if bl.smoothed}
        fits = self._full_fits(base, Qk, tk, sorted(chosen))
        out = []
        for g, (blocks, rows) in enumerate(picks):
            mine = {k: fits[g * K + k] for k in rows if g * K + k in fits}
            out.append(self._finish(base, jnp.asarray(Q[g]), mine, blocks, rows, steps[g]))
        return out

    def _one(self, Q: Array, t: np.ndarray | None) -> tuple[Choice, Array]:
        """The choice of one trajectory ``Q`` ``(N, 8)``: a long one (its candidates one at
        a time, each a streamed call of its own) or a sharded one (its fits sharded)."""
        n = Q.shape[0]
        step = 1.0 if t is None else float(median_step(np.asarray(t, np.float64)))
        _, hw = self._grid(n)
        bws = np.asarray([(h + 1) * step for h in hw])
        base = self._base(n, bws[0], Q.dtype)
        # Every half-width through one kernel: the kernel sees tau / bandwidth and the local
        # polynomial is free of the time unit, so candidate k is the base bandwidth on time
        # scaled by bws[0] / bws[k]. The leave-one-out and the full fits differ only in the
        # centre's weight, an argument of the kernel: one compilation for both. In the split
        # space the blocks are fitted apart, so the result takes each block from its
        # bandwidth's row.
        tt = np.arange(n, dtype=np.float64) if t is None else np.asarray(t, np.float64)
        # in float64: the streamed blocks take each block's times from its first centre
        # before Q's dtype (float32 times of a long sequence would round)
        times = lambda k: tt * (bws[0] / bws[k])
        # a sharded sequence stays where it lies (its fits run sharded); else NumPy
        placed = sharded.spec_of(Q) is not None
        Qn = Q if placed else jax.device_get(Q)
        K = len(bws)
        # A long sequence streams one trajectory per block: then each candidate's rows run
        # apart through the same kernel and blocks (the same numbers), and only one
        # candidate's fit and errors are held at a time (10,000,000 poses: not 9 copies).
        apart = stream.layout(n, K)[1] == 1
        if apart:
            errs: list[list[np.ndarray]] = [[], []]
            for k in range(K):
                loo = base.run(Qn[None], times(k)[None], True, centre=0.0)
                e = _sq_errors(loo, Q[None])
                del loo
                for b in range(2):
                    errs[b].append(e[b][0])
            sc, ses = evidence.scores(errs, self.trim)
        else:
            Qk = (jnp if placed else np).broadcast_to(Qn, (K,) + Q.shape)
            tk = np.stack([times(k) for k in range(K)])
            loo = base.run(Qk, tk, True, centre=0.0)
            sc, ses = evidence.scores(_sq_errors(loo, Q), self.trim)
        blocks, rows = evidence.decide(sc, ses, bws, self._floors)
        chosen = [k for k, b in zip(rows, blocks, strict=True) if b.smoothed]
        if apart:
            fits = {k: base.run(Qn[None], times(k)[None], True)[0] for k in sorted(set(chosen))}
        else:
            fits = self._full_fits(base, Qk, tk, chosen)
        return self._finish(base, Q, fits, blocks, rows, step)

    @staticmethod
    def _full_fits(base: Loess, Qk: Array, tk: np.ndarray, rows: list[int]) -> dict[int, Array]:
        """The fits ``(N, 8)`` of the rows ``rows`` (none when empty) of the leave-one-out
        call's ``Qk`` ``(R, N, 8)`` and ``tk`` ``(R, N)``: those rows, padded with the first
        to a count whose streamed blocks the leave-one-out call's kernel serves
        (:func:`_padded`), so that no new batch size costs a compilation."""
        sel = sorted(set(rows))
        if not sel:
            return {}
        idx = np.asarray(sel + [sel[0]] * (_padded(Qk.shape[1], len(sel), len(Qk)) - len(sel)))
        out = base.run(Qk[idx], tk[idx], True)
        return {k: out[i] for i, k in enumerate(sel)}

    def apply(self, Q: Array, t: Array | None, concrete: bool) -> Array:
        if not concrete or (t is not None and not is_concrete(t)):
            raise ValueError(
                "smooth: the default filter (dqjax.filters.Auto) chooses its bandwidths from "
                "concrete data and cannot run inside jit/grad/vmap; choose first "
                "(filt = dqjax.filters.Auto().choose(Q, t).filter) and trace that, or pass "
                "a filter such as dqjax.filters.Loess()"
            )
        out = jnp.stack([out for _, out in self._choices(Q, t)]).reshape(Q.shape)
        placed = sharded.spec_of(Q)
        # each trajectory's choice is made apart (and a time-sharded one's fits stay
        # sharded); the batch is then placed as Q is
        return out if placed is None else jax.device_put(out, placed[0])
