"""Learning filters from ground truth: :func:`fit` (the loop), :mod:`~dqjax.tune.losses`
(pose-by-pose, relative and absolute trajectory errors) and :mod:`~dqjax.tune.runs`
(estimates and ground truths matched by time)."""

from . import losses, runs
from .loop import FitResult, fit, run_loss
from .losses import make_loss, pose_loss
from .runs import Run, match

__all__ = [
    "FitResult",
    "Run",
    "fit",
    "losses",
    "make_loss",
    "match",
    "pose_loss",
    "run_loss",
    "runs",
]
