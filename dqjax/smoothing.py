"""The entry point: :func:`smooth` checks the data and applies a filter to it."""

from __future__ import annotations

import warnings
from typing import IO, Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from .checks import Given, float_array, last_axis, require_known
from .engine import blocks, compiled, frame, outliers, ragged, sharded
from .engine.call import Call
from .engine.data import prepare, unresolved
from .filters import Auto, Filter, make
from .filters import covariance as covariances
from .filters.base import check_filter

__all__ = ["smooth", "prepare"]  # prepare: the data checks, from dqjax.engine.data


def smooth(
    Q: Float[ArrayLike, "*batch N 8"],
    filt: Filter | None = None,
    *,
    timestamps: Float[ArrayLike, "*batch N"] | None = None,
    at: Float[ArrayLike, "*batch M"] | None = None,
    twist: bool = False,
    extrapolate: bool = False,
    normalize: bool = False,
    unit_tol: float | None = None,
    sharding: Any = None,
    progress: str | tuple[str, IO[str] | None] | None = None,
    report: bool = False,
    lengths: Int[ArrayLike, "*batch"] | None = None,
    method: str | None = None,
    covariance: bool | ArrayLike = False,
    **options: Any,
) -> Float[Array, "*batch N 8"] | tuple[Any, ...]:
    """Smooth pose sequences ``Q`` ``(..., N, 8)`` (unit dual quaternions, one trajectory per
    leading index) with the filter ``filt``; returns the smoothed poses, same shape and dtype.

    Main arguments:
      Q: the poses.
      filt: a filter from :mod:`dqjax.filters` (``Loess``, ``PCA``, ``WPCA``, ``IRLS``,
        ``Kalman``, ``Auto``); ``None`` is ``Auto()``, the default: each block's bandwidth
        chosen from the data, a block left as it is without evidence of noise (concrete
        data only: inside ``jit``/``grad`` pass a filter).
      timestamps: ``(..., N)`` seconds, non-decreasing (equal ones are simultaneous
        samples); concrete ones are taken in float64 (epoch seconds keep their digits),
        traced ones arrive in their own dtype, so under ``jit`` pass seconds since the start
        (float32 holds 1.4e9 to 128 s, before dqjax can see it): traced times that their
        float type rounds to more than a tenth of their median step
        (``engine.data.TIME_RESOLUTION``) give NaN poses, never finite wrong ones. The
        kernel is then over time: neighbours farther than the kernel half-width (across a
        gap) get no weight; the Kalman filter steps by the time differences.
      at: query times ``(M,)`` or ``(..., M)`` seconds, on the timestamps' clock: the
        smoothed trajectory there instead of at the samples, ``(..., M, 8)`` (a filter that
        fits a curve in time: ``Loess`` or the default). Queries outside the samples' span
        are an error unless ``extrapolate=True`` (the end fits continued).
      twist: with ``at``, also return the body twist ``(..., M, 6)`` at each query: the
        angular velocity (rad/s) and the linear velocity (length units/s), both in the
        body frame (``2 S^-1 dS/dt``): ``(poses, twist)``.

    Other arguments:
      normalize: project ``Q`` onto the manifold first instead of rejecting non-unit input.
      unit_tol: tolerance of the unit check (default ``1e-4`` float32, ``1e-6`` float64).
      sharding: where ``Q`` lies over devices (a ``jax.sharding.NamedSharding``, or a
        ``PartitionSpec`` over the mesh of ``jax.set_mesh``), for the windowed filters: a
        concrete ``Q`` is placed there first; inside ``jit``/``grad`` it says how the traced
        ``Q`` is sharded, so that the halo program of :mod:`dqjax.engine.sharded` runs in
        place (no gather of the sequence). Not needed for a concrete sharded ``Q``, nor
        inside ``jit`` when the mesh's axes are explicit (the sharding is in the type).
      progress: a progress bar over a long concrete call's blocks of windows (tqdm, in
        poses; on stderr, shown where it is a terminal): its description, or
        ``(description, file)`` to write it to ``file``. ``None`` (default): no bar.
      lengths: ``(...)`` the valid length of each trajectory of a padded batch ``Q``
        ``(..., N, 8)`` (and ``timestamps`` ``(..., N)``): trajectory ``b`` is its first
        ``lengths[b]`` poses, the rest padding of any value (NaN too), which comes out as
        it went in. Each trajectory is smoothed as if alone (the default chooses for each
        from its own poses), under ``jit``/``vmap``/``grad`` and sharded too
        (:mod:`dqjax.engine.ragged`). A window in samples takes its time unit from the
        batch's median step, as for any batch. For a list of trajectories,
        :func:`dqjax.smooth_many` pads them for you.
      report: return ``(poses, report)``, the filter's account of what it did (the
        default's :class:`~dqjax.filters.Choice`, one for ``(N, 8)`` and a list for a
        batch; ``None`` for a filter that has nothing to report).
      covariance: also return how sure each smoothed pose is, ``(poses, cov)`` (with
        ``report``: ``(poses, report, cov)``), a :class:`dqjax.chooser.propagate.Covariance`
        of float64 NumPy arrays: ``cov.poses`` ``(..., N, 6, 6)``, the covariance of each
        pose's error in se(3) coordinates (twice :func:`dqjax.dualquat.log`'s vector:
        rotation in radians, then translation in the poses' unit) as a perturbation on the
        right (``Q_true = Q_est * exp(e / 2)``, the body frame), and ``cov.increments``
        ``(..., N - 1, 6, 6)``, the same for each one-frame increment ``conj(S_i) *
        S_(i+1)``. ``True``: the noise is the default's fitted model of the increments
        (for an explicit filter, the same model fitted to the data); an array ``(6, 6)`` or
        ``(..., N, 6, 6)``: the poses' own noise covariance (white). For the default and
        the windowed filters, on concrete data (:mod:`dqjax.filters.covariance`); with
        ``lengths=``, NaN at the padding.
      method, **options: the string form, instead of ``filt``:
        ``smooth(Q, method="irls", window=11)`` is ``smooth(Q, dqjax.filters.IRLS(11))``
        (see :func:`dqjax.filters.make`); options need ``method=``.

    Precision: float64 NumPy poses (what :func:`dqjax.io.read` gives; with a concrete
    filter, outside a trace) are smoothed relative to each trajectory's centre
    (:mod:`dqjax.engine.frame`) and moved back in float64, so georeferenced coordinates keep
    their millimetres; the result is then a float64 NumPy array. (With ``jax_enable_x64`` on
    the computation is in float64 already, and the output a JAX array as usual.) A float32
    array too far from the origin for its motion gets a warning that names the remedy.

    Outside a trace the input is checked and ``ValueError`` names the problem (shape, N < 2,
    window, NaN/Inf with the first bad index, non-unit poses with the index, timestamps).
    Inside ``jit``/``vmap``/``grad`` only shapes and static settings are checked.

    Called on concrete arrays with a concrete filter, ``smooth`` compiles its kernel once per
    filter configuration and block shape (cached) and streams the windows through it in
    blocks of up to 8,192, which keeps the working set in cache. A block's length is rounded
    up (powers of two to 1,024, then multiples of 1,024; :func:`dqjax.engine.blocks.layout`),
    so sequences of nearby lengths share one compilation. Inside the caller's
    ``jit``/``vmap``/``grad`` the same blocks go through :func:`jax.lax.map`, each
    checkpointed: the speed and the memory per pose of the eager block loop, and a gradient
    that recomputes one block at a time instead of keeping every block's intermediates.
    """
    bar = (progress, None) if isinstance(progress, str) else progress
    filt = _filter(filt, method, options)
    if covariance is not False and covariance is not None:
        return _with_covariance(Q, filt, timestamps, covariance, report, lengths, at,
                                dict(normalize=normalize, unit_tol=unit_tol, sharding=sharding,
                                     progress=progress))  # fmt: skip
    if report and at is not None:
        raise ValueError("smooth: report= goes with the poses at the samples, not with at=")
    Q0 = Q
    if lengths is not None:
        if at is not None:
            raise ValueError("smooth: lengths= goes with the poses at the samples, not with at=")
        Q0 = Q if isinstance(Q, np.ndarray) else float_array(Q, 8, "Q", "smooth")
        last_axis(Q0, 8, "Q", "smooth")
        if Q0.ndim < 2:
            raise ValueError(f"smooth: Q must have shape (..., N, 8), got {Q0.shape}")
        lengths = ragged.check_lengths(lengths, Q0.shape[:-2], Q0.shape[-2], "smooth")
        Q, timestamps = ragged.fill(Q0, timestamps, lengths)
    given = Given.of(filt, Q, timestamps, at)  # tested here once, for every step below
    req = _Request(filt, timestamps, at, twist, extrapolate, normalize, unit_tol, sharding, bar,
                   report, lengths, given)  # fmt: skip
    out = _in_frame(Q, req)
    if lengths is None:
        return out
    if report:
        return ragged.restore(out[0], Q0, lengths), out[1]
    return ragged.restore(out, Q0, lengths)


