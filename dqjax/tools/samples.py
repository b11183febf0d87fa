"""Real sample data shipped inside the package: a real estimate and its ground truth that
every clone and wheel has, for examples, ``dqjax demo --real`` and quick tests.

``mh04`` (the default): EuRoC MAV MH_04_difficult, a monocular visual-inertial SLAM system's
real-time poses (run 0, 20 Hz, 1,347 poses over 67 s) and the motion-capture ground truth
nearest to each of them (within 10 ms). Source, attribution and licence (MIT, from
``rpg_trajectory_evaluation``; the EuRoC MAV dataset, Burri et al. 2016):
``dqjax/data/README.md``, :func:`about`.
"""

from __future__ import annotations

import os
from typing import NamedTuple

from .io import PoseFile, read_tum

__all__ = ["NAMES", "Sample", "path", "load", "about"]

_DATA = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data")
NAMES = {"mh04": ("mh04_slam_realtime_estimate.tum", "mh04_groundtruth.tum")}
"""Each sample's name and its files (estimate, ground truth) in ``dqjax/data``."""


class Sample(NamedTuple):
    """A sample: the ``estimate`` and its ``truth`` (:class:`~dqjax.io.PoseFile`, TUM) and
    the paths they were read from."""

    estimate: PoseFile
    truth: PoseFile
    estimate_path: str
    truth_path: str


def _check(name: str) -> tuple[str, str]:
    if name not in NAMES:
        raise ValueError(f"no sample named {name!r} (there are: {', '.join(NAMES)})")
    return NAMES[name]


def path(name: str = "mh04", which: str = "estimate") -> str:
    """The path of a sample's ``estimate`` or ``truth`` file (TUM), inside the package."""
    est, gt = _check(name)
    if which not in ("estimate", "truth"):
        raise ValueError(f"which must be 'estimate' or 'truth', got {which!r}")
    return os.path.join(_DATA, est if which == "estimate" else gt)


def load(name: str = "mh04") -> Sample:
    """A sample read: its estimate and ground truth (:class:`Sample`)."""
    p, g = path(name, "estimate"), path(name, "truth")
    return Sample(read_tum(p), read_tum(g), p, g)


def about() -> str:
    """The samples' description, source and licence (``dqjax/data/README.md``)."""
    with open(os.path.join(_DATA, "README.md"), encoding="utf-8") as f:
        return f.read()
