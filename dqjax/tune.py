"""Learn the filter's hyperparameters from ground truth by gradient descent (optax).

``fit(noisy, truth)`` minimises, over a :class:`dqjax.SmootherParams`, the error of
``smooth(noisy, params=p)`` against ``truth``: by default the mean squared rotation angle
(radians^2) plus ``translation_weight`` times the mean squared translation error (length
units^2); ``loss="huber"`` is the robust alternative. The loss is evaluated over the whole
batch of trajectories at once (``smooth`` handles the batch axis), the step is jitted, and
``smooth(noisy, method=..., space=..., params=result.params)`` evaluates exactly what the
loop optimised.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jaxtyping import Array, ArrayLike, Float

from . import dualquat
from .params import SmootherParams
from .smooth import smooth

__all__ = ["FitResult", "fit", "make_loss", "pose_loss"]


class FitResult(NamedTuple):
    """``params``: the parameters after the last step; ``history``: the training loss before
    each step and, last, the loss of ``params`` on the whole training batch (``steps + 1``
    values): ``smooth(noisy, params=params)`` reproduces ``history[-1]``; ``seconds``: wall
    time of each step (``steps`` values; the first includes compilation)."""

    params: SmootherParams
    history: np.ndarray
    seconds: np.ndarray | None = None

    @property
    def window(self) -> int:
        """The learned window as an odd integer."""
        return self.params.window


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
    method: str = "loess",
    space: str = "dual",
    *,
    loss: str | Callable = "mse",
    translation_weight: float = 1.0,
    huber_delta: float = 0.05,
    **smooth_kw: Any,
) -> Callable[[SmootherParams, Array, Array], Array]:
    """``loss_fn(params, noisy, truth)`` for :func:`fit`, also usable on its own."""

    def loss_fn(params: SmootherParams, noisy: Array, truth: Array) -> Array:
        est = smooth(noisy, method=method, space=space, params=params, **smooth_kw)
        if callable(loss):
            return loss(est, truth)
        return pose_loss(est, truth, loss, translation_weight, huber_delta)

    return loss_fn


def fit(
    noisy: Float[ArrayLike, "*B N 8"],
    truth: Float[ArrayLike, "*B N 8"],
    *,
    method: str = "loess",
    space: str = "dual",
    init: SmootherParams | None = None,
    steps: int = 150,
    optimizer: optax.GradientTransformation | None = None,
    loss: str | Callable = "mse",
    translation_weight: float = 1.0,
    huber_delta: float = 0.05,
    max_window: int = 41,
    batch_size: int | None = None,
    key: Array | None = None,
    progress: bool = True,
    freeze: Sequence[str] = (),
    **smooth_kw: Any,
) -> FitResult:
    """Tune :class:`SmootherParams` on trajectories ``noisy``/``truth`` ``(B, N, 8)`` (or one
    ``(N, 8)``).

    Args:
      init: starting parameters; default ``SmootherParams.create(19, max_window=max_window)``
        (the defaults of :func:`dqjax.smooth`).
      steps: optimisation steps (default 150).
      optimizer: an optax transformation; default ``optax.adam(0.05)``.
      loss: ``"mse"``, ``"huber"`` or a callable ``loss(est, truth) -> scalar``.
      batch_size, key: sample ``batch_size`` trajectories per step with ``key`` (default:
        the whole batch every step).
      progress: show a progress bar (tqdm).
      freeze: names of :class:`SmootherParams` leaves to hold at their ``init`` values
        (e.g. ``("placement",)`` to tune only the paper's knobs).
      **smooth_kw: passed to :func:`dqjax.smooth` (``iters``, ``delta``, ``causal``, ...).
    """
    noisy, truth = jnp.asarray(noisy), jnp.asarray(truth)
    if noisy.shape != truth.shape:
        raise ValueError(f"fit: noisy {noisy.shape} and truth {truth.shape} differ in shape")
    if noisy.ndim == 2:
        noisy, truth = noisy[None], truth[None]
    if noisy.ndim != 3 or noisy.shape[-1] != 8:
        raise ValueError(f"fit: need (B, N, 8) trajectories, got {noisy.shape}")
    # validate once outside the trace (NaN, unit norm, lengths)
    smooth(noisy[:1], method=method, space=space, window=3, **smooth_kw)
    if init is None:
        # loess: no metric prior by default (D = 0), as in smooth(method="loess")
        metric = np.zeros((6, 6)) if method == "loess" else None
        init = SmootherParams.create(19, max_window=max_window, metric=metric, dtype=noisy.dtype)
    if 2 * init.max_half + 1 > noisy.shape[1]:
        raise ValueError(
            f"fit: the maximum window ({2 * init.max_half + 1}) is longer than the "
            f"trajectories (N = {noisy.shape[1]})"
        )
    optimizer = optimizer or optax.adam(0.05)
    optimizer = _frozen(optimizer, init, freeze)
    loss_fn = make_loss(
        method,
        space,
        loss=loss,
        translation_weight=translation_weight,
        huber_delta=huber_delta,
        **smooth_kw,
    )
    B = noisy.shape[0]
    if batch_size is not None and key is None:
        key = jax.random.PRNGKey(0)

    @jax.jit
    def step(params, opt_state, idx):
        val, g = jax.value_and_grad(loss_fn)(params, noisy[idx], truth[idx])
        updates, opt_state = optimizer.update(g, opt_state, params)
        return optax.apply_updates(params, updates), opt_state, val

    full = jnp.arange(B)
    params, opt_state = init, optimizer.init(init)
    hist = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=steps, desc=f"tune {method}/{space}", leave=False)
    secs = []
    for _ in range(steps):
        t0 = time.perf_counter()
        if batch_size is not None:
            key, sub = jax.random.split(key)
            idx = jax.random.choice(sub, B, (min(batch_size, B),), replace=False)
        else:
            idx = full
        new, opt_state, val = step(params, opt_state, idx)
        val = float(val)  # waits for the step
        secs.append(time.perf_counter() - t0)
        if not np.isfinite(val):
            raise FloatingPointError(f"fit: the loss became {val} at step {len(hist)}")
        hist.append(val)
        params = new
        if bar is not None:
            bar.update(1)
            bar.set_postfix(loss=f"{val:.3e}", window=f"{2 * float(params.h) + 1:.1f}")
    if bar is not None:
        bar.close()
    hist.append(float(jax.jit(loss_fn)(params, noisy, truth)))
    return FitResult(params, np.asarray(hist), np.asarray(secs))


def _frozen(
    opt: optax.GradientTransformation, init: SmootherParams, freeze: Sequence[str]
) -> optax.GradientTransformation:
    """``opt`` on every leaf but those named in ``freeze``, which get zero updates."""
    if isinstance(freeze, str):
        freeze = (freeze,)
    names = {f.name for f in dataclasses.fields(SmootherParams) if not f.metadata.get("static")}
    bad = sorted(set(freeze) - names)
    if bad:
        raise ValueError(f"fit: freeze names unknown leaves {bad}; the leaves are {sorted(names)}")
    if not freeze:
        return opt
    which = {n: ("frozen" if n in freeze else "train") for n in names}
    labels = dataclasses.replace(init, **which)
    return optax.multi_transform({"train": opt, "frozen": optax.set_to_zero()}, labels)