class _Request(NamedTuple):
    """One :func:`smooth` call's settings as checked, the poses apart (they may change frame):
    the filter, the timestamps and query times as given, the options, and which inputs hold
    values (:class:`~dqjax.checks.Given`)."""

    filt: Filter
    timestamps: Any
    at: Any
    twist: bool
    extrapolate: bool
    normalize: bool
    unit_tol: float | None
    sharding: Any
    progress: tuple[str, IO[str] | None] | None
    report: bool
    lengths: Any
    given: Given


def _in_frame(Q: Any, req: _Request) -> Any:
    """:func:`_smooth` of float64 poses near them (moved back in float64), else as given."""
    given, report = req.given, req.report
    rest = given.filt and given.t and given.at
    if rest and isinstance(Q, np.ndarray) and Q.ndim >= 2 and Q.shape[-1] == 8:
        Q = _without_absurd(Q)
    if rest and frame.wants_local(Q):  # float64 poses: smoothed near them, moved back
        local = frame.localize(np.asarray(Q))
        out = _smooth(local.Q, req)
        if report:
            return local.restore(out[0]), out[1]
        return _in_precision(local, out, req.twist)
    if given.Q:
        frame.check_precision(Q, "smooth")
    return _smooth(Q, req)


def _without_absurd(Q: np.ndarray) -> np.ndarray:
    """``Q`` with each absurd pose (:mod:`dqjax.engine.outliers`: a corrupt translation)
    filled in from its neighbours, named in a warning; ``Q`` itself where there is none."""
    if not np.issubdtype(Q.dtype, np.floating) or not np.all(np.isfinite(Q)):
        return Q  # prepare names a NaN
    bad = outliers.absurd(Q)
    if not bad.any():
        return Q
    where = [tuple(int(i) for i in k) for k in np.argwhere(bad)]
    p = np.linalg.norm(outliers.positions(np.asarray(Q, np.float64)), axis=-1)
    names = ", ".join(f"{k[-1] if len(k) == 1 else k} ({p[k]:.3g} from the origin)"
                      for k in where[:5]) + " (counting from 0)"  # fmt: skip
    more = f" and {len(where) - 5} more" if len(where) > 5 else ""
    warnings.warn(
        f"smooth: {len(where)} pose{'s' if len(where) > 1 else ''} absurdly far from "
        f"{'their' if len(where) > 1 else 'its'} neighbours (more than {outliers.ABSURD:g} "
        f"times their spread): pose {names}{more}; an outlier each, smoothed as a missing "
        "sample (the fit of its neighbours there)",
        stacklevel=4,
    )
    return outliers.filled(Q, bad).astype(Q.dtype)


