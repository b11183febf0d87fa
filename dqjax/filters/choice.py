"""The default's choice for one trajectory (:class:`Choice`): the two blocks' decisions
(:class:`~dqjax.chooser.decide.BlockChoice`) with the :class:`~dqjax.filters.Loess` that
applies them."""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..chooser.decide import BlockChoice
from .loess import Loess
from .windowing import Seconds

__all__ = ["Choice"]


class Choice(NamedTuple):
    """The choice for one trajectory: the :class:`Loess` ``filter`` that applies it, the
    ``rotation`` and ``translation`` :class:`BlockChoice`, the median time ``step`` and
    whether it had timestamps (``timed``: bandwidths in seconds, else in samples)."""

    filter: Loess
    rotation: BlockChoice
    translation: BlockChoice
    step: float
    timed: bool = True

    @property
    def unchanged(self) -> bool:
        """Whether both blocks are left as they are (the poses come out as they went in)."""
        return not (self.rotation.smoothed or self.translation.smoothed)

    def tunable(self, reach: float = 3.0) -> Loess:
        """The chosen filter as a starting point for :func:`dqjax.tune.fit`: the same
        bandwidths and blend, gathering ``reach`` times the wider bandwidth (9 to 41
        poses) so that the bandwidths can grow."""
        bw = self.filter.window.bandwidth
        return self.filter.replace(window=Seconds.reaching(bw, self.step, reach, (4, 20)))

    def __str__(self) -> str:
        per = "s" if self.timed else "samples"

        def one(name: str, b: BlockChoice, unit: str, k: float) -> str:
            what = (
                f"smoothed, degree {b.degree}, bandwidth {b.bandwidth:.3g} {per}"
                if b.smoothed
                else "left as it is"
            )
            noise = "" if not np.isfinite(b.noise) else f"; noise {b.noise * k:.3g} {unit} a step"
            return f"{name}: {what} ({b.reason}{noise})"

        return "; ".join(
            [
                one("rotation", self.rotation, "deg", 180 / math.pi),
                one("translation", self.translation, "units", 1.0),
            ]
        )
