"""The checks of a stream's pushes outside a trace, as :func:`dqjax.smooth` checks its input:
the poses' shape, finite values, unit dual quaternions (within the tolerance of the poses'
float type) and times that do not go back (an equal time is a simultaneous sample). Each
error names the pose and what to do. NumPy, on the host."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["check", "last_time", "UNIT_TOL"]

UNIT_TOL = {np.dtype(np.float32): 1e-4, np.dtype(np.float64): 1e-6}
"""``| |r| - 1 |`` and ``r . s`` a pushed pose may have, by the poses' float type (those of
:func:`dqjax.smooth`)."""


def check(
    t: Any, q: Any, last: tuple[float, float] | None, dtype: Any, func: str, many: bool
) -> None:
    """Raise where the push of the poses ``q`` (``(8,)``, or ``(K, 8)`` with ``many``) at
    times ``t`` (seconds, float64) is malformed; ``last``: the time of the pose pushed
    before and how far its stored value may lie from it (:func:`last_time`; ``None``: no
    pose yet)."""
    q = np.asarray(q)
    t = np.asarray(t, np.float64)
    want = "(K, 8) and t (K,)" if many else "(8,) and t a number"
    if q.shape[-1:] != (8,) or q.ndim != (2 if many else 1) or t.shape != q.shape[:-1]:
        raise ValueError(f"{func}: q must be {want}, got {q.shape} and {t.shape}")
    t, Q = t.reshape(-1), np.asarray(q, dtype).reshape(-1, 8)
    name = (lambda k: f"pose {k} of the push (t = {t[k]:.6f} s)") if many else (
        lambda k: f"the pose at t = {t[k]:.6f} s")  # fmt: skip
    bad = ~np.isfinite(t)
    if bad.any():
        which = f"pose {int(np.argmax(bad))} of the push" if many else "the pose"
        raise ValueError(f"{func}: the time of {which} is NaN or Inf")
    bad = ~np.all(np.isfinite(Q), axis=1)
    if bad.any():
        raise ValueError(f"{func}: {name(int(np.argmax(bad)))} holds NaN or Inf")
    r, s = Q[:, :4].astype(np.float64), Q[:, 4:].astype(np.float64)
    nr = np.linalg.norm(r, axis=1)
    dot = np.abs(np.sum(r * s, axis=1)) / np.maximum(1, np.linalg.norm(s, axis=1))
    err = np.maximum(np.abs(nr - 1), dot)
    tol = UNIT_TOL.get(np.dtype(dtype), 1e-4)
    if (err > tol).any():
        k = int(np.argmax(err > tol))
        raise ValueError(
            f"{func}: {name(k)} is not a unit dual quaternion (|r| = {nr[k]:.6g}, constraint "
            f"error {err[k]:.3g} > tol {tol:g}); normalise the poses before pushing them "
            "(dqjax.dualquat.normalize)"
        )
    prev = np.concatenate([[last[0] - last[1]] if last else [], t[:-1]])
    back = np.flatnonzero(t[-len(prev) :] < prev) if len(prev) else np.zeros(0, int)
    if back.size:
        k = int(back[0]) + (len(t) - len(prev))
        before = prev[int(back[0])] + (last[1] if last and k == 0 else 0.0)
        raise ValueError(
            f"{func}: {name(k)} is before the pose pushed before it (t = {before:.6f} s): "
            "push the poses in time order (a stream cannot go back)"
        )


def last_time(state: Any) -> tuple[float, float] | None:
    """The time (seconds, float64) of the last pose a filter stream's ``state``
    (:class:`~dqjax.online.records.State`) holds, and how far the stored value (in the
    poses' float type) may lie from the time pushed; ``None`` before the first."""
    import jax

    n, t, origin = jax.device_get((state.n, state.t, state.origin))
    if int(n) == 0:
        return None
    k = min(int(n), len(t)) - 1
    tol = 4 * float(np.spacing(np.abs(t[k])))  # (the origin's pair sums to it exactly)
    return float(np.sum(np.asarray(origin, np.float64))) + float(t[k]), tol