def _with_covariance(Q: Any, filt: Filter, timestamps: Any, covariance: Any, report: bool,
                     lengths: Any, at: Any, kw: dict) -> tuple[Any, ...]:  # fmt: skip
    """:func:`smooth` with ``covariance=``: the poses, the report where asked for, the
    covariances (:func:`dqjax.filters.covariance.of`)."""
    if at is not None:
        raise ValueError("smooth: covariance= goes with the poses at the samples (not with "
                         "at=)")  # fmt: skip
    require_known(filt, Q, timestamps, message="smooth: covariance= needs concrete poses, "
                  "timestamps and filter (not inside jit/grad/vmap)")  # fmt: skip
    given = None if covariance is True else covariance
    poses, rep = smooth(Q, filt, timestamps=timestamps, report=True, lengths=lengths, **kw)
    t = None if timestamps is None else np.asarray(timestamps, np.float64)
    cov = covariances.of(filt, np.asarray(Q), t, rep, given,
                         None if lengths is None else np.asarray(lengths))  # fmt: skip
    return (poses, rep, cov) if report else (poses, cov)


def _filter(filt: Filter | None, method: str | None, options: dict[str, Any]) -> Filter:
    """The filter of :func:`smooth`'s arguments: ``filt``, the string form, or the
    default."""
    if method is not None:
        if filt is not None:
            raise ValueError("smooth: give a filter or method= with its options, not both")
        return make(method, **options)
    if options:
        names = ", ".join(f"{k}=" for k in options)
        raise ValueError(
            f"smooth: {names} are options of a method: give method= (e.g. method='loess') or "
            "a filter (dqjax.filters.Loess(...)); the default filter chooses its own"
        )
    if filt is None:
        return Auto()
    check_filter(filt, "smooth")
    return filt


