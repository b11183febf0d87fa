"""Trajectory errors: per-pose rotation/translation errors, RMSE, rigid alignment, ATE/RPE.

The figures are evo's (``evo_ape`` / ``evo_rpe``, the evaluation tool people compare
with), with evo's defaults: samples associated as :func:`dqjax.geometry.align.associate`
(the sparser trajectory's samples, each with the nearest of the other within ``tol``), no
alignment unless asked (``se3``, ``sim3``, ``origin``), the relative pose error (RPE) over
evo's consecutive pairs unless ``all_pairs``, and for a travelled distance the estimate's
path unless ``pairs_from_reference``. :func:`evaluate` is the benchmarks' fixed set (an
aligned ATE, as ``evo_ape -a``). The learning's losses (:mod:`dqjax.tune.losses`) keep
their own definitions (an aligned ATE, every pair).

NumPy (float64 where noted): an evaluation compiles nothing. The formulas are those of the
differentiable losses (:mod:`dqjax.tune.losses`), written once in
:mod:`dqjax.geometry.algebra` over both array libraries; :func:`pose_errors` and
:func:`rmse` keep JAX input in JAX (so they also serve inside a traced loss).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING, Any, NamedTuple

import array_api_compat
import numpy as np

from ..geometry import algebra, align
from ..geometry.align import MATCH_TOL, associate, distance_pairs, pairs
from ..geometry.components import stack, unstack
from .io.common import dq_from_rt, matrix_from_quat, quat_from_matrix, rt_from_dq

if TYPE_CHECKING:  # jaxtyping's Array would import JAX
    from jaxtyping import Array, ArrayLike, Float

__all__ = [
    "Errors",
    "Figures",
    "Summary",
    "pose_errors",
    "Matches",
    "axis_errors",
    "summary",
    "rmse",
    "umeyama",
    "ate",
    "rpe",
    "evaluate",
    "Report",
    "report",
    "distance_pairs",
    "ALIGN",
    "alignment",
    "apply_alignment",
]


class Errors(NamedTuple):
    """Root-mean-square rotation error (radians) and translation error (length unit)."""

    rotation: Array
    translation: Array


def _poses(est: Any, ref: Any, func: str) -> tuple[Any, Any]:
    """``est`` and ``ref`` as arrays of one library (JAX if either is, else NumPy), of
    shape ``(..., 8)``, broadcast together."""
    jax_in = array_api_compat.is_jax_array(est) or array_api_compat.is_jax_array(ref)
    if jax_in:
        import jax.numpy as jnp

        est, ref = jnp.asarray(est), jnp.asarray(ref)
    else:
        est, ref = np.asarray(est), np.asarray(ref)
        if not np.issubdtype(np.result_type(est, ref), np.floating):
            est, ref = est.astype(np.float64), ref.astype(np.float64)
    for name, x in (("est", est), ("ref", ref)):
        if x.ndim == 0 or x.shape[-1] != 8:
            raise ValueError(f"metrics.{func}: {name} must have shape (..., 8), got {x.shape}")
    xp = algebra.namespace(est, ref)
    return tuple(xp.broadcast_arrays(est, ref))


def pose_errors(
    est: Float[Array, "*b N 8"], ref: Float[Array, "*b N 8"]
) -> tuple[Float[Array, "*b N"], Float[Array, "*b N"]]:
    """Per-pose geodesic rotation angle (radians) and translation distance: NumPy arrays
    for NumPy input, JAX arrays for JAX input (one compiled program per shape, not one per
    operation)."""
    est, ref = _poses(est, ref, "pose_errors")
    if isinstance(est, np.ndarray):
        return algebra.distance(est, ref)
    return _jitted_distance()(est, ref)


@functools.cache
def _jitted_distance() -> Any:
    """:func:`~dqjax.geometry.algebra.distance` jitted, made on the first JAX call."""
    import jax

    return jax.jit(algebra.distance)


def axis_errors(est: Float[Array, "*b N 8"], ref: Float[Array, "*b N 8"]) -> np.ndarray:
    """Per-pose angle (radians, ``[0, pi]``) between the rotation axes of ``est`` and ``ref``:
    the "angle error" of the paper's Fig. 5. Each rotation is taken with ``w >= 0`` (angle in
    ``[0, pi]``), so the axis is unique except at exactly 180 degrees. Where either rotation is
    closer than ``1e-6`` rad to the identity its axis is undefined and the entry is NaN
    (:func:`summary` leaves NaNs out and counts them). NumPy, float64: an evaluation figure,
    not a loss."""
    e = np.asarray(est, np.float64)[..., :4]
    r = np.asarray(ref, np.float64)[..., :4]
    ve = e[..., 1:] * np.where(e[..., :1] < 0, -1.0, 1.0)
    vr = r[..., 1:] * np.where(r[..., :1] < 0, -1.0, 1.0)
    ne, nr = np.linalg.norm(ve, axis=-1), np.linalg.norm(vr, axis=-1)
    cross = np.linalg.norm(np.cross(ve, vr), axis=-1)
    ang = np.arctan2(cross, np.sum(ve * vr, axis=-1))
    return np.where((ne < 5e-7) | (nr < 5e-7), np.nan, ang)


class Summary(NamedTuple):
    """Statistics of one error over all poses: ``median``, ``mean``, ``std`` (population),
    ``rmse``, ``max`` and ``n`` (how many finite values; NaNs are left out)."""

    median: float
    mean: float
    std: float
    rmse: float
    max: float
    n: int

    def scaled(self, k: float) -> Summary:
        """Every statistic times ``k`` (units: radians to degrees, metres to mm)."""
        return Summary(*(v * k for v in self[:5]), self.n)


def summary(values: ArrayLike) -> Summary:
    """:class:`Summary` of the finite entries of ``values`` (any shape, flattened)."""
    v = np.asarray(values, np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        raise ValueError("metrics.summary: no finite values")
    return Summary(
        float(np.median(v)),
        float(np.mean(v)),
        float(np.std(v)),
        float(np.sqrt(np.mean(v**2))),
        float(np.max(v)),
        int(v.size),
    )


def rmse(est: Float[Array, "*b N 8"], ref: Float[Array, "*b N 8"]) -> Errors:
    """RMSE of the rotation angle and of the translation error over all poses."""
    ang, dist = pose_errors(est, ref)
    xp = algebra.namespace(ang)
    return Errors(xp.sqrt(xp.mean(ang**2)), xp.sqrt(xp.mean(dist**2)))


def umeyama(src: np.ndarray, dst: np.ndarray, scale: bool = False) -> np.ndarray:
    """The ``(4, 4)`` transform ``T`` minimising ``sum |T src_k - dst_k|^2`` over points
    ``(N, 3)``: rigid, or a similarity (``scale=True``: the block ``T[:3, :3]`` is ``s R``);
    :func:`dqjax.geometry.align.umeyama` in float64."""
    k, R, c = align.umeyama(np.asarray(src, np.float64), np.asarray(dst, np.float64), scale)
    T = np.eye(4)
    T[:3, :3] = k * R
    T[:3, 3] = c
    return T


def ate(est: np.ndarray, ref: np.ndarray, align: bool = True) -> float:
    """Absolute trajectory error: RMSE of positions after rigid alignment of ``est``."""
    pe = rt_from_dq(np.asarray(est, np.float64))[1]
    pr = rt_from_dq(np.asarray(ref, np.float64))[1]
    if align:
        T = umeyama(pe, pr)
        pe = pe @ T[:3, :3].T + T[:3, 3]
    return float(np.sqrt(np.mean(np.sum((pe - pr) ** 2, axis=1))))


def rpe(est: np.ndarray, ref: np.ndarray, delta: int = 1) -> Errors:
    """Relative pose error over ``delta`` samples: RMSE of the rotation angle and translation
    of ``(ref_k^-1 ref_{k+d})^-1 (est_k^-1 est_{k+d})``."""
    n = len(est)
    return _rpe_pairs(est, ref, np.arange(n - delta), np.arange(delta, n))


def _rpe_pairs(est: np.ndarray, ref: np.ndarray, i: np.ndarray, j: np.ndarray) -> Errors:
    """The RPE over the index pairs ``(i, j)`` (the terms of :func:`dqjax.tune.losses.rpe_terms`
    as root mean squares), float64."""
    est, ref = np.asarray(est, np.float64), np.asarray(ref, np.float64)
    ang, dist = algebra.relative_errors(est, ref, np.asarray(i), np.asarray(j))
    return Errors(float(np.sqrt(np.mean(ang**2))), float(np.sqrt(np.mean(dist**2))))


class Figures(NamedTuple):
    """The figures of an estimate against its ground truth: ``ate`` (RMSE of positions after
    rigid alignment: ``evo_ape -a``), ``rpe1_t``/``rpe1_r`` (RPE over one associated frame:
    translation, rotation in radians; ``evo_rpe -r trans_part`` / ``-r angle_rad``) and
    ``rpe1s_t``/``rpe1s_r`` (over one second, every pair: evo has no delta in seconds), and
    ``matched`` (how many pairs :func:`~dqjax.geometry.align.associate` made)."""

    ate: float
    rpe1_t: float
    rpe1_r: float
    rpe1s_t: float
    rpe1s_r: float
    matched: int

    def ratios(self, raw: Figures) -> Figures:
        """Each figure divided by the raw estimate's."""
        return Figures(*(a / b for a, b in zip(self[:5], raw[:5], strict=True)), self.matched)


