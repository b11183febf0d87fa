"""The data-only choice of each block's filter (:class:`Auto`, the default filter).

No ground truth is needed. For each trajectory and each block (rotation, translation):

1. **Target: the relative motion.** Users judge a smoothed trajectory by its relative pose
   error, so the choice predicts the one-frame RPE of each candidate
   :class:`~dqjax.filters.Loess` (degree 1 or 2, kernel half-widths of ``halfwidths``
   median time steps, split space) from the block's increments, as a ratio to the raw
   estimate's: an unbiased risk estimate of a linear smoother (Mallows' C_p) written for
   correlated noise (:mod:`dqjax.chooser.risk`).
2. **Correlated errors.** An estimator's error is shared by neighbouring poses. The noise of
   the increments is modelled as correlated over ``L = 1 .. 4`` samples (moving averages),
   each fitted to the autocovariance of the increments' second differences, where the
   smooth true motion hardly enters, and the models are weighted by their Akaike criterion.
   Where the poses' own noise is white (the increments' noise correlated ``-1/2`` at lag one,
   none at frequency zero), the candidate of least leave-one-out error of the poses is
   taken instead, the error such data are judged by.
3. **The decision, from the evidence.** A block is smoothed where the least predicted RPE
   ratio, plus its standard error (jackknife over parts of the sequence), is a gain of at
   least ``gain`` (rotation 50 %, translation 1 % by default); otherwise it is left as it
   is. Rotation needs the stronger evidence: a real platform's rotation holds true motion
   at the sampling rate (vibration, which an IMU-aided estimate follows) that second-order
   statistics cannot tell from noise, and smoothing it removes that motion. What tells
   them apart is how the "noise" carries over from one step to the next: the increments'
   noise is correlated ``-1/2`` at lag one for white pose noise, ``0`` for noise that
   neighbouring poses share, and near ``1`` for motion; a rotation is left alone where
   that correlation is above ``max_lag1`` (0.25). Of the candidates within one standard
   error of the least predicted ratio, the best of the highest degree is taken (a local
   quadratic follows turns and accelerations that a line cuts, where the prediction is
   least sure). The thresholds are ratios and correlations, free of units and of the
   estimator's precision.
4. **Sparse or irregular sampling.** The model is of an evenly sampled sequence; a dropped
   sample is a missing one and a jittering camera clock an even one
   (:mod:`dqjax.chooser.risk`), but steps that are no whole number of median steps break
   the grid, and a block with too few evenly spaced samples behind each statistic is left
   as it is (keyframes 0.1-2.1 s apart: a fit across them would be made up).

5. **Long sequences.** The evidence of a sequence longer than :data:`SAMPLED` poses is
   read from :data:`STRETCHES` contiguous stretches of ``SAMPLED / STRETCHES`` poses spread
   evenly over it (the grid broken between them; the jackknife's parts are then about one
   stretch each), so that the choice's time and memory do not grow with the sequence; only
   those poses are brought to the host (from devices of other processes too, for an array
   that spans them), the fit then runs where the poses lie.
6. **Slow sampling.** Below ``min_rate`` (:data:`MIN_RATE`, the rates it was checked at) a
   timed sequence is left as it is, with a warning (:func:`~dqjax.chooser.decide.slow`).

The evidence and the decision are :mod:`dqjax.chooser`'s. The output is :meth:`Loess.run`
with the chosen degrees and bandwidths and a blend of ``0`` (left alone: the input's poses)
or ``1`` (smoothed) per block; :meth:`Auto.choose` returns the choice and its evidence in
words. The choice reads each sequence in O(N) NumPy work (at most :data:`SAMPLED` poses),
then one fit runs; it needs concrete data (choose first, then trace the chosen Loess).
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec
from jaxtyping import Array, ArrayLike

from ..chooser import decide, risk
from ..chooser.decide import MIN_RATE, BlockChoice
from ..chooser.stretches import SAMPLED, STRETCHES, joined_times, sampled
from ..engine import compiled, frame, sharded
from ..engine.call import Call
from ..engine.data import prepare
from ..geometry import algebra, dualquat
from ..geometry.components import stack, unstack
from . import fields
from .base import Filter
from .choice import Choice
from .loess import Loess
from .windowing import Seconds, median_step

__all__ = ["Auto", "Choice", "BlockChoice", "HALFWIDTHS", "GAIN", "MIN_RATE", "SAMPLED",
           "STRETCHES"]  # fmt: skip

HALFWIDTHS = (1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0, 16.0, 24.0)
GAIN = (0.5, 0.01)
MIN_POSES = 7
"""The fewest poses :meth:`Auto.choose` chooses from."""
MAX_LAG1 = (0.25, None)


def _host(Q: Array, idx: np.ndarray | None) -> np.ndarray:
    """The poses ``Q[..., idx, :]`` of ``Q`` ``(..., N, 8)`` as ``(B, M, 8)`` (all where
    ``idx`` is ``None``) on the host, in float64. An array on devices of several processes
    is first gathered, these poses only, as a replicated array (every process then holds
    them)."""
    n = Q.shape[-2]
    if not isinstance(Q, jax.Array) or (idx is None and Q.is_fully_addressable):
        # reshaped on the host: an eager reshape would compile a program for each shape
        Qh = np.asarray(Q if isinstance(Q, np.ndarray) else jax.device_get(Q), np.float64)
        Qh = Qh.reshape(-1, n, 8)
        return Qh if idx is None else Qh[:, idx]
    Q = Q.reshape(-1, n, 8)
    i = np.arange(Q.shape[1]) if idx is None else idx
    if not Q.is_fully_addressable:
        rep = NamedSharding(Q.sharding.mesh, PartitionSpec())
        return np.asarray(jax.jit(_take, out_shardings=rep)(Q, i).addressable_data(0), np.float64)
    if idx is not None:  # taken where the poses lie: only these come to the host
        Q = compiled.jit(_take)(Q, idx)
    return np.asarray(jax.device_get(Q), np.float64)


def _take(Q: Array, idx: Array) -> Array:
    """The poses ``Q[:, idx]``."""
    return Q[:, idx]


def _increments(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The increments ``(..., N - 1, 3)`` of poses ``Q`` ``(..., N, 8)`` (NumPy): the
    rotation vector of ``r_i^-1 r_{i+1}`` (radians), the step of the position, and that
    step in the frame of pose ``i`` (constant along a screw motion, as the rotation vector
    is)."""
    c = unstack(Q)
    r0, r1 = tuple(x[..., :-1] for x in c[:4]), tuple(x[..., 1:] for x in c[:4])
    w = algebra.rotation_vector(stack(algebra.qmul_c(algebra.qconj_c(r0), r1)))
    p = stack(algebra.translation_c(c))
    step = p[..., 1:, :] - p[..., :-1, :]
    zero = np.zeros_like(step[..., 0])
    body = algebra.qmul_c(algebra.qmul_c(algebra.qconj_c(r0), (zero, *unstack(step))), r0)
    return w, step, stack(body[1:])