def _smooth(Q: Any, req: _Request) -> Any:
    """:func:`smooth` on poses in the frame they are smoothed in."""
    filt, at, twist, sharding, lengths, given = (req.filt, req.at, req.twist, req.sharding,
                                                 req.lengths, req.given)  # fmt: skip
    if sharding is not None and given.Q:
        Q = jax.device_put(jnp.asarray(Q), sharded.named(sharding))
    Q, t, concrete = prepare(Q, req.timestamps, req.normalize, req.unit_tol)
    filt = filt.astype(Q.dtype)
    concrete = concrete and given.filt
    if at is None:
        if twist or req.extrapolate:
            raise ValueError("smooth: twist= and extrapolate= go with at= (the query times)")
        call = Call(concrete, sharding, req.progress, lengths)
        if req.report:
            return filt.apply_reported(Q, t, call)
        if _traced(Q, t, filt, concrete, sharding):  # one compiled program (_apply)
            held = compiled.Held(t) if isinstance(t, np.ndarray) else None  # float64 offsets
            run = compiled.jit(_apply, (), ("held",))
            return _loud(run(filt, Q, None if held else t, lengths, held=held), t)
        return _loud(filt.apply(Q, t, call), t)
    if t is None:
        raise ValueError("smooth: at= needs the samples' timestamps (timestamps=)")
    tq = _queries(at, req.timestamps, Q, req.extrapolate, given.at and given.t)
    n = Q.shape[-2]
    Qf = Q.reshape(-1, n, 8)
    xp = np if isinstance(t, np.ndarray) else jnp  # NumPy: no eager program
    tf = xp.broadcast_to(xp.asarray(t, Q.dtype), Q.shape[:-1]).reshape(-1, n)
    tqf = tq.reshape(Qf.shape[0], -1)
    # a concrete call: nearby query counts share one compiled program, the queries padded
    # to a length bucket and the result cut on the host (inside a trace it is inlined)
    host = isinstance(tq, np.ndarray) and concrete
    m = tqf.shape[-1]
    if host:
        tqf = np.pad(tqf, ((0, 0), (0, max(blocks.bucket(m), m) - m)), mode="edge")
    out = filt.at(Qf, tf, tqf, twist)
    if not isinstance(tq, np.ndarray):  # traced queries the float type rounds: NaN (prepare)
        bad = jnp.isnan(tqf).any(-1) | jnp.isnan(tf).any(-1)
        out = jax.tree_util.tree_map(lambda x: jnp.where(bad[:, None, None], jnp.nan, x), out)
    shape = tq.shape
    done = lambda x, k: _cut(x, m, shape + (k,)) if host else x.reshape(shape + (k,))
    if twist:
        return done(out[0], 8), done(out[1], 6)
    return done(out, 8)


def _cut(x: Array, m: int, shape: tuple[int, ...]) -> Array:
    """The padded queries' results ``x`` ``(B, Mb, k)`` cut to the first ``m`` and shaped
    ``shape``: on the host and put back on its device where ``x`` lies on one (a transfer,
    no program per query count), else where it lies."""
    devices = x.sharding.device_set if isinstance(x, jax.Array) else ()
    if len(devices) != 1:
        return x[:, :m].reshape(shape)
    return jax.device_put(np.asarray(x)[:, :m].reshape(shape), next(iter(devices)))


