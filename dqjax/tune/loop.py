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

import functools
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, ArrayLike, Float

from ..checks import device_array
from ..engine import compiled
from ..engine.data import prepare
from ..filters import Filter
from ..filters.base import check_filter
from ..smoothing import smooth
from . import losses
from .defaults import LEARNING_RATE, STEPS
from .masks import held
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
    return _scored(smooth(Q, filt, timestamps=t)[..., run.idx, :], ref, run.pairs, spec, raw)


def _scored(est: Array, ref: Any, pairs: dict, spec: losses.Loss, raw: dict | None) -> Array:
    """The loss ``spec`` of the smoothed estimate ``est`` at a run's matched samples against
    ``ref`` (``pairs``: the run's RPE index pairs; :func:`run_loss`)."""
    w = spec.translation_weight
    if spec.kind in ("huber", "abs"):  # pose by pose: rotation + weighted translation
        return losses.pose_loss(est, ref, spec.kind, w, getattr(spec, "delta", 0.05))
    tm = losses.terms(est, jnp.asarray(ref, est.dtype), spec.kind, pairs)
    if raw is not None:
        tm = {k: v / raw[k] for k, v in tm.items()}
    return losses.weighted(tm, w)


class _How(NamedTuple):
    """The static part of a fit's loss, hashable (part of the compiled step's key):
    ``spec`` (a loss object) or ``loss`` (a callable of the smoothed arrays), and
    ``members``: each padded batch's runs (:func:`~dqjax.tune.runs.packs`), or ``None``
    (run by run)."""

    spec: losses.Loss | None
    loss: Callable | None
    members: tuple[tuple[int, ...], ...] | None


def _data(runs: list[Run], pk: list[Pack] | None, raws: list, dtype: Any) -> dict[str, Any]:
    """The training data as a pytree of device arrays: arguments of the compiled step,
    not constants in it, so that one program serves every run of the same shapes. The
    timestamps become offsets from each trajectory's first sample in float64 first (epoch
    seconds do not survive float32)."""

    def offsets(t: Any) -> Any:
        if t is None:
            return None
        t = np.asarray(t, np.float64)
        return device_array(np.asarray(t - t[..., :1], dtype))

    dev = lambda x: jax.tree_util.tree_map(device_array, x)  # no program per shape
    rs = [dict(Q=dev(r.Q), t=offsets(r.t), idx=dev(r.idx), ref=dev(r.ref), pairs=dev(r.pairs))
          for r in runs]  # fmt: skip
    packed = None
    if pk is not None:
        packed = [dict(Q=dev(p.Q), t=None if p.t is None else device_array(np.asarray(p.t, dtype)),
                       lengths=dev(p.lengths)) for p in pk]  # fmt: skip
    return dict(runs=rs, packs=packed, raws=jax.tree_util.tree_map(jnp.asarray, raws))


def _loss(f: Filter, data: dict[str, Any], idx: Array | None, how: _How) -> Array:
    """The training loss of ``f``: the mean of the runs' losses (``idx``: the trajectories
    of an array batch to use); padded batches smoothed one call each, each run scored on
    its row (the same loss as :func:`run_loss` run by run)."""
    runs, raws = data["runs"], data["raws"]
    if how.loss is not None:  # a callable of the smoothed arrays
        r = runs[0]
        Q, t, ref = r["Q"], r["t"], r["ref"]
        if idx is not None:
            Q, ref, t = Q[idx], ref[idx], None if t is None else t[idx]
        return how.loss(smooth(Q, f, timestamps=t), ref)
    vals = []
    if how.members is not None:
        for p, members in zip(data["packs"], how.members, strict=True):
            S = smooth(p["Q"], f, timestamps=p["t"], lengths=p["lengths"])
            for k, i in enumerate(members):
                r = runs[i]
                vals.append(_scored(S[k : k + 1, r["idx"]], r["ref"], r["pairs"], how.spec,
                                    raws[i]))  # fmt: skip
        return sum(vals) / len(vals)
    for r, raw in zip(runs, raws, strict=True):
        Q, t, ref = r["Q"], r["t"], r["ref"]
        if idx is not None:
            Q, ref, t = Q[idx], ref[idx], None if t is None else t[idx]
        est = smooth(Q, f, timestamps=t)[..., r["idx"], :]
        vals.append(_scored(est, ref, r["pairs"], how.spec, raw))
    return sum(vals) / len(vals)


