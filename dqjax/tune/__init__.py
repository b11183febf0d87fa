"""Learning filters from ground truth: :func:`fit` (the loop), :mod:`~dqjax.tune.losses`
(pose-by-pose, relative and absolute trajectory errors) and :mod:`~dqjax.tune.runs`
(estimates and ground truths matched by time; NumPy). Imported on first use, so that
:mod:`~dqjax.tune.runs` serves the NumPy evaluation without JAX or optax."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._lazy import attach
from .defaults import LEARNING_RATE, STEPS

_NAMES = {
    "losses": ".losses",
    "loop": ".loop",
    "masks": ".masks",
    "runs": ".runs",
    "start": ".start",
    "from_truth": ".start:from_truth",
    "FitResult": ".loop:FitResult",
    "fit": ".loop:fit",
    "run_loss": ".loop:run_loss",
    "make_loss": ".losses:make_loss",
    "Loss": ".losses:Loss",
    "RPE": ".losses:RPE",
    "ATE": ".losses:ATE",
    "Abs": ".losses:Abs",
    "Huber": ".losses:Huber",
    "pose_loss": ".losses:pose_loss",
    "Run": ".runs:Run",
    "match": ".runs:match",
}
__getattr__, __dir__ = attach(__name__, _NAMES)
__all__ = [
    "STEPS",
    "LEARNING_RATE",
    "FitResult",
    "Loss",
    "RPE",
    "ATE",
    "Abs",
    "Huber",
    "Run",
    "fit",
    "losses",
    "loop",
    "masks",
    "make_loss",
    "match",
    "pose_loss",
    "run_loss",
    "runs",
    "start",
    "from_truth",
]

if TYPE_CHECKING:
    from . import loop, losses, masks, runs, start
    from .loop import FitResult, fit, run_loss
    from .losses import ATE, RPE, Abs, Huber, Loss, make_loss, pose_loss
    from .runs import Run, match
    from .start import from_truth
