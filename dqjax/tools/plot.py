"""Figures of trajectories and their errors (matplotlib: the optional extra
``pip install "dqjax[notebooks]"``; nothing else in dqjax imports it).

Each function returns a ``matplotlib.figure.Figure`` and, given ``path``, also writes it (PNG
by the file's extension, 150 dpi). Poses are ``(N, 8)`` dual quaternions, times in seconds,
translations in the trajectory's unit (labelled ``unit``, metres by default), angles in
degrees.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from . import metrics
from .io.common import rt_from_dq

__all__ = ["trajectory", "boxplots", "errors_over_time"]

#: Colours for the estimates, in order (colour-blind safe; the truth is black, the input grey).
COLOURS = ("#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2")


def _pyplot():
    try:
        import matplotlib.pyplot as plt  # headless: matplotlib falls back to Agg itself
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError('dqjax.plot needs matplotlib: pip install "dqjax[notebooks]"') from e
    return plt


def _save(fig: Any, path: str | None) -> Any:
    if path is not None:
        fig.savefig(path, dpi=150, bbox_inches="tight")
    return fig


def _poses(Q: Any, times: Any, name: str) -> np.ndarray:
    """``Q`` as float64 poses ``(N, 8)``, ``N > 0``, with one time per pose (``times``
    ``(N,)``), or an error that names the series."""
    Q = np.asarray(Q, np.float64)
    if Q.ndim != 2 or Q.shape[-1] != 8:
        raise ValueError(f"dqjax.plot: {name} must be poses (N, 8), got shape {Q.shape}")
    if len(Q) == 0:
        raise ValueError(f"dqjax.plot: {name} has no poses (an empty selection?)")
    if np.shape(times) != (len(Q),):
        raise ValueError(
            f"dqjax.plot: {name} has {len(Q)} poses but times of shape {np.shape(times)}"
        )
    return Q


def _rt(Q: np.ndarray) -> tuple[np.ndarray, Any]:
    """Translations ``(N, 3)`` and rotations (scipy's ``Rotation``) of poses ``(N, 8)``
    checked by :func:`_poses`."""
    r, t = rt_from_dq(Q)
    xyzw = np.concatenate([r[:, 1:], r[:, :1]], axis=1)
    from scipy.spatial.transform import Rotation  # here: importing dqjax.plot stays light

    return t, Rotation.from_quat(xyzw)


def _turning_axis(rotations: Sequence[Any]) -> int:
    """The world axis about which the series turn most (summed over their steps): the axis
    that is not the middle of the Euler angles, whose range is half a turn. A vehicle turns
    about the vertical, z in most frames but y in KITTI's camera frame, where roll-pitch-yaw
    about x-y-z crosses the pitch's limit at every quarter turn and unwraps into a wander."""
    turn = np.zeros(3)
    for R in rotations:
        if len(R) > 1:
            turn += np.abs((R[1:] * R[:-1].inv()).as_rotvec()).sum(axis=0)
    return int(np.argmax(turn)) if turn.any() else 2


def _angles(R: Any, about: int) -> np.ndarray:
    """Unwrapped Euler angles ``(N, 3)`` in degrees about x, y and z (extrinsic), the axis
    ``about`` taken last (outermost, a full turn), so that its turns unwrap cleanly."""
    order = [i for i in range(3) if i != about] + [about]
    a = R.as_euler("".join("xyz"[i] for i in order))
    out = np.empty_like(a)
    out[:, order] = a
    return np.degrees(np.unwrap(out, axis=0))


def _origin(times: Sequence[np.ndarray]) -> float:
    """Absolute clocks (UNIX stamps) are drawn from the earliest time, others as they are."""
    if not any(len(t) for t in times):
        raise ValueError("dqjax.plot: nothing to draw (every series is empty)")
    t0 = min(float(np.min(t)) for t in times if len(t))
    return t0 if abs(t0) > 1e5 else 0.0


PLANES = ("xy", "xz", "yz")


def _plane(positions: Sequence[np.ndarray], plane: str | None) -> tuple[int, int]:
    """The two axes of the top view: ``plane`` where given, else the two of the largest
    extent over every series (a car's ground plane is x-z in KITTI's camera frame)."""
    if plane is not None:
        if plane not in PLANES:
            raise ValueError(f"dqjax.plot: plane must be one of {', '.join(PLANES)}, got {plane!r}")
        return "xyz".index(plane[0]), "xyz".index(plane[1])
    p = np.concatenate(positions)
    extent = np.ptp(p, axis=0) if len(p) else np.ones(3)
    a, b = sorted(np.argsort(-extent, kind="stable")[:2])
    return int(a), int(b)


def _offset(positions: Sequence[np.ndarray]) -> np.ndarray:
    """A round origin ``(3,)`` for coordinates far from 0 against their extent (UTM,
    georeferenced maps), so that tick labels stay short: on each axis whose values are
    beyond 1e4 units and 100 times its extent (else 0), rounded down to a power of ten
    above the largest extent."""
    p = np.concatenate(positions)
    if not len(p):
        return np.zeros(3)
    lo, ext = np.min(p, axis=0), np.ptp(p, axis=0)
    far = (np.abs(lo) > 1e4) & (np.abs(lo) > 100 * np.maximum(ext, 1e-9))
    scale = 10.0 ** np.floor(np.log10(max(float(ext.max()), 1.0)) + 1)  # one for every axis
    return np.where(far, np.floor(lo / scale) * scale, 0.0)


def _axis_label(c: str, unit: str, off: float) -> str:
    return f"{c} - {off:,.0f} [{unit}]" if off else f"{c} [{unit}]"


def _time_label(unit: str, t0: float) -> str:
    return f"time [{unit}]" + (f" since {t0:.3f}" if t0 else "")


def _timed(t: Any, Q: Any, name: str) -> tuple[np.ndarray, Any]:
    """An estimate given as poses at the shared times ``t`` or as a ``(t_k, Q_k)`` pair."""
    if isinstance(Q, tuple):
        return np.asarray(Q[0], np.float64), Q[1]
    if t is None:
        raise ValueError(f"dqjax.plot: {name!r} needs times: give t or a (t, Q) pair")
    return t, Q


def trajectory(
    t: Any,
    estimates: Mapping[str, Any],
    *,
    truth: Any = None,
    noisy: Any = None,
    t_truth: Any = None,
    unit: str = "m",
    time_unit: str = "s",
    title: str | None = None,
    plane: str | None = None,
    path: str | None = None,
) -> Any:
    """A trajectory at a glance (the paper's Fig. 4, in two dimensions): the top view
    (``plane``: ``"xy"``, ``"xz"`` or ``"yz"``; default the two axes of the largest extent),
    x/y/z over time and roll/pitch/yaw over time. Coordinates far from the origin against
    their extent (UTM) are drawn from a round origin, which the axis label names.

    ``estimates`` maps names to ``(N, 8)`` poses at times ``t`` ``(N,)``, or to ``(t_k,
    Q_k)`` pairs with their own times (``t`` may then be ``None``); ``noisy`` (the input,
    grey points) shares ``t``; ``truth`` (black) has its own times ``t_truth`` (default
    ``t``).
    """
    plt = _pyplot()
    t = None if t is None else np.asarray(t, np.float64)
    tt = t if t_truth is None else np.asarray(t_truth, np.float64)
    if (truth is not None and tt is None) or (noisy is not None and t is None):
        raise ValueError("dqjax.plot.trajectory: the truth and the input need their times")
    series: list[tuple[str, np.ndarray, Any, dict]] = []
    if noisy is not None:
        series.append(("input", t, noisy, dict(ls="none", marker=".", ms=2.5, color="0.6")))
    if truth is not None:
        series.append(("truth", tt, truth, dict(color="k", lw=1.2)))
    for k, (name, Q) in enumerate(estimates.items()):
        times, Q = _timed(t, Q, name)
        series.append((name, times, Q, dict(color=COLOURS[k % len(COLOURS)], lw=1.0)))
    if not series:
        raise ValueError("dqjax.plot.trajectory: nothing to draw (no estimates, truth or input)")
    drawn = []  # every series checked and converted before a figure is made
    for name, times, Q, style in series:
        drawn.append((name, times, *_rt(_poses(Q, times, repr(name))), style))
    about = _turning_axis([d[3] for d in drawn])
    drawn = [(n, ts, p, _angles(R, about), st) for n, ts, p, R, st in drawn]
    t0 = _origin([times for _, times, _, _ in series])
    i0, i1 = _plane([d[2] for d in drawn], plane)
    off = _offset([d[2] for d in drawn])
    fig = plt.figure(figsize=(13, 6.5), layout="constrained")
    grid = fig.add_gridspec(3, 3, width_ratios=(1.25, 1, 1))
    top = fig.add_subplot(grid[:, 0])
    xyz = [fig.add_subplot(grid[i, 1]) for i in range(3)]
    rpy = [fig.add_subplot(grid[i, 2]) for i in range(3)]
    for name, times, p, a, style in drawn:
        times, p = times - t0, p - off
        top.plot(p[:, i0], p[:, i1], label=name, **style)
        for i in range(3):
            xyz[i].plot(times, p[:, i], **style)
            rpy[i].plot(times, a[:, i], **style)
    a, b = "xyz"[i0], "xyz"[i1]
    top.set(xlabel=_axis_label(a, unit, off[i0]), ylabel=_axis_label(b, unit, off[i1]),
            title=f"top view ({a}-{b})")  # fmt: skip
    top.set_aspect("equal", adjustable="datalim")
    top.legend(loc="best", fontsize=8)
    for i, c in enumerate("xyz"):
        xyz[i].set_ylabel(_axis_label(c, unit, off[i]))
    names = ("roll", "pitch", "yaw") if about == 2 else ("about x", "about y", "about z")
    for i, c in enumerate(names):
        rpy[i].set_ylabel(f"{c} [deg]")
    for a in (xyz[-1], rpy[-1]):
        a.set_xlabel(_time_label(time_unit, t0))
    for a in xyz[:-1] + rpy[:-1]:
        a.tick_params(labelbottom=False)
    xyz[0].set_title("position over time")
    rpy[0].set_title("orientation over time (unwrapped)")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def boxplots(
    errors: Mapping[str, Mapping[str, Any]],
    *,
    kinds: Sequence[tuple[str, str]] | None = None,
    title: str | None = None,
    log: bool = True,
    path: str | None = None,
) -> Any:
    """Box plots of per-pose errors by method (the paper's Fig. 5): one panel per error
    kind, one box per method (median, quartiles, whiskers at 1.5 IQR, outliers as points).

    ``errors[method][kind]`` is an array of per-pose errors; ``kinds`` lists
    ``(kind, axis label)`` in panel order (default: every kind of the first method, the
    label being the kind). NaNs are left out. ``log`` puts the values on a log axis.
    """
    plt = _pyplot()
    methods = list(errors)
    if not methods:
        raise ValueError("dqjax.plot.boxplots: no methods")
    if kinds is None:
        kinds = [(k, k) for k in errors[methods[0]]]
    fig, axes = plt.subplots(
        1, len(kinds), figsize=(4.2 * len(kinds), 4.2 + 0.09 * max(map(len, methods))),
        layout="constrained", squeeze=False,
    )  # fmt: skip
    for ax, (kind, label) in zip(axes[0], kinds, strict=True):
        data = []
        for m in methods:
            v = np.asarray(errors[m][kind], np.float64).ravel()
            v = v[np.isfinite(v)]
            if v.size == 0:
                raise ValueError(f"dqjax.plot.boxplots: {m!r} has no finite {kind!r} errors")
            data.append(np.maximum(v, 1e-12) if log else v)
        ax.boxplot(data, flierprops=dict(marker=".", ms=1.5, alpha=0.4), widths=0.6)
        ax.set_xticks(range(1, len(methods) + 1), methods, rotation=45, ha="right")
        if log:
            ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3, which="both")
    if title:
        fig.suptitle(title)
    return _save(fig, path)


