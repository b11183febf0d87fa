"""Learn a filter's leaves from ground truth by gradient descent (optax).

``fit(filt, noisy, truth)`` minimises the error of ``smooth(noisy, f)`` against ``truth``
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
estimate (the raw input scores 1). The loss is evaluated over all the training data at once,
the step is jitted, and ``result.history[-1]`` is the loss of ``result.filter``.

A filter's window is learned when it is learnable (``IRLS(max_window=31)``, or
``filt.learnable(31)``; for loess, ``bandwidth=`` with ``max_window=``); a fixed window stays
fixed.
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
from ..smoothing import smooth
from . import losses
from .runs import MATCH_TOL, Run, pairs, runs_from

__all__ = ["FitResult", "fit", "run_loss"]


class FitResult(NamedTuple):
    """``filter``: the filter after the last step; ``history``: the training loss before
    each step and, last, the loss of ``filter`` on the whole training batch (``steps + 1``
    values): ``smooth(noisy, filter)`` reproduces ``history[-1]``; ``seconds``: wall time of
    each step (``steps`` values; the first includes compilation)."""

    filter: Filter
    history: np.ndarray
    seconds: np.ndarray

    @property
    def window(self) -> int:
        """The learned window as an odd integer."""
        return self.filter.window


def run_loss(
    filt: Filter,
    run: Run,
    kind: str = "rpe",
    translation_weight: float = 1.0,
    huber_delta: float = 0.05,
    raw: dict[str, Any] | None = None,
    batch: Array | None = None,
) -> Array:
    """The loss ``kind`` of ``smooth(run.Q, filt)`` on one :class:`~dqjax.tune.runs.Run`
    (``batch``: indices of the trajectories to use); with ``raw`` (the terms of the raw
    estimate) each term is divided by its raw value."""
    Q, t, truth = run.Q, run.t, run.truth
    if t is not None:  # offsets in float64 first: epoch seconds do not survive float32
        t = np.asarray(t, np.float64)
        t = t - t[..., :1]
    if batch is not None:
        Q, truth = jnp.asarray(Q)[batch], jnp.asarray(truth)[batch]
        t = None if t is None else jnp.asarray(t)[batch]
    est = smooth(Q, filt, timestamps=t)[..., run.idx, :]
    if kind in ("huber", "abs", "mse"):  # pose by pose: rotation + weighted translation
        return losses.pose_loss(est, truth, kind, translation_weight, huber_delta)
    tm = losses.terms(est, jnp.asarray(truth, est.dtype), kind, run.pairs)
    if raw is not None:
        tm = {k: v / raw[k] for k, v in tm.items()}
    return losses.weighted(tm, translation_weight)


def _raw_terms(run: Run, kind: str, dtype: Any) -> dict[str, Any]:
    """The loss terms of the raw estimate (the normalisers), floored away from zero."""
    est = jnp.asarray(run.Q[..., run.idx, :], dtype)
    tm = losses.terms(est, jnp.asarray(run.truth, dtype), kind, run.pairs)
    return {k: np.maximum(float(v), float(jnp.finfo(dtype).tiny) * 1e6) for k, v in tm.items()}


def _array_run(
    noisy: Any, truth: Any, timestamps: Any, kind: str, frames: Sequence[int], seconds: Any
) -> Run:
    """Arrays ``(B, N, 8)`` in the truth's frame as one batched run (every sample matched)."""
    noisy, _, _ = prepare(noisy, func="fit")
    truth, _, _ = prepare(truth, func="fit")
    if noisy.shape != truth.shape:
        raise ValueError(f"fit: noisy {noisy.shape} and truth {truth.shape} differ in shape")
    if noisy.ndim == 2:
        noisy, truth = noisy[None], truth[None]
    if noisy.ndim != 3:
        raise ValueError(f"fit: need (B, N, 8) trajectories, got {noisy.shape}")
    ts = None
    if timestamps is not None:
        ts = np.broadcast_to(np.asarray(timestamps, np.float64), noisy.shape[:-1])
        prepare(noisy, ts, func="fit")  # checks the timestamps
    n = noisy.shape[1]
    pr: dict[str, Any] = {}
    if kind == "rpe":
        if ts is not None and not np.all(ts == ts[:1]):
            raise ValueError(
                "fit: loss='rpe' on a batch needs the same timestamps for every trajectory; "
                "pass a list of (t, Q) trajectories instead"
            )
        pr = pairs(None if ts is None else ts[0], n, frames, seconds if ts is not None else ())
    return Run(noisy, ts, np.arange(n), truth, pr)