def evaluate(
    t_est: np.ndarray,
    est: np.ndarray,
    t_ref: np.ndarray,
    ref: np.ndarray,
    tol: float = MATCH_TOL,
) -> Figures:
    """ATE and RPE (one frame, one second) of an estimate ``(t_est, est)`` against a ground
    truth ``(t_ref, ref)`` with their own timestamps, associated as evo does within ``tol``
    seconds (:func:`~dqjax.geometry.align.associate`); the RPE pairs are the associated
    samples one frame and one second (nearest) apart."""
    ie, ir = associate(t_est, t_ref, tol)
    if len(ie) < 3:
        raise ValueError(f"evaluate: only {len(ie)} estimate samples match the ground truth")
    e = np.asarray(est, np.float64)[ie]
    r = np.asarray(ref, np.float64)[ir]
    pr = pairs(np.asarray(t_est, np.float64)[ie], len(ie), (1,), (1.0,))
    one = _rpe_pairs(e, r, *pr["1 frames"])
    sec = _rpe_pairs(e, r, *pr["1.0 s"]) if "1.0 s" in pr else Errors(np.nan, np.nan)
    figs = (one.translation, one.rotation, sec.translation, sec.rotation)
    return Figures(ate(e, r), *(float(x) for x in figs), len(ie))


