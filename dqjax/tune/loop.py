"""Learn a filter's leaves from ground truth by gradient descent (optax).

``fit(filt, est, ref)`` minimises the error of ``smooth(est, f)`` against ``ref`` (the truth)
over the filter's array leaves (``jax.grad`` of a loss of ``smooth(Q, f)`` is a filter-shaped
pytree, and ``optax.apply_updates`` gives the next filter; after each step the filter's
``project`` puts leaves that left their domain back, e.g. a blend into ``[0, 1]``). Two forms
of training data:

- arrays ``(B, N, 8)`` of the same shape, sample for sample in the truth's frame (the
  synthetic protocol): the pose-by-pose loss ``"abs"`` by default;
- lists of real trajectories, ``[(t, Q), ...]`` or the io readers' results, one ground truth
  per estimate, each with its own timestamps and length: matched by time
  (:mod:`dqjax.tune.runs`), the relative pose error ``"rpe"`` by default.

The losses are in :mod:`dqjax.tune.losses`; ``"rpe"`` and ``"ate"`` are normalised by the raw
estimate (the raw input scores 1). The loss is evaluated over all the training data at once
(trajectories of their own lengths as padded batches, one per length bucket:
:func:`~dqjax.tune.runs.packs`), the step is jitted, and ``result.history[-1]`` is the loss
of ``result.filter``.

A filter's window is learned when it is learnable (``IRLS(Soft(19, max_window=31))``, or
``filt.learnable(31)``; for loess also ``Seconds(0.2, max_window=31)``, a bandwidth); a
:class:`~dqjax.filters.Fixed` window stays fixed.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, ArrayLike, Float

from ..engine import compiled
from ..engine.data import prepare
from ..filters import Filter
from ..filters.base import check_filter
from ..smoothing import smooth
from . import LEARNING_RATE, STEPS, losses
from .masks import frozen
from .runs import MATCH_TOL, Pack, Run, packs, pairs, runs_from

__all__ = ["FitResult", "fit", "run_loss"]


class FitResult(NamedTuple):
    """``filter``: the filter after the last step; ``history``: the training loss before
    each step and, last, the loss of ``filter`` on the whole training batch (``steps + 1``
    values): ``smooth(est, filter)`` reproduces ``history[-1]``; ``seconds``: wall time of
    each step (``steps`` values; the first includes compilation)."""

    filter: Filter
    history: np.ndarray
    seconds: np.ndarray

    @property
    def window(self) -> int:
        """The learned window in poses, an odd integer."""
        return self.filter.window.size


def run_loss(
    filt: Filter,
    run: Run,
    kind: str | losses.Loss = "rpe",
    translation_weight: float | None = None,
    huber_delta: float | None = None,
    raw: dict[str, Any] | None = None,
    batch: Array | None = None,
) -> Array:
    """The loss ``kind`` (a :class:`~dqjax.tune.losses.Loss` or its name, with the name's
    options) of ``smooth(run.Q, filt)`` on one :class:`~dqjax.tune.runs.Run` (``batch``:
    indices of the trajectories to use); with ``raw`` (the terms of the raw estimate) each
    term is divided by its raw value."""
    spec = losses.loss_of(kind, translation_weight=translation_weight, huber_delta=huber_delta)
    Q, t, ref = run.Q, run.t, run.ref
    if t is not None:  # offsets in float64 first: epoch seconds do not survive float32
        t = np.asarray(t, np.float64)
        t = t - t[..., :1]
    if batch is not None:
        Q, ref = jnp.asarray(Q)[batch], jnp.asarray(ref)[batch]
        t = None if t is None else jnp.asarray(t)[batch]
    return _scored(smooth(Q, filt, timestamps=t)[..., run.idx, :], ref, run, spec, raw)


def _scored(est: Array, ref: Any, run: Run, spec: losses.Loss, raw: dict | None) -> Array:
    """The loss ``spec`` of the smoothed estimate ``est`` at the matched samples of ``run``
    against ``ref`` (:func:`run_loss`)."""
    w = spec.translation_weight
    if spec.kind in ("huber", "abs"):  # pose by pose: rotation + weighted translation
        return losses.pose_loss(est, ref, spec.kind, w, getattr(spec, "delta", 0.05))
    tm = losses.terms(est, jnp.asarray(ref, est.dtype), spec.kind, run.pairs)
    if raw is not None:
        tm = {k: v / raw[k] for k, v in tm.items()}
    return losses.weighted(tm, w)


def _packed_loss(
    f: Filter, pk: list[Pack], runs: list[Run], spec: losses.Loss, raws: list
) -> Array:
    """The mean of the runs' losses, each length bucket ``pk`` smoothed in one padded call
    and each run scored on its row (the same loss as :func:`run_loss` run by run)."""
    vals = []
    for p in pk:
        S = smooth(jnp.asarray(p.Q), f, timestamps=p.t, lengths=p.lengths)
        for k, i in enumerate(p.members):
            r = runs[i]
            vals.append(_scored(S[k : k + 1, r.idx], r.ref, r, spec, raws[i]))
    return sum(vals) / len(vals)


def _raw_terms(run: Run, kind: str, dtype: Any) -> dict[str, Any]:
    """The loss terms of the raw estimate (the normalisers), floored away from zero."""
    est = jnp.asarray(run.Q[..., run.idx, :], dtype)
    tm = losses.terms(est, jnp.asarray(run.ref, dtype), kind, run.pairs)
    return {k: np.maximum(float(v), float(jnp.finfo(dtype).tiny) * 1e6) for k, v in tm.items()}


def _array_run(
    est: Any, ref: Any, timestamps: Any, kind: str, frames: Sequence[int], seconds: Any
) -> Run:
    """Arrays ``(B, N, 8)`` in the truth's frame as one batched run (every sample matched)."""
    est, _, _ = prepare(est, func="fit")
    ref, _, _ = prepare(ref, func="fit")
    if est.shape != ref.shape:
        raise ValueError(f"fit: est {est.shape} and ref {ref.shape} differ in shape")
    if est.ndim == 2:
        est, ref = est[None], ref[None]
    if est.ndim != 3:
        raise ValueError(f"fit: need (B, N, 8) trajectories, got {est.shape}")
    ts = None
    if timestamps is not None:
        ts = np.broadcast_to(np.asarray(timestamps, np.float64), est.shape[:-1])
        prepare(est, ts, func="fit")  # checks the timestamps
    n = est.shape[1]
    pr: dict[str, Any] = {}
    if kind == "rpe":
        if ts is not None and not np.all(ts == ts[:1]):
            raise ValueError(
                "fit: loss='rpe' on a batch needs the same timestamps for every trajectory; "
                "pass a list of (t, Q) trajectories instead"
            )
        pr = pairs(None if ts is None else ts[0], n, frames, seconds if ts is not None else ())
    return Run(est, ts, np.arange(n), ref, pr)