def errors_over_time(
    t: Any,
    estimates: Mapping[str, Any],
    truth: Any,
    *,
    unit: str = "m",
    title: str | None = None,
    path: str | None = None,
) -> Any:
    """Translation error and rotation angle error of each estimate against ``truth`` (the
    same times ``t``), over time; or, with ``t`` and ``truth`` ``None``, of each estimate
    given as a ``(t_k, Q_k, truth_k)`` triple (matched samples), or a ``(t_k, Q_k, truth_k,
    cov_k)`` quadruple with each pose's covariance ``(N, 6, 6)`` (:func:`dqjax.smooth`'s
    ``covariance=``): then a band from 0 to twice the root of each block's trace (twice the
    error's RMS length the covariance gives) is shaded beside the error."""
    plt = _pyplot()
    if not estimates:
        raise ValueError("dqjax.plot.errors_over_time: no estimates to draw")
    rows = []
    for name, Q in estimates.items():
        if isinstance(Q, tuple):
            rows.append((name, np.asarray(Q[0], np.float64), Q[1], Q[2], *Q[3:4]))
        elif t is None or truth is None:
            raise ValueError(f"dqjax.plot.errors_over_time: {name!r} needs t and truth")
        else:
            rows.append((name, np.asarray(t, np.float64), Q, truth))
    for name, tk, Q, ref, *cov in rows:
        _poses(Q, tk, repr(name))
        if cov and np.shape(cov[0]) != (len(tk), 6, 6):
            raise ValueError(f"dqjax.plot.errors_over_time: {name!r} has {len(tk)} poses but "
                             f"covariances of shape {np.shape(cov[0])}")  # fmt: skip
        if np.shape(ref) != np.shape(Q):
            raise ValueError(
                f"dqjax.plot.errors_over_time: {name!r} has poses {np.shape(Q)} but a truth "
                f"of shape {np.shape(ref)}"
            )
    t0 = _origin([r[1] for r in rows])
    fig, (at, ar) = plt.subplots(2, 1, figsize=(10, 5), sharex=True, layout="constrained")
    for k, (name, tk, Q, ref, *cov) in enumerate(rows):
        tk = tk - t0
        ang, dist = (np.asarray(e) for e in metrics.pose_errors(np.asarray(Q), np.asarray(ref)))
        c = COLOURS[k % len(COLOURS)]
        if cov:  # twice the RMS length of each block's error
            two = 2 * np.sqrt(np.trace(np.reshape(cov[0], (-1, 2, 3, 2, 3)), axis1=2, axis2=4))
            two = np.diagonal(two, axis1=1, axis2=2)
            at.fill_between(tk, 0, two[:, 1], color=c, alpha=0.2, lw=0, label=f"{name}: 2 sigma")
            ar.fill_between(tk, 0, np.degrees(two[:, 0]), color=c, alpha=0.2, lw=0)
        at.plot(tk, dist, color=c, lw=0.8, label=name)
        ar.plot(tk, np.degrees(ang), color=c, lw=0.8, label=name)
    at.set_ylabel(f"translation error [{unit}]")
    ar.set(ylabel="rotation error [deg]", xlabel=_time_label("s", t0))
    at.legend(loc="upper right", fontsize=8)
    for a in (at, ar):
        a.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return _save(fig, path)