ALIGN = ("none", "se3", "sim3", "origin")
"""The alignments :func:`report` takes: none (evo's default), rigid (``evo_ape -a``), with
scale (``-as``), or the first poses made equal (``--align_origin``)."""


def _scale(T: np.ndarray) -> float:
    """The scale ``s`` of an :func:`alignment` ``T`` (``T[:3, :3] = s R``)."""
    return float(np.cbrt(np.linalg.det(T[:3, :3])))


def alignment(est: np.ndarray, ref: np.ndarray, align: str = "se3") -> np.ndarray:
    """The ``(4, 4)`` transform that moves ``est`` ``(N, 8)`` onto the matched ``ref``
    ``(N, 8)``: ``"se3"`` the rigid least-squares fit of the positions (:func:`umeyama`),
    ``"sim3"`` with scale, ``"origin"`` the rigid motion that makes the first poses equal
    (``ref_0 est_0^-1``, evo's ``--align_origin``), ``"none"`` the identity."""
    if align not in ALIGN:
        raise ValueError(f"alignment: align must be one of {', '.join(ALIGN)}, got {align!r}")
    if align == "none":
        return np.eye(4)
    if align == "origin":
        T = np.eye(4)
        (re, pe), (rr, pr) = (rt_from_dq(np.asarray(x, np.float64)[:1]) for x in (est, ref))
        R = matrix_from_quat(rr)[0] @ matrix_from_quat(re)[0].T
        T[:3, :3], T[:3, 3] = R, pr[0] - R @ pe[0]
        return T
    _, pe = rt_from_dq(np.asarray(est, np.float64))
    _, pr = rt_from_dq(np.asarray(ref, np.float64))
    return umeyama(pe, pr, scale=align == "sim3")


