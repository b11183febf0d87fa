"""The losses :func:`dqjax.tune.fit` minimises, over smoothed estimates ``est`` and the
ground truth ``ref`` at the matched samples (``(B, M, 8)`` each), as small objects that
own their options (:class:`RPE`, :class:`ATE`, :class:`Abs`, :class:`Huber`; the names
``"rpe"``, ``"ate"``, ``"abs"``, ``"huber"`` are short for them with default options):

- ``"abs"`` (alias ``"mse"``): mean squared rotation angle (radians^2) plus
  ``translation_weight`` times the mean squared translation error (length units^2), pose by
  pose: for data in the truth's own frame (the synthetic protocol); ``"huber"`` its robust
  form;
- ``"rpe"``: relative pose errors over index pairs ``(i, j)``: the rotation angle and the
  translation of ``(ref_i^-1 ref_j)^-1 (est_i^-1 est_j)``, squared and averaged per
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

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import optax
from jaxtyping import Array, ArrayLike, Float

from ..engine import compiled
from ..filters import Filter
from ..geometry import algebra, align, dualquat
from ..smoothing import smooth

__all__ = [
    "KINDS",
    "Loss",
    "RPE",
    "ATE",
    "Abs",
    "Huber",
    "loss_of",
    "pose_loss",
    "rpe_errors",
    "rpe_terms",
    "ate_term",
    "terms",
    "make_loss",
]

KINDS = ("abs", "mse", "huber", "rpe", "ate")
"""The loss names (``"mse"`` is ``"abs"``)."""


@dataclasses.dataclass(frozen=True)
class Loss:
    """A loss of :func:`dqjax.tune.fit` (module doc): ``translation_weight`` weighs the
    translation terms against the rotation terms."""

    kind: ClassVar[str] = ""
    translation_weight: float = 1.0

    def __post_init__(self) -> None:
        w = self.translation_weight
        if not (isinstance(w, (int, float)) and not isinstance(w, bool) and w >= 0):
            raise ValueError(f"{type(self).__name__}: translation_weight must be >= 0, got {w!r}")


@dataclasses.dataclass(frozen=True)
class RPE(Loss):
    """The relative pose error over ``frames`` matched frames and ``seconds`` (default
    1 s where there are timestamps), each term divided by the raw estimate's."""

    kind: ClassVar[str] = "rpe"
    frames: Sequence[int] = (1,)
    seconds: Sequence[float] | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "frames", tuple(self.frames))
        if self.seconds is not None:
            object.__setattr__(self, "seconds", tuple(self.seconds))


@dataclasses.dataclass(frozen=True)
class ATE(Loss):
    """The mean squared position error after the rigid alignment, divided by the raw
    estimate's."""

    kind: ClassVar[str] = "ate"


@dataclasses.dataclass(frozen=True)
class Abs(Loss):
    """Pose by pose, in the truth's frame: mean squared angle plus weighted translation."""

    kind: ClassVar[str] = "abs"


@dataclasses.dataclass(frozen=True)
class Huber(Loss):
    """:class:`Abs` with the Huber loss of cut-off ``delta`` (radians, length units)."""

    kind: ClassVar[str] = "huber"
    delta: float = 0.05


_BY_NAME: dict[str, type[Loss]] = {"rpe": RPE, "ate": ATE, "abs": Abs, "mse": Abs, "huber": Huber}


def loss_of(loss: str | Loss | None, default: str = "abs", **options: Any) -> Loss:
    """The :class:`Loss` that ``loss`` names (``None``: ``default``), with ``options`` (the
    string form's: ``translation_weight``, ``huber_delta``, ``rpe_frames``,
    ``rpe_seconds``; ``None`` or absent: the loss's default)."""
    given = {k: v for k, v in options.items() if v is not None}
    if isinstance(loss, Loss):
        if given:
            raise ValueError(
                f"fit: {', '.join(sorted(given))} belong to the loss object: "
                f"{type(loss).__name__}(...)"
            )
        return loss
    name = default if loss is None else loss
    if name not in _BY_NAME:
        raise ValueError(f"fit: loss must be one of {KINDS}, a Loss or a callable, got {loss!r}")
    cls = _BY_NAME[name]
    rename = {"huber_delta": "delta", "rpe_frames": "frames", "rpe_seconds": "seconds"}
    fields = {f.name for f in dataclasses.fields(cls)}
    kw = {rename.get(k, k): v for k, v in given.items()}
    return cls(**{k: v for k, v in kw.items() if k in fields})


