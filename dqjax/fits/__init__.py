"""The fits layer: the numerical kernels that the filters run on every window at once.

- :mod:`~dqjax.fits.lines`: weighted principal lines (PCA, the paper's IRLS), the top
  eigenvector with its custom JVP, and placing the centre on the line;
- :mod:`~dqjax.fits.prior`: the Gaussian prior weights of eq. (51);
- :mod:`~dqjax.fits.loess`: robust local regression against time;
- :mod:`~dqjax.fits.kalman`: the paper's constant-velocity Kalman baseline (and RTS);
- :mod:`~dqjax.fits.sums`: the sums over the window axis (one loop over the neighbours).

Point sets are stored structure-of-arrays, ``(W, d, n)``: see :mod:`~dqjax.fits.lines`.
"""

from . import kalman, lines, loess, prior, sums

__all__ = ["kalman", "lines", "loess", "prior", "sums"]