def apply_alignment(T: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Poses ``Q`` ``(N, 8)`` moved by an :func:`alignment` ``T``: positions ``s R p + c``,
    rotations ``R r`` (float64 NumPy)."""
    T = np.asarray(T, np.float64)
    r, p = rt_from_dq(np.asarray(Q, np.float64))
    R = T[:3, :3] / _scale(T)
    return dq_from_rt(quat_from_matrix(R @ matrix_from_quat(r)), p @ T[:3, :3].T + T[:3, 3])


class Matches(NamedTuple):
    """The samples a :class:`Report` matched: the estimate's times ``t`` ``(K,)`` (seconds),
    the aligned estimate ``est`` and the reference ``ref`` ``(K, 8)`` (float64), and the
    position error of each ``ate_t`` ``(K,)`` (the ATE's, before its statistics)."""

    t: np.ndarray
    est: np.ndarray
    ref: np.ndarray
    ate_t: np.ndarray


class Report(NamedTuple):
    """What ``dqjax eval`` prints: the :class:`Summary` (RMSE, mean, median, max, ...) of
    the absolute trajectory error after alignment (``ate_t``: position, length unit;
    ``ate_r``: rotation angle, radians) and of the relative pose error over ``delta``
    (``rpe_t``, ``rpe_r``), with the ``matched`` sample count, the ``align`` used, its
    ``scale`` (1 unless sim3), the ``delta`` in words and the RPE's ``pairing`` in words
    (``"consecutive"`` or ``"all"``, and whose path for a distance); ``matches``: the
    matched samples (:class:`Matches`: their times, the aligned estimate and the reference,
    the position errors), what a results file keeps."""

    ate_t: Summary
    ate_r: Summary
    rpe_t: Summary
    rpe_r: Summary
    matched: int
    align: str
    scale: float
    delta: str
    pairing: str
    matches: Matches | None = None

    def as_dict(self) -> dict:
        """Plain JSON-ready numbers: rotations in degrees, lengths in the file's unit."""
        keys = ("matched", "align", "scale", "delta", "pairing")
        out: dict = {k: getattr(self, k) for k in keys}
        for k, unit in (("ate_t", 1.0), ("ate_r", 180 / np.pi), ("rpe_t", 1.0),
                        ("rpe_r", 180 / np.pi)):  # fmt: skip
            out[k] = getattr(self, k).scaled(unit)._asdict()
        return out


def report(
    t_est: np.ndarray,
    est: np.ndarray,
    t_ref: np.ndarray,
    ref: np.ndarray,
    *,
    align: str = "none",
    delta: int | None = 1,
    delta_seconds: float | None = None,
    delta_distance: float | None = None,
    all_pairs: bool = False,
    pairs_from_reference: bool = False,
    tol: float = MATCH_TOL,
) -> Report:
    """ATE and RPE of an estimate ``(t_est (N,), est (N, 8))`` against a ground truth
    ``(t_ref (M,), ref (M, 8))`` as ``evo_ape`` / ``evo_rpe`` compute them with the same
    options (module doc). Samples associated within ``tol`` seconds
    (:func:`~dqjax.geometry.align.associate`). ``align``: ``"none"`` (default, evo's),
    ``"se3"`` (rigid Umeyama alignment of the associated positions, ``-a``), ``"sim3"``
    (with scale, for monocular estimates, ``-as``) or ``"origin"`` (``--align_origin``);
    the ATE rotation is the angle of each aligned rotation against the reference's. The RPE
    is over ``delta`` associated samples, ``delta_seconds`` (pairs nearest to that time
    apart), or ``delta_distance`` (a travelled distance apart along the aligned estimate's
    path, or the reference's with ``pairs_from_reference``: a smoothed path is shorter than
    a jittery one, so its pairs move); consecutive pairs (evo's default) unless
    ``all_pairs``."""
    if align not in ALIGN:
        raise ValueError(f"report: align must be one of {', '.join(ALIGN)}, got {align!r}")
    ie, ir = associate(t_est, t_ref, tol)
    if len(ie) < 3:
        raise ValueError(
            f"report: only {len(ie)} estimate samples have a ground-truth sample within "
            f"{tol} s; check that both files use the same clock (or raise the tolerance)"
        )
    e = np.asarray(est, np.float64)[ie]
    r = np.asarray(ref, np.float64)[ir]
    T = alignment(e, r, align)
    ea = apply_alignment(T, e)
    ra, pa = rt_from_dq(ea)
    rr, pr = rt_from_dq(r)
    # the angle of each aligned rotation against the reference's: of R_ref^T R_aligned
    ang = algebra.rotation_angle(stack(algebra.qmul_c(algebra.qconj_c(unstack(rr)), unstack(ra))))
    pairing = "all pairs" if all_pairs else "consecutive pairs"
    if delta_distance is not None:
        D = float(delta_distance)
        path = pr if pairs_from_reference else pa
        i, j = distance_pairs(path, D, consecutive=not all_pairs)
        what = f"{D:g} length units travelled"
        pairing += " along the reference's path" if pairs_from_reference else ""
        if not len(i):
            whose = "reference" if pairs_from_reference else "estimate"
            raise ValueError(
                f"report: no RPE pairs {D:g} length units of the {whose}'s path apart (it "
                f"travels {float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))):g})"
            )
    else:
        if delta_seconds is not None:
            t = np.asarray(t_est, np.float64)[ie]
            pr_ = pairs(t, len(ie), (), (float(delta_seconds),), consecutive=not all_pairs)
            what = f"{float(delta_seconds):g} s"
        else:
            d = 1 if delta is None else int(delta)
            pr_ = pairs(None, len(ie), (d,), (), consecutive=not all_pairs)
            what = f"{d} frame{'s' if d != 1 else ''}"
        ((i, j),) = pr_.values()
    # the RPE of the aligned estimate (invariant to the rigid part; sim3 scales the motion)
    r_ang, r_dist = algebra.relative_errors(ea, r, np.asarray(i), np.asarray(j))
    err = np.linalg.norm(pa - pr, axis=1)
    return Report(
        summary(err),
        summary(ang),
        summary(r_dist),
        summary(r_ang),
        len(ie),
        align,
        _scale(T),
        what,
        pairing,
        Matches(np.asarray(t_est, np.float64)[ie], ea, r, err),
    )