def _assemble(rot: Array, trans: Array) -> Array:
    """Poses ``(N, 8)`` with the rotation of ``rot`` and the translation of ``trans``."""
    return dualquat.from_rt(rot[..., :4], dualquat.translation(trans))


def _fitted(c: Choice, Q: Array, t: Array | None, call: Call) -> Array:
    """Poses ``Q`` ``(..., N, 8)`` smoothed by the choice ``c``; a block left alone is
    exactly the input's."""
    if c.unchanged:
        return Q
    fit = c.filter.run(Q, t, call)
    if c.rotation.smoothed and c.translation.smoothed:
        return fit
    rot = fit if c.rotation.smoothed else Q
    return compiled.jit(_assemble)(rot, fit if c.translation.smoothed else Q)


class Auto(Filter):
    """The data-only choice of each block's filter (module doc); the default filter of
    :func:`dqjax.smooth`.

    Args:
      halfwidths: the candidates' kernel half-widths, in median time steps.
      degrees: the candidates' polynomial degrees (default 1 and 2).
      gain: ``(rotation, translation)``: the least predicted gain (a fraction of the raw
        one-frame RPE) that smooths the block; default ``(0.5, 0.01)``.
      min_rate: the lowest median sampling rate, Hz, of a timed sequence that is chosen
        for (:data:`MIN_RATE`); a slower one is left as it is, with a warning. ``None``:
        any rate.
      max_lag1: ``(rotation, translation)``: the largest lag-one correlation of the
        increments' noise at which the block is smoothed (``None``: any); default
        ``(0.25, None)``, halfway from noise that neighbouring poses share (0) to motion that
        carries over from one step to the next (1): a rotation whose noise carries over is
        read as true motion (vibration, a hand's tremor), which smoothing would remove.

    The fit is in the split space (rotation and translation fitted apart, so each block
    takes its own degree and bandwidth).
    """

    _static = ("halfwidths", "degrees", "gain", "max_lag1", "min_rate")
    _leaves = ()
    min_poses = MIN_POSES
    _fields = {
        "halfwidths": fields.increasing(fields.number(1, 1e6, open_lo=True), 1, 64),
        "degrees": fields.distinct(fields.choice(0, 1, 2), 1, 3),
        "gain": fields.tuple_of(fields.number(0, 1 - 1e-12), 2, 2),
        "max_lag1": fields.tuple_of(fields.optional(fields.number(-1, 1)), 2, 2),
        "min_rate": fields.optional(fields.number(0, np.inf, open_lo=True)),
    }

    def __init__(
        self,
        halfwidths: tuple[float, ...] = HALFWIDTHS,
        *,
        degrees: tuple[int, ...] = (1, 2),
        gain: tuple[float, float] = GAIN,
        max_lag1: tuple[float | None, float | None] = MAX_LAG1,
        min_rate: float | None = MIN_RATE,
    ) -> None:
        hw = tuple(float(h) for h in halfwidths)
        if len(hw) < 1 or any(not h > 1 for h in hw) or list(hw) != sorted(set(hw)):
            raise ValueError(
                "Auto: halfwidths must be increasing numbers above 1 (median steps), got "
                f"{halfwidths!r}"
            )
        degs = tuple(int(d) for d in degrees)
        if not degs or len(set(degs)) != len(degs):
            raise ValueError(f"Auto: degrees must be distinct, got {degrees!r}")
        for d in degs:
            Loess(3, degree=d)  # validates the degree
        g = tuple(float(x) for x in np.broadcast_to(np.asarray(gain, float), (2,)))
        if not all(0 <= x < 1 for x in g):
            raise ValueError(f"Auto: gain must be within [0, 1) per block, got {gain!r}")
        ml = tuple(max_lag1) if isinstance(max_lag1, (tuple, list)) else (max_lag1,) * 2
        num = lambda x: isinstance(x, (int, float, np.floating)) and not isinstance(x, bool)
        if len(ml) != 2 or not all(x is None or (num(x) and -1 <= x <= 1) for x in ml):
            raise ValueError(
                f"Auto: max_lag1 must be a correlation in [-1, 1] or None per block, got "
                f"{max_lag1!r}"
            )
        ml = tuple(None if x is None else float(x) for x in ml)
        if min_rate is not None and not (num(min_rate) and 0 < min_rate < math.inf):
            raise ValueError(
                f"Auto: min_rate must be a rate in Hz above 0 or None, got {min_rate!r}"
            )
        mr = None if min_rate is None else float(min_rate)
        self._set(halfwidths=hw, degrees=degs, gain=g, max_lag1=ml, min_rate=mr)

    def choose(
        self,
        Q: ArrayLike,
        timestamps: ArrayLike | None = None,
        *,
        normalize: bool = False,
        lag: int | None = None,
    ) -> Choice | list[Choice]:
        """The choice for poses ``Q`` ``(N, 8)`` (one :class:`Choice`) or ``(..., N, 8)``
        (a list, one per trajectory in row-major order), timestamps ``(..., N)`` seconds;
        ``lag``: the choice for a fixed-lag stream (:mod:`dqjax.online`) that sees ``lag``
        samples after each pose (each candidate scored as that stream runs it), else for
        the batch."""
        if lag is not None and (isinstance(lag, bool) or not isinstance(lag, (int, np.integer))
                                or lag < 0):  # fmt: skip
            raise ValueError(f"Auto.choose: lag must be a number of samples >= 0, got {lag!r}")
        if frame.wants_local(Q):  # the evidence is of the local motion
            Q = frame.localize(Q).Q
        Qc, t, concrete = prepare(Q, timestamps, normalize, func="Auto.choose")
        if not concrete:
            raise ValueError("Auto.choose: needs concrete poses and timestamps (not traced)")
        with sharded.auto_axes(Qc) as Qa:
            out = self._choose_all(Qa, t, None, lag)
        return out[0] if Qc.ndim == 2 else out

    def choose_and_smooth(
        self,
        Q: ArrayLike,
        timestamps: ArrayLike | None = None,
        *,
        normalize: bool = False,
        progress: str | None = None,
    ) -> tuple[Array, Choice | list[Choice]]:
        """``dqjax.smooth(Q, self, timestamps=timestamps, report=True)``: the smoothed poses
        (float64 NumPy poses as precise) and :meth:`choose`'s result, in one pass;
        ``progress``: as :func:`dqjax.smooth`'s."""
        local = frame.localize(Q) if frame.wants_local(Q) else None
        Qc, t, concrete = prepare(
            Q if local is None else local.Q, timestamps, normalize, func="Auto.choose_and_smooth"
        )
        bar = None if progress is None else (progress, None)
        out, cs = self.apply_reported(Qc, t, Call(concrete, None, bar))
        return (out if local is None else local.restore(out)), cs

    def _window(self) -> int:
        """The gathered window of every chosen fit: the widest candidate's."""
        return 2 * int(math.ceil(max(self.halfwidths))) + 1

    def _choose_all(
        self, Q: Array, t: Array | None, lengths: Any = None, lag: int | None = None
    ) -> list[Choice]:
        n = Q.shape[-2]
        tf = None if t is None else np.broadcast_to(np.asarray(t), Q.shape[:-1]).reshape(-1, n)
        if lengths is not None:  # a padded batch: each trajectory's own poses
            Qf = Q.reshape(-1, n, 8)
            rows = [int(k) for k in np.asarray(lengths).reshape(-1)]
            cut = lambda x, b, k: None if x is None else x[b : b + 1, :k]
            return [self._choose_all(cut(Qf, b, k), cut(tf, b, k))[0] for b, k in enumerate(rows)]
        if n < MIN_POSES:
            raise ValueError(
                f"Auto: N = {n} poses are too few to choose a filter (need {MIN_POSES})"
            )
        idx = sampled(n)
        incs = _increments(_host(Q, idx))
        eps = float(jnp.finfo(Q.dtype).eps)
        out: list[Choice] = []
        slow: list[float] = []
        for b in range(incs[0].shape[0]):
            tb = None if tf is None else np.asarray(tf[b], np.float64)
            step = 1.0 if tb is None else float(median_step(tb if idx is None else tb[idx]))
            if idx is not None:
                tb = joined_times(tb, idx, step)
            g = risk.grid(tb, len(tb) if tb is not None else n, self._window(), step)
            blocks = [
                decide.decide(
                    risk.evidence(
                        np.asarray(incs[k][b], np.float64),
                        g,
                        self.halfwidths,
                        self.degrees,
                        eps,
                        # the noise from steps in the body frame, where a screw motion's
                        # are constant; the smoothing's effect from the world frame's
                        noise_from=np.asarray(incs[2 * k][b], np.float64),
                        lag=lag,
                    ),
                    step,
                    self.gain[k],
                    self.max_lag1[k],
                )
                for k in range(2)
            ]
            if tb is not None:
                kept = decide.slow(blocks, step, self.min_rate)
                if any(a is not b for a, b in zip(kept, blocks, strict=True)):  # left alone
                    slow.append(1.0 / step)
                blocks = kept
            out.append(Choice(self._loess(blocks, Q.dtype), blocks[0], blocks[1], step,
                              tf is not None))  # fmt: skip
        decide.say_slow(slow, len(out), self.min_rate)
        return out

    def _loess(self, blocks: list[BlockChoice], dtype: Any) -> Loess:
        """The :class:`Loess` that applies the choice of both blocks."""
        # a block left alone takes the other's degree: fewer kernels to compile
        on = [b.degree for b in blocks if b.smoothed] or [blocks[1].degree]
        return Loess(
            Seconds(tuple(b.bandwidth for b in blocks), self._window(), dtype),
            degree=tuple(b.degree if b.smoothed else on[-1] for b in blocks),
            space="split",
            blend=tuple(float(b.smoothed) for b in blocks),
            dtype=dtype,
        )

    def _apply_all(self, Q: Array, t: Array | None, cs: list[Choice], call: Call) -> Array:
        """Each trajectory smoothed by its choice, one engine call per distinct choice (the
        trajectories that share it smoothed together, a padded batch's with their lengths);
        a choice that leaves both blocks alone returns the input's poses."""
        n = Q.shape[-2]
        if len(cs) == 1 and call.lengths is None:  # as Q lies: no slices, no stack
            return _fitted(cs[0], Q, t, call)  # (a sharded one's fit stays sharded)
        Qf = Q.reshape(-1, n, 8)
        tf = None if t is None else jnp.broadcast_to(t, Q.shape[:-1]).reshape(-1, n)
        rows = None if call.lengths is None else np.asarray(call.lengths).reshape(-1)
        groups: dict[tuple, list[int]] = {}
        for b, c in enumerate(cs):
            f = c.filter
            bw, blend = np.asarray(f.window.bandwidth), np.asarray(f.blend)
            groups.setdefault((bw.tobytes(), f.degree, blend.tobytes()), []).append(b)
        out = jnp.asarray(Qf)
        for idx in groups.values():
            c, i = cs[idx[0]], np.asarray(idx)
            if not c.unchanged:
                part = call if rows is None else call._replace(lengths=rows[i])
                out = out.at[i].set(_fitted(c, Qf[i], None if tf is None else tf[i], part))
        return out.reshape(Q.shape)

    def apply(self, Q: Array, t: Array | None, call: Call) -> Array:
        return self.apply_reported(Q, t, call)[0]

    def apply_reported(self, Q: Array, t: Array | None, call: Call) -> tuple[Array, Any]:
        """The smoothed poses and the choice (one :class:`Choice` for ``(N, 8)``, a list
        for a batch)."""
        if not call.concrete:  # poses, times and the filter's leaves (dqjax.smooth)
            raise ValueError(
                "smooth: the default filter (dqjax.filters.Auto) chooses its filter from "
                "concrete data and cannot run inside jit/grad/vmap; choose first "
                "(filt = dqjax.filters.Auto().choose(Q, t).filter) and trace that, or pass "
                "a filter such as dqjax.filters.Loess()"
            )
        out, cs = self._run(Q, t, call=call)
        return out, (cs[0] if Q.ndim == 2 else cs)

    def at(self, Q: Array, t: Array, tq: Array, twist: bool = False) -> Array | tuple[Array, Array]:
        """Each trajectory's choice, then its fit at the queries (:meth:`Loess.at
        <dqjax.filters.Loess.at>`)."""
        choices = self._choose_all(Q, np.asarray(t))
        outs = [c.filter.at(Q[b : b + 1], t[b : b + 1], tq[b : b + 1], twist)
                for b, c in enumerate(choices)]  # fmt: skip
        if twist:
            return tuple(jnp.concatenate(parts) for parts in zip(*outs, strict=True))
        return jnp.concatenate(outs)

    def _run(
        self, Q: Array, t: Array | None, smooth: bool = True, call: Call | None = None
    ) -> tuple[Any, list[Choice]]:
        """The choices and (``smooth``) the smoothed poses, placed as ``Q`` is. Each
        trajectory's choice and fit are made apart, on a sharded ``Q``'s devices with the
        mesh's axes typed auto (the slices and stacks of one trajectory at a time are then
        XLA's to partition, also when the caller's mesh has explicit axes)."""
        with sharded.auto_axes(Q) as Qa:
            cs = self._choose_all(Qa, t, (call or Call()).lengths)
            out = self._apply_all(Qa, t, cs, call or Call()) if smooth else None
        return (None if out is None else sharded.place_like(out, Q)), cs