def pose_loss(
    est: Float[Array, "*b N 8"],
    ref: Float[Array, "*b N 8"],
    kind: str = "mse",
    translation_weight: float = 1.0,
    huber_delta: float = 0.05,
) -> Array:
    """Mean squared (or Huber) rotation angle plus weighted translation error, pose by pose
    (one compiled program, also under ``grad`` without ``jit``)."""
    if kind not in ("mse", "abs", "huber"):
        raise ValueError(f"pose_loss: kind must be 'mse', 'abs' or 'huber', got {kind!r}")
    return compiled.jit(_pose_loss, (), ("kind",))(est, ref, translation_weight, huber_delta,
                                                   kind=kind)  # fmt: skip


def _pose_loss(
    est: Array, ref: Array, translation_weight: Any, huber_delta: Any, kind: str
) -> Array:
    """:func:`pose_loss` (traced)."""
    ang, dist = dualquat.distance(est, ref)
    if kind in ("mse", "abs"):
        return jnp.mean(ang**2) + translation_weight * jnp.mean(dist**2)
    hub = lambda x: jnp.mean(optax.losses.huber_loss(x, delta=huber_delta))
    return hub(ang) + translation_weight * hub(dist)


def rpe_errors(
    est: Float[Array, "*b M 8"], ref: Float[Array, "*b M 8"], i: Any, j: Any
) -> tuple[Array, Array]:
    """The relative pose error of each index pair ``(i_k, j_k)``: the rotation angle
    (radians) and translation distance of ``(ref_i^-1 ref_j)^-1 (est_i^-1 est_j)``,
    shape ``(*b, K)``. One compiled program per shape (not one per operation)."""
    return compiled.jit(algebra.relative_errors)(est, ref, i, j)


def rpe_terms(
    est: Float[Array, "B M 8"],
    ref: Float[Array, "B M 8"],
    pairs: dict[str, tuple[Any, Any]],
) -> dict[str, Array]:
    """``{"<delta> rotation": mean angle^2, "<delta> translation": mean distance^2}`` of
    the relative pose error (:func:`rpe_errors`) over each delta's index pairs (one
    compiled program per shape)."""
    return compiled.jit(_rpe_terms)(est, ref, pairs)


def _rpe_terms(est: Array, ref: Array, pairs: dict[str, tuple[Any, Any]]) -> dict[str, Array]:
    out = {}
    for name, (i, j) in pairs.items():
        ang, dist = algebra.relative_errors(est, ref, i, j)
        out[f"{name} rotation"] = jnp.mean(ang**2)
        out[f"{name} translation"] = jnp.mean(dist**2)
    return out


def ate_term(est: Float[Array, "B M 8"], ref: Float[Array, "B M 8"]) -> Array:
    """Mean squared position error after aligning each estimate rigidly to its truth (the
    alignment held fixed under differentiation, module doc)."""
    pe, pr = dualquat.translation(est), dualquat.translation(ref)

    def one(p: Array, q: Array) -> Array:
        _, R, c = jax.lax.stop_gradient(align.umeyama(p, q))
        return jnp.mean(jnp.sum((p @ R.T + c - q) ** 2, axis=-1))

    return jnp.mean(jax.vmap(one)(pe, pr))


def terms(
    est: Float[Array, "B M 8"],
    ref: Float[Array, "B M 8"],
    kind: str,
    pairs: dict[str, tuple[Any, Any]] | None = None,
) -> dict[str, Array]:
    """The named terms of a loss ``kind`` (``"rpe"``, ``"ate"``, ``"abs"``)."""
    if kind == "rpe":
        return rpe_terms(est, ref, pairs or {})
    if kind == "ate":
        return {"ate": ate_term(est, ref)}
    if kind in ("abs", "mse"):
        ang, dist = dualquat.distance(est, ref)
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
    """``loss_fn(filt, est, ref, timestamps=timestamps)``: the pose-by-pose loss
    (``"mse"``/``"abs"``, ``"huber"``, or a callable ``loss(out, ref) -> scalar``) of
    ``out = smooth(est, filt)`` against ``ref`` of the same shape; usable on its own."""
    if not callable(loss) and loss not in ("mse", "abs", "huber"):
        raise ValueError(
            f"make_loss: loss must be 'mse', 'abs', 'huber' or a callable, got {loss!r}"
        )
    default_t = timestamps

    def loss_fn(filt: Filter, est: Array, ref: Array, timestamps: Any = default_t) -> Array:
        out = smooth(est, filt, timestamps=timestamps)
        if callable(loss):
            return loss(out, ref)
        return pose_loss(out, ref, loss, translation_weight, huber_delta)

    return loss_fn