def fit(
    filt: Filter,
    est: Float[ArrayLike, "*B N 8"] | Sequence[Any],
    ref: Float[ArrayLike, "*B N 8"] | Sequence[Any],
    *,
    timestamps: Float[ArrayLike, "*B N"] | None = None,
    steps: int = STEPS,
    optimizer: optax.GradientTransformation | None = None,
    loss: str | losses.Loss | Callable | None = None,
    translation_weight: float | None = None,
    huber_delta: float | None = None,
    batch_size: int | None = None,
    key: Array | None = None,
    progress: bool = True,
    freeze: Any = (),
    match_tol: float = MATCH_TOL,
    rpe_frames: Sequence[int] | None = None,
    rpe_seconds: Sequence[float] | None = None,
) -> FitResult:
    """Tune the leaves of ``filt`` on training data (module doc).

    Args:
      filt: the starting filter (e.g. ``dqjax.filters.IRLS(max_window=31)``).
      est, ref: the estimates and their ground truth: arrays ``(B, N, 8)`` (or one ``(N,
        8)``) of the same shape, or lists of trajectories (``(t, Q)`` pairs or
        :class:`~dqjax.io.PoseFile`), one truth per estimate.
      timestamps: ``(B, N)`` or ``(N,)`` seconds of array ``est``.
      steps: optimisation steps (default :data:`~dqjax.tune.STEPS`, 100).
      optimizer: an optax transformation; default ``optax.adam(LEARNING_RATE)`` (0.02,
        :data:`~dqjax.tune.LEARNING_RATE`).
      loss: a :class:`~dqjax.tune.losses.Loss` (``RPE(frames=(1, 10))``, ``ATE()``,
        ``Abs()``, ``Huber(delta=0.05)``) or its name: ``"rpe"`` (default for trajectories),
        ``"ate"``, ``"abs"`` (default for arrays; alias ``"mse"``), ``"huber"``; or a
        callable ``loss(out, ref) -> scalar`` of the smoothed ``out`` (arrays).
      translation_weight, huber_delta, rpe_frames, rpe_seconds: the options of a loss
        given by name (the loss objects' ``translation_weight``, ``delta``, ``frames`` and
        ``seconds``).
      batch_size, key: sample ``batch_size`` trajectories of an array batch per step with
        ``key`` (default: the whole batch every step).
      progress: show a progress bar (tqdm).
      freeze: the leaves to hold at their starting values: a mask pytree shaped like
        ``filt`` (``True`` holds a leaf, or a boolean array some of its elements), or leaf
        names (``filt.leaf_names``, ``"window"``), one element as ``"blend[0]"`` (keep the
        rotation's blend); :mod:`dqjax.tune.masks`.
      match_tol: seconds within which an estimate sample is matched to the nearest
        ground-truth sample (trajectories).
    """
    check_filter(filt, "fit")
    options = dict(translation_weight=translation_weight, huber_delta=huber_delta,
                   rpe_frames=rpe_frames, rpe_seconds=rpe_seconds)  # fmt: skip
    spec, runs, dtype = _training_runs(est, ref, timestamps, loss, match_tol, options)
    kind = None if spec is None else spec.kind
    if batch_size is not None and len(runs) > 1:
        raise ValueError("fit: batch_size samples an array batch; give arrays (B, N, 8)")
    filt = filt.astype(dtype)
    optimizer = frozen(optimizer or optax.adam(LEARNING_RATE), filt, freeze)
    raws = [_raw_terms(r, kind, dtype) if kind in ("rpe", "ate") else None for r in runs]
    B = runs[0].Q.shape[0]
    # trajectories of their own lengths: padded batches, one per length bucket (runs.packs)
    pk = packs(runs) if len(runs) > 1 and not callable(loss) else None
    if batch_size is not None and key is None:
        key = jax.random.PRNGKey(0)

    def total(f: Filter, idx: Array | None) -> Array:
        if callable(loss):
            r = runs[0]
            t = None if r.t is None else r.t - r.t[..., :1]
            t = t if idx is None or t is None else jnp.asarray(t, dtype)[idx]
            idx = slice(None) if idx is None else idx
            return loss(smooth(jnp.asarray(r.Q)[idx], f, timestamps=t), jnp.asarray(r.ref)[idx])
        if pk is not None:
            return _packed_loss(f, pk, runs, spec, raws)
        vals = [run_loss(f, r, spec, raw=raw, batch=idx) for r, raw in zip(runs, raws, strict=True)]
        return sum(vals) / len(vals)

    # the loss and its gradient, and the update, compiled apart: the last filter's loss on the
    # whole batch is then one more call of the first (no compilation of the loss alone)
    options = compiled.supported(filt.compiler_options)
    value_and_grad = jax.jit(jax.value_and_grad(total), compiler_options=options)

    @jax.jit
    def update(f, opt_state, g):
        updates, opt_state = optimizer.update(g, opt_state, f)
        return optax.apply_updates(f, updates).project(), opt_state

    opt_state = optimizer.init(filt)
    hist: list[float] = []
    secs: list[float] = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, desc=f"tune {type(filt).__name__}", leave=False)
    for _ in range(steps):
        t0 = time.perf_counter()
        if batch_size is not None:
            key, sub = jax.random.split(key)
            idx = jax.random.choice(sub, B, (min(batch_size, B),), replace=False)
        else:
            idx = None  # every trajectory (concrete timestamps: the window can follow them)
        val, g = value_and_grad(filt, idx)
        new, opt_state = update(filt, opt_state, g)
        val = float(val)  # waits for the step
        secs.append(time.perf_counter() - t0)
        if not np.isfinite(val):
            raise FloatingPointError(f"fit: the loss became {val} at step {len(hist)}")
        hist.append(val)
        filt = new
        if bar is not None:
            bar.update(1)
            h = getattr(getattr(filt, "window", None), "h", None)  # a soft window's
            post = {"loss": f"{val:.3e}"}
            if h is not None:
                post["window"] = f"{2 * float(h) + 1:.1f}"
            bar.set_postfix(post)
    if bar is not None:
        bar.close()
    if batch_size is None:
        hist.append(float(value_and_grad(filt, None)[0]))
    else:  # the steps saw minibatches: the whole batch is another program
        hist.append(float(jax.jit(total, static_argnums=1, compiler_options=options)(filt, None)))
    return FitResult(filt, np.asarray(hist), np.asarray(secs))


