"""The paper's baseline as a filter: :class:`Kalman`, a constant-velocity Kalman filter (and,
with ``rts=True``, the Rauch-Tung-Striebel smoother); see :mod:`dqjax.fits.kalman`."""

from __future__ import annotations

from typing import Any

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from ..checks import on_host
from ..engine import compiled, ragged, sharded
from ..engine.call import Call
from ..fits import kalman
from . import fields
from .base import Filter, check_choice, check_positive, leaf, log
from .windowing import median_step, unit_step

__all__ = ["Kalman"]


class Kalman(Filter):
    """Constant-velocity Kalman filtering of rotation (error state in the tangent space) and
    translation.

    Args:
      noise: process and measurement noise :class:`dqjax.fits.kalman.KalmanNoise`
        ``(q_rot, r_rot, q_trans, r_trans)``, all positive; default the paper's
        ``(0.5, 2)`` for the rotation and ``(0.2, 1)`` for the translation. A leaf
        (``log_noise``, ``(4,)``).
      rts: run the RTS smoother after the filter (not causal).

    With timestamps the filter steps by the time differences in units of the median step (the
    noise keeps its per-sample meaning; a gap of k samples predicts k steps ahead).
    """

    _static = ("rts",)
    _leaves = ("log_noise",)
    _fields = {"rts": fields.flag, "log_noise": fields.log_leaf(((4,),))}

    def __init__(
        self, noise: Any = kalman.DEFAULT_NOISE, *, rts: bool = False, dtype: Any = None
    ) -> None:
        dtype = dtype or jnp.result_type(float)
        check_choice(rts, (False, True), "rts", "Kalman")
        x = leaf(noise, dtype, "noise", "Kalman", (4,))
        check_positive(x, "noise", "Kalman")
        self._set(rts=bool(rts), log_noise=log(x))

    # Accessors.
    @property
    def noise(self) -> kalman.KalmanNoise:
        host = on_host(self.log_noise)  # concrete: NumPy, no eager program
        return kalman.KalmanNoise(*(jnp.exp(self.log_noise) if host is None else np.exp(host[0])))

    @property
    def causal(self) -> bool:
        return not self.rts

    # Operations.
    def apply(self, Q: Array, t: Array | None, call: Call) -> Array:
        # the scan runs along the whole sequence: a sharded Q is first gathered along time
        # (its batch axes stay where they are), and the result placed back
        with sharded.auto_axes(Q) as Qa:
            out = self._smooth(Qa, t, call)
        return sharded.place_like(out, Q)

    # Streaming: the forward filter's state per slot of the buffer (dqjax.online).
    def for_stream(self, rate: float | None) -> tuple[Kalman, int]:
        return self, 0

    def carry(self, slots: int, dtype: Any) -> Any:
        return kalman.history(slots, dtype)

    def carry_push(self, carry: Any, full: Array, k: Array, Q: Array, t: Array) -> Any:
        # the step in units of the buffer's median step (the batch: the sequence's)
        valid = jnp.arange(t.shape[0]) <= k
        unit = median_step(jnp.where(valid, t, t[k]))
        unit = jnp.where(jnp.isfinite(unit), unit, jnp.ones((), t.dtype))
        h = (t[k] - t[jnp.maximum(k - 1, 0)]) / unit
        return kalman.push(carry, full, k, Q[k], h, k == 0, self.noise)

    def carry_poses(self, carry: Any, count: Array, Q: Array) -> Array:
        return kalman.fixed_lag(carry, count, self.noise, self.rts)

    def _smooth(self, Q: Array, t: Array | None, call: Call) -> Array:
        dt = None
        if t is not None:  # the differences in the times' own precision, then Q's dtype
            xp = np if isinstance(t, np.ndarray) else jnp
            dt = xp.diff(t, axis=-1) / unit_step(t)  # each trajectory's own median step
            dt = xp.concatenate([xp.ones_like(t[..., :1]), dt], axis=-1).astype(Q.dtype)
        noise = self.noise
        Qw, dt, back = sharded.whole_in_time(Q, dt, call.sharding)
        if call.concrete:  # poses, times and the filter's leaves (dqjax.smooth)
            return back(_padded(Qw, noise, dt, self.rts, call.lengths))
        return back(kalman.kalman_smooth(Qw, noise, dt=dt, rts=self.rts, lengths=call.lengths))


def _padded(Q: Array, noise: Any, dt: Array | None, rts: bool, lengths: Any) -> Array:
    """:func:`~dqjax.fits.kalman.kalman_smooth` of concrete poses ``(..., n, 8)`` as one
    compiled call (op-by-op dispatch around the scan costs about 2x), its sequences
    extended on the host to :func:`~dqjax.engine.ragged.scan_length` (copies of the last
    pose, steps of 1, predicted and not measured: the valid poses come out as unpadded),
    so that nearby lengths share one program."""
    n = Q.shape[-2]
    m = ragged.scan_length(n)
    if lengths is None:
        lengths = np.full(Q.shape[:-2], n, np.int32)
    ends = lambda x, tail: [(0, 0)] * (x.ndim - tail) + [(0, m - n)] + [(0, 0)] * (tail - 1)
    Qm = np.pad(np.asarray(Q), ends(Q, 2), mode="edge")
    dtm = None if dt is None else np.pad(np.asarray(dt), ends(dt, 1), constant_values=1.0)
    run = compiled.jit(kalman.kalman_smooth, (), ("rts",))
    out = run(Qm, noise, dt=dtm, rts=rts, lengths=lengths)
    return jnp.asarray(np.asarray(out)[..., :n, :]) if m > n else out