def _step(
    f: Filter, state: Any, data: dict, mask: Any, idx: Array | None, how: _How,
    opt: optax.GradientTransformation,
) -> tuple[Array, Filter, Any]:  # fmt: skip
    """One optimisation step, compiled once per filter structure, loss, optimizer and data
    shapes (:func:`fit`): the loss of ``f``, the next filter (``mask``: ``0`` where a leaf
    is held, :func:`~dqjax.tune.masks.held`) and the optimizer's next state."""
    val, g = jax.value_and_grad(_loss)(f, data, idx, how)
    updates, state = opt.update(g, state, f)
    if mask is not None:
        updates = jax.tree_util.tree_map(lambda u, m: u * m, updates, mask)
    return val, optax.apply_updates(f, updates).project(), state


@functools.cache
def _default_optimizer(rate: float = LEARNING_RATE) -> optax.GradientTransformation:
    """``optax.adam(rate)``, one object per rate (the compiled step's key holds it)."""
    return optax.adam(rate)


def _raw_terms(run: Run, kind: str, dtype: Any) -> dict[str, Any]:
    """The loss terms of the raw estimate (the normalisers), floored away from zero."""
    est = jnp.asarray(run.Q[..., run.idx, :], dtype)
    # one compiled program (an eager call compiles each of its operations apart)
    terms = compiled.jit(losses.terms, static_argnames=("kind",))
    tm = terms(est, jnp.asarray(run.ref, dtype), kind=kind, pairs=run.pairs)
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
      progress: show a progress bar (tqdm) in a notebook or on a terminal (never into a
        pipe or a log).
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
    optimizer = optimizer or _default_optimizer()
    mask = held(filt, freeze)
    raws = [_raw_terms(r, kind, dtype) if kind in ("rpe", "ate") else None for r in runs]
    B = runs[0].Q.shape[0]
    # trajectories of their own lengths: padded batches, one per length bucket (runs.packs)
    pk = packs(runs) if len(runs) > 1 and not callable(loss) else None
    how = _How(spec, loss if spec is None else None,
               None if pk is None else tuple(p.members for p in pk))  # fmt: skip
    data = _data(runs, pk, raws, dtype)
    if batch_size is not None and key is None:
        key = jax.random.PRNGKey(0)
    # one compiled step (loss, gradient, update), kept across calls (compiled.KERNELS);
    # the last filter's loss on the whole batch is one more call of it
    options = filt.compiler_options + compiled.TRACED
    step = compiled.jit(_step, options, ("how", "opt"))
    opt_state = optimizer.init(filt)
    hist: list[float] = []
    secs: list[float] = []
    bar = _progress(progress, steps, filt)
    for _ in range(steps):
        t0 = time.perf_counter()
        idx = None  # every trajectory
        if batch_size is not None:
            key, sub = jax.random.split(key)
            idx = jax.random.choice(sub, B, (min(batch_size, B),), replace=False)
        val, new, opt_state = step(filt, opt_state, data, mask, idx, how=how, opt=optimizer)
        val = float(val)  # waits for the step
        secs.append(time.perf_counter() - t0)
        if not np.isfinite(val):
            raise FloatingPointError(f"fit: the loss became {val} at step {len(hist)}")
        hist.append(val)
        filt = new
        _show(bar, val, filt)
    if bar is not None:
        bar.close()
    if batch_size is None:
        hist.append(float(step(filt, opt_state, data, mask, None, how=how, opt=optimizer)[0]))
    else:  # the steps saw minibatches: the whole batch is another program
        whole = compiled.jit(_loss, options, ("how",))
        hist.append(float(whole(filt, data, None, how=how)))
    return FitResult(filt, np.asarray(hist), np.asarray(secs))


def _progress(progress: bool, steps: int, filt: Filter) -> Any:
    """The progress bar of :func:`fit` (tqdm), or ``None``: in a notebook, or on a terminal
    (none into a pipe or a log file)."""
    if not progress:
        return None
    from tqdm.auto import tqdm
    from tqdm.notebook import tqdm_notebook

    shown = issubclass(tqdm, tqdm_notebook) or sys.stderr.isatty()
    if not shown:
        return None
    return tqdm(total=steps, desc=f"tune {type(filt).__name__}", leave=False)


def _show(bar: Any, val: float, filt: Filter) -> None:
    """One step on the progress bar: the loss, and a soft window's size."""
    if bar is None:
        return
    bar.update(1)
    h = getattr(getattr(filt, "window", None), "h", None)
    post = {"loss": f"{val:.3e}"}
    if h is not None:
        post["window"] = f"{2 * float(h) + 1:.1f}"
    bar.set_postfix(post)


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
