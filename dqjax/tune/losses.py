"""The losses :func:`dqjax.tune.fit` minimises, over smoothed estimates ``est`` and the
ground truth ``truth`` at the matched samples (``(B, M, 8)`` each):

- ``"abs"`` (alias ``"mse"``): mean squared rotation angle (radians^2) plus
  ``translation_weight`` times the mean squared translation error (length units^2), pose by
  pose: for data in the truth's own frame (the synthetic protocol); ``"huber"`` its robust
  form;
- ``"rpe"``: relative pose errors over index pairs ``(i, j)``: the rotation angle and the
  translation of ``(truth_i^-1 truth_j)^-1 (est_i^-1 est_j)``, squared and averaged per
  delta; invariant to the estimate's world frame and blind to its slow drift;
- ``"ate"``: mean squared position error after the rigid (Umeyama) alignment of the
  estimate to the truth. The alignment is held fixed under differentiation: it minimises the
  error, so by the envelope theorem its own derivative does not enter, and the gradient is
  exact.

:func:`normalised` divides each term by its value on the raw estimate, so that the training
loss of the raw estimate is 1 and the terms (rotation and translation, each delta) count
alike whatever their units.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import optax
from jaxtyping import Array, ArrayLike, Float

from ..filters import Filter
from ..geometry import algebra, align, dualquat
from ..smoothing import smooth

__all__ = ["KINDS", "pose_loss", "rpe_errors", "rpe_terms", "ate_term", "terms", "make_loss"]

KINDS = ("abs", "mse", "huber", "rpe", "ate")
"""The loss names :func:`make_loss` takes."""


def pose_loss(
    est: Float[Array, "*b N 8"],
    truth: Float[Array, "*b N 8"],
    kind: str = "mse",
    translation_weight: float = 1.0,
    huber_delta: float = 0.05,
) -> Array:
    """Mean squared (or Huber) rotation angle plus weighted translation error, pose by pose."""
    ang, dist = dualquat.distance(est, truth)
    if kind in ("mse", "abs"):
        return jnp.mean(ang**2) + translation_weight * jnp.mean(dist**2)
    if kind == "huber":
        hub = lambda x: jnp.mean(optax.losses.huber_loss(x, delta=huber_delta))
        return hub(ang) + translation_weight * hub(dist)
    raise ValueError(f"pose_loss: kind must be 'mse', 'abs' or 'huber', got {kind!r}")


def rpe_errors(
    est: Float[Array, "*b M 8"], truth: Float[Array, "*b M 8"], i: Any, j: Any
) -> tuple[Array, Array]:
    """The relative pose error of each index pair ``(i_k, j_k)``: the rotation angle
    (radians) and translation distance of ``(truth_i^-1 truth_j)^-1 (est_i^-1 est_j)``,
    shape ``(*b, K)``."""
    return algebra.relative_errors(jnp.asarray(est), jnp.asarray(truth), i, j)


def rpe_terms(
    est: Float[Array, "B M 8"],
    truth: Float[Array, "B M 8"],
    pairs: dict[str, tuple[Any, Any]],
) -> dict[str, Array]:
    """``{"<delta> rotation": mean angle^2, "<delta> translation": mean distance^2}`` of
    the relative pose error (:func:`rpe_errors`) over each delta's index pairs."""
    out = {}
    for name, (i, j) in pairs.items():
        ang, dist = rpe_errors(est, truth, i, j)
        out[f"{name} rotation"] = jnp.mean(ang**2)
        out[f"{name} translation"] = jnp.mean(dist**2)
    return out


def ate_term(est: Float[Array, "B M 8"], truth: Float[Array, "B M 8"]) -> Array:
    """Mean squared position error after aligning each estimate rigidly to its truth (the
    alignment held fixed under differentiation, module doc)."""
    pe, pr = dualquat.translation(est), dualquat.translation(truth)

    def one(p: Array, q: Array) -> Array:
        _, R, c = jax.lax.stop_gradient(align.umeyama(p, q))
        return jnp.mean(jnp.sum((p @ R.T + c - q) ** 2, axis=-1))

    return jnp.mean(jax.vmap(one)(pe, pr))


def terms(
    est: Float[Array, "B M 8"],
    truth: Float[Array, "B M 8"],
    kind: str,
    pairs: dict[str, tuple[Any, Any]] | None = None,
) -> dict[str, Array]:
    """The named terms of a loss ``kind`` (``"rpe"``, ``"ate"``, ``"abs"``)."""
    if kind == "rpe":
        return rpe_terms(est, truth, pairs or {})
    if kind == "ate":
        return {"ate": ate_term(est, truth)}
    if kind in ("abs", "mse"):
        ang, dist = dualquat.distance(est, truth)
        return {"rotation": jnp.mean(ang**2), "translation": jnp.mean(dist**2)}
    raise ValueError(f"loss: kind must be one of {KINDS}, got {kind!r}")


def weighted(t: dict[str, Array], translation_weight: float) -> Array:
    """Rotation terms plus ``translation_weight`` times translation terms, averaged."""
    w = {k: (translation_weight if k.endswith("translation") else 1.0) for k in t}
    return sum(w[k] * v for k, v in t.items()) / sum(w.values())


def make_loss(
    loss: str | Callable = "mse",
    *,
    translation_weight: float = 1.0,
    huber_delta: float = 0.05,
    timestamps: ArrayLike | None = None,
) -> Callable[..., Array]:
    """``loss_fn(filt, noisy, truth, timestamps=timestamps)``: the pose-by-pose loss
    (``"mse"``/``"abs"``, ``"huber"``, or a callable ``loss(est, truth) -> scalar``) of
    ``smooth(noisy, filt)`` against ``truth`` of the same shape; usable on its own."""
    if not callable(loss) and loss not in ("mse", "abs", "huber"):
        raise ValueError(
            f"make_loss: loss must be 'mse', 'abs', 'huber' or a callable, got {loss!r}"
        )
    default_t = timestamps

    def loss_fn(filt: Filter, noisy: Array, truth: Array, timestamps: Any = default_t) -> Array:
        est = smooth(noisy, filt, timestamps=timestamps)
        if callable(loss):
            return loss(est, truth)
        return pose_loss(est, truth, loss, translation_weight, huber_delta)

    return loss_fn
