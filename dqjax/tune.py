"""Learn a filter's leaves from ground truth by gradient descent (optax).

``fit(filt, noisy, truth)`` minimises the error of ``smooth(noisy, f)`` against ``truth`` over
the filter's array leaves (``jax.grad`` of a loss of ``smooth(Q, f)`` is a filter-shaped
pytree, and ``optax.apply_updates`` gives the next filter): by default the mean squared
rotation angle (radians^2) plus ``translation_weight`` times the mean squared translation
error (length units^2); ``loss="huber"`` is the robust alternative. The loss is evaluated over
the whole batch of trajectories at once, the step is jitted, and ``smooth(noisy,
result.filter)`` evaluates exactly what the loop optimised.

A filter's window is learned when it is learnable (``IRLS(max_window=31)``, or
``filt.learnable(31)``); a fixed window stays fixed.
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

from .filters import Filter
from .geometry import dualquat
from .smoothing import prepare, smooth

__all__ = ["FitResult", "fit", "make_loss", "pose_loss"]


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


def pose_loss(
    est: Float[Array, "*b N 8"],
    truth: Float[Array, "*b N 8"],
    kind: str = "mse",
    translation_weight: float = 1.0,
    huber_delta: float = 0.05,
) -> Array:
    """Mean squared (or Huber) rotation angle plus weighted translation error."""
    ang, dist = dualquat.distance(est, truth)
    if kind == "mse":
        return jnp.mean(ang**2) + translation_weight * jnp.mean(dist**2)
    if kind == "huber":
        hub = lambda x: jnp.mean(optax.losses.huber_loss(x, delta=huber_delta))
        return hub(ang) + translation_weight * hub(dist)
    raise ValueError(f"pose_loss: kind must be 'mse' or 'huber', got {kind!r}")


def make_loss(
    loss: str | Callable = "mse",
    *,
    translation_weight: float = 1.0,
    huber_delta: float = 0.05,
    timestamps: ArrayLike | None = None,
) -> Callable[..., Array]:
    """``loss_fn(filt, noisy, truth, timestamps=timestamps)`` for :func:`fit`, also usable
    on its own."""
    if not callable(loss) and loss not in ("mse", "huber"):
        raise ValueError(f"make_loss: loss must be 'mse', 'huber' or a callable, got {loss!r}")
    default_t = timestamps

    def loss_fn(filt: Filter, noisy: Array, truth: Array, timestamps: Any = default_t) -> Array:
        est = smooth(noisy, filt, timestamps=timestamps)
        if callable(loss):
            return loss(est, truth)
        return pose_loss(est, truth, loss, translation_weight, huber_delta)

    return loss_fn


def fit(
    filt: Filter,
    noisy: Float[ArrayLike, "*B N 8"],
    truth: Float[ArrayLike, "*B N 8"],
    *,
    timestamps: Float[ArrayLike, "*B N"] | None = None,
    steps: int = 150,
    optimizer: optax.GradientTransformation | None = None,
    loss: str | Callable = "mse",
    translation_weight: float = 1.0,
    huber_delta: float = 0.05,
    batch_size: int | None = None,
    key: Array | None = None,
    progress: bool = True,
    freeze: Sequence[str] = (),
) -> FitResult:
    """Tune the leaves of ``filt`` on trajectories ``noisy``/``truth`` ``(B, N, 8)`` (or one
    ``(N, 8)``).

    Args:
      filt: the starting filter (e.g. ``dqjax.filters.IRLS(max_window=31)``).
      timestamps: ``(B, N)`` or ``(N,)`` seconds of ``noisy``, passed to :func:`dqjax.smooth`.
      steps: optimisation steps (default 150).
      optimizer: an optax transformation; default ``optax.adam(0.05)``.
      loss: ``"mse"``, ``"huber"`` or a callable ``loss(est, truth) -> scalar``.
      batch_size, key: sample ``batch_size`` trajectories per step with ``key`` (default:
        the whole batch every step).
      progress: show a progress bar (tqdm).
      freeze: names of leaves (``filt.leaf_names``) to hold at their starting values (e.g.
        ``("placement",)`` to tune only the paper's knobs).
    """
    if not isinstance(filt, Filter):
        raise TypeError(f"fit: filt must be a dqjax.filters filter, got {type(filt)!r}")
    noisy, _, _ = prepare(noisy, func="fit")
    truth, _, _ = prepare(truth, func="fit")
    if noisy.shape != truth.shape:
        raise ValueError(f"fit: noisy {noisy.shape} and truth {truth.shape} differ in shape")
    if noisy.ndim == 2:
        noisy, truth = noisy[None], truth[None]
    if noisy.ndim != 3:
        raise ValueError(f"fit: need (B, N, 8) trajectories, got {noisy.shape}")
    if timestamps is not None:
        ts = np.broadcast_to(np.asarray(timestamps, np.float64), noisy.shape[:-1])
        prepare(noisy, ts, func="fit")  # checks the timestamps
        timestamps = ts
    filt = filt.astype(noisy.dtype)
    optimizer = _frozen(optimizer or optax.adam(0.05), filt, freeze)
    loss_fn = make_loss(loss, translation_weight=translation_weight, huber_delta=huber_delta)
    B = noisy.shape[0]
    if batch_size is not None and key is None:
        key = jax.random.PRNGKey(0)
    t_all = None if timestamps is None else jnp.asarray(timestamps)

    def batch_loss(f: Filter, idx: Array) -> Array:
        t = None if t_all is None else t_all[idx]
        return loss_fn(f, noisy[idx], truth[idx], t)

    @jax.jit
    def step(f, opt_state, idx):
        val, g = jax.value_and_grad(batch_loss)(f, idx)
        updates, opt_state = optimizer.update(g, opt_state, f)
        return optax.apply_updates(f, updates), opt_state, val

    full = jnp.arange(B)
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
            idx = full
        new, opt_state, val = step(filt, opt_state, idx)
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
    hist.append(float(jax.jit(batch_loss)(filt, full)))
    return FitResult(filt, np.asarray(hist), np.asarray(secs))


def _frozen(
    opt: optax.GradientTransformation, filt: Filter, freeze: Sequence[str]
) -> optax.GradientTransformation:
    """``opt`` on every leaf but those named in ``freeze``, which get zero updates."""
    if isinstance(freeze, str):
        freeze = (freeze,)
    names = set(filt.leaf_names)
    bad = sorted(set(freeze) - names)
    if bad:
        raise ValueError(
            f"fit: freeze names unknown leaves {bad}; the leaves of {type(filt).__name__} "
            f"are {sorted(names)}"
        )
    if not freeze:
        return opt

    def label(path: Any, _: Any) -> str:
        return "frozen" if path[0].name in freeze else "train"

    labels = jax.tree_util.tree_map_with_path(label, filt)
    return optax.multi_transform({"train": opt, "frozen": optax.set_to_zero()}, labels)