def _loud(out: Array, t: Any) -> Array:
    """``out`` ``(..., N, 8)`` NaN for each sequence whose traced offsets ``t`` are NaN
    (:func:`~dqjax.engine.data.prepare`: times their float type rounds beyond a fit's use),
    whatever path the filter takes with them."""
    if t is None or isinstance(t, np.ndarray):
        return out
    bad = jnp.isnan(t).any(-1)
    return jnp.where(bad[..., None, None], jnp.asarray(jnp.nan, out.dtype), out)


def _traced(Q: Any, t: Any, filt: Filter, concrete: bool, sharding: Any) -> bool:
    """Whether the call runs on traced values (a traced filter, poses or timestamps) on
    one device, where :func:`_apply` serves it: under ``grad`` or ``vmap`` without the
    caller's ``jit`` the filter then runs as one compiled forward program and one backward
    program, not one program per operation (inside the caller's ``jit`` it is inlined).
    A sharded call keeps its own path (:mod:`dqjax.engine.sharded`)."""
    if concrete:
        return False
    one_device = len(getattr(getattr(Q, "sharding", None), "device_set", ())) <= 1
    return sharding is None and one_device


def _apply(
    filt: Filter, Q: Array, t: Array | None, lengths: Array | None, held: compiled.Held | None
) -> Array:
    """``filt.apply`` of traced poses (:func:`_traced`), the call's one jitted function;
    concrete timestamps come as ``held`` (float64 offsets, kept concrete in the trace)."""
    t = held.value if held is not None else t
    return filt.apply(Q, t, Call(False, None, None, lengths))


def _queries(
    at: ArrayLike, timestamps: ArrayLike, Q: Array, extrapolate: bool, concrete: bool
) -> Array:
    """The query times ``(..., M)`` as offsets from each sequence's first sample, as
    :func:`prepare` makes the timestamps (in float64 first where ``at`` and the timestamps
    are ``concrete``), checked: finite, within the samples' span unless ``extrapolate``."""
    batch = Q.shape[:-2]
    if not concrete:
        tq = jnp.asarray(at)
        t0 = jnp.broadcast_to(jnp.asarray(timestamps), Q.shape[:-1])[..., :1]
        tq = jnp.broadcast_to(tq, batch + tq.shape[-1:]) if tq.ndim >= 1 else tq
        off = (tq - t0).astype(Q.dtype)
        ts = jnp.broadcast_to(jnp.asarray(timestamps), Q.shape[:-1])
        if tq.ndim == 0 or not jnp.issubdtype(ts.dtype, jnp.floating):
            return off
        bad = unresolved(ts, jnp.asarray(tq, ts.dtype), off)  # NaN, not a wrong pose (prepare)
        return jnp.where(bad[..., None], jnp.asarray(jnp.nan, off.dtype), off)
    tq = np.asarray(at, np.float64)
    if tq.ndim == 0 or tq.shape[-1] == 0:
        raise ValueError(f"smooth: at= must be query times (M,) or (..., M), got {tq.shape}")
    try:
        tq = np.broadcast_to(tq, batch + tq.shape[-1:])
    except ValueError:
        raise ValueError(
            f"smooth: at= must have shape (M,) or {batch + ('M',)}, got {tq.shape}"
        ) from None
    bad = np.flatnonzero(~np.isfinite(tq).reshape(-1))
    if bad.size:
        raise ValueError(f"smooth: at= has NaN/Inf (query {bad[0]} of the flattened queries)")
    t64 = np.broadcast_to(np.asarray(timestamps, np.float64), Q.shape[:-1])
    lo, hi = t64[..., :1], t64[..., -1:]
    if not extrapolate:
        out = (tq < lo) | (tq > hi)
        if out.any():
            k = int(np.flatnonzero(out.reshape(-1))[0])
            raise ValueError(
                f"smooth: at= query {k} ({float(tq.reshape(-1)[k])!r} s) lies outside the samples' "
                f"span [{float(lo.min())!r}, {float(hi.max())!r}] s; pass extrapolate=True to "
                "continue the end fits"
            )
    return (tq - lo).astype(Q.dtype)  # NumPy: the fit's program takes it as an argument


def _in_precision(local: frame.Local, out: Any, twist: bool) -> Any:
    """The result of a filter on ``local.Q`` moved back to the input's frame, a float64 NumPy
    array (float32 would round the coordinates again)."""
    poses, rest = (out[0], out[1:]) if twist else (out, ())
    back = local.restore(poses)
    return (back, *rest) if twist else back