def fit(
    filt: Filter,
    noisy: Float[ArrayLike, "*B N 8"] | Sequence[Any],
    truth: Float[ArrayLike, "*B N 8"] | Sequence[Any],
    *,
    timestamps: Float[ArrayLike, "*B N"] | None = None,
    steps: int = 150,
    optimizer: optax.GradientTransformation | None = None,
    loss: str | Callable | None = None,
    translation_weight: float = 1.0,
    huber_delta: float = 0.05,
    batch_size: int | None = None,
    key: Array | None = None,
    progress: bool = True,
    freeze: Sequence[str] = (),
    match_tol: float = MATCH_TOL,
    rpe_frames: Sequence[int] = (1,),
    rpe_seconds: Sequence[float] | None = None,
) -> FitResult:
    """Tune the leaves of ``filt`` on training data (module doc).

    Args:
      filt: the starting filter (e.g. ``dqjax.filters.IRLS(max_window=31)``).
      noisy, truth: arrays ``(B, N, 8)`` (or one ``(N, 8)``) of the same shape, or lists of
        trajectories (``(t, Q)`` pairs or :class:`~dqjax.io.PoseFile`), one truth per
        estimate.
      timestamps: ``(B, N)`` or ``(N,)`` seconds of array ``noisy``.
      steps: optimisation steps (default 150).
      optimizer: an optax transformation; default ``optax.adam(0.05)``.
      loss: ``"rpe"`` (default for trajectories), ``"ate"``, ``"abs"`` (default for arrays;
        alias ``"mse"``), ``"huber"``, or a callable ``loss(est, truth) -> scalar`` (arrays).
      translation_weight: weight of the translation terms against the rotation terms.
      batch_size, key: sample ``batch_size`` trajectories of an array batch per step with
        ``key`` (default: the whole batch every step).
      progress: show a progress bar (tqdm).
      freeze: names of leaves (``filt.leaf_names``) to hold at their starting values, or
        of one element (``"blend[0]"``: keep the rotation's blend).
      match_tol: seconds within which an estimate sample is matched to the nearest
        ground-truth sample (trajectories).
      rpe_frames, rpe_seconds: the RPE deltas, in matched frames and in seconds (default
        1 frame, and 1 s where there are timestamps).
    """
    if not isinstance(filt, Filter):
        raise TypeError(f"fit: filt must be a dqjax.filters filter, got {type(filt)!r}")
    kind, runs, dtype = _training_runs(noisy, truth, timestamps, loss, match_tol, rpe_frames,
                                       rpe_seconds)  # fmt: skip
    if batch_size is not None and len(runs) > 1:
        raise ValueError("fit: batch_size samples an array batch; give arrays (B, N, 8)")
    filt = filt.astype(dtype)
    optimizer = _frozen(optimizer or optax.adam(0.05), filt, freeze)
    raws = [_raw_terms(r, kind, dtype) if kind in ("rpe", "ate") else None for r in runs]
    B = runs[0].Q.shape[0]
    if batch_size is not None and key is None:
        key = jax.random.PRNGKey(0)

    def total(f: Filter, idx: Array | None) -> Array:
        if callable(loss):
            r = runs[0]
            t = None if r.t is None else r.t - r.t[..., :1]
            t = t if idx is None or t is None else jnp.asarray(t, dtype)[idx]
            idx = slice(None) if idx is None else idx
            return loss(smooth(jnp.asarray(r.Q)[idx], f, timestamps=t), jnp.asarray(r.truth)[idx])
        vals = [
            run_loss(f, r, kind, translation_weight, huber_delta, raw, idx)
            for r, raw in zip(runs, raws, strict=True)
        ]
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
            h = getattr(filt, "h", None)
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
    noisy: Any,
    truth: Any,
    timestamps: Any,
    loss: Any,
    match_tol: float,
    rpe_frames: Sequence[int],
    rpe_seconds: Sequence[float] | None,
) -> tuple[str, list[Run], Any]:
    """:func:`fit`'s data as :class:`~dqjax.tune.runs.Run` batches: the loss kind (the
    default ``"rpe"`` for trajectories, ``"abs"`` for arrays), the runs and their dtype."""
    lists = isinstance(noisy, (list, tuple)) and not _is_pose_array(noisy)
    kind = loss if isinstance(loss, str) else ("rpe" if lists else "abs")
    if isinstance(loss, str) and loss not in losses.KINDS:
        raise ValueError(f"fit: loss must be one of {losses.KINDS} or a callable, got {loss!r}")
    seconds = (1.0,) if rpe_seconds is None else rpe_seconds
    if not lists:
        runs = [_array_run(noisy, truth, timestamps, kind, rpe_frames, seconds)]
        return kind, runs, runs[0].Q.dtype
    if callable(loss):
        raise ValueError("fit: a callable loss needs arrays of the same shape")
    if timestamps is not None:
        raise ValueError("fit: trajectories carry their own timestamps (t, Q)")
    runs = runs_from(noisy, truth, match_tol, rpe_frames, seconds)
    dtype = jnp.result_type(float)
    runs = [r._replace(Q=np.asarray(prepare(r.Q, r.t, func="fit")[0], dtype)) for r in runs]
    return kind, runs, dtype


def _is_pose_array(x: Sequence[Any]) -> bool:
    """A nested list of numbers (an array written as lists), not a list of trajectories."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return False
    return a.ndim >= 2 and a.shape[-1] == 8


def _frozen(
    opt: optax.GradientTransformation, filt: Filter, freeze: Sequence[str]
) -> optax.GradientTransformation:
    """``opt`` with zero updates for the leaves named in ``freeze``: a leaf's name, or one
    element of it, ``"blend[0]"`` (the rotation's blend)."""
    if isinstance(freeze, str):
        freeze = (freeze,)
    names = set(filt.leaf_names)
    mask = {n: np.ones(np.shape(getattr(filt, n))) for n in names}
    for item in freeze:
        name, _, rest = item.partition("[")
        if name not in names:
            raise ValueError(
                f"fit: freeze names unknown leaves [{item!r}]; the leaves of "
                f"{type(filt).__name__} are {sorted(names)}"
            )
        if not rest:
            mask[name][...] = 0
            continue
        try:
            k = int(rest.rstrip("]"))
            mask[name][k] = 0
        except (ValueError, IndexError):
            raise ValueError(f"fit: freeze {item!r}: {name} has shape {mask[name].shape}") from None
    if not freeze:
        return opt
    tree = filt.replace(**{n: jnp.asarray(m, getattr(filt, n).dtype) for n, m in mask.items()})
    zero = optax.stateless(lambda u, _: jax.tree_util.tree_map(lambda a, b: a * b, u, tree))
    return optax.chain(opt, zero)