def _training_runs(
    est: Any, ref: Any, timestamps: Any, loss: Any, match_tol: float, options: dict
) -> tuple[losses.Loss | None, list[Run], Any]:
    """:func:`fit`'s data as :class:`~dqjax.tune.runs.Run` batches: the loss (the default
    :class:`~dqjax.tune.losses.RPE` for trajectories, ``Abs`` for arrays; ``None`` for a
    callable), the runs and their dtype."""
    lists = isinstance(est, (list, tuple)) and not _is_pose_array(est)
    if callable(loss) and not isinstance(loss, losses.Loss):
        if lists:
            raise ValueError("fit: a callable loss needs arrays of the same shape")
        spec = None
    else:
        spec = losses.loss_of(loss, "rpe" if lists else "abs", **options)
    frames = getattr(spec, "frames", (1,))
    seconds = getattr(spec, "seconds", None) or (1.0,)
    kind = "abs" if spec is None else spec.kind
    if not lists:
        runs = [_array_run(est, ref, timestamps, kind, frames, seconds)]
        return spec, runs, runs[0].Q.dtype
    if timestamps is not None:
        raise ValueError("fit: trajectories carry their own timestamps (t, Q)")
    runs = runs_from(est, ref, match_tol, frames, seconds)
    dtype = jnp.result_type(float)
    runs = [r._replace(Q=np.asarray(prepare(r.Q, r.t, func="fit")[0], dtype)) for r in runs]
    return spec, runs, dtype


def _is_pose_array(x: Sequence[Any]) -> bool:
    """A nested list of numbers (an array written as lists), not a list of trajectories."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return False
    return a.ndim >= 2 and a.shape[-1] == 8
