"""``dqjax.smooth``: the paper's manifold PC local regression (Sec. 4) and the Kalman baseline.

For every pose ``x_i`` of a sequence, the neighbours ``x_k`` of its window are mapped into the
left-trivialised tangent space at ``x_i``, ``X_k = log(x_i^-1 x_k)`` (``space="dual"``, 6-D,
jointly on DH1), or separately into ``quat.log(r_i^-1 r_k)`` and ``t_k - t_i``
(``space="split"``, H1 x R3, two 3-D problems). A weighted principal line is fitted to the
window (PCA, wPCA with the Gaussian prior of eq. (51), or IRLS, Algorithm 1 / eq. (52) as
NOTES.md reads it); the window's centre (the origin) is projected onto the line and mapped
back: ``x_i exp(p)``. Every window of every trajectory is processed at once.
"""

from __future__ import annotations

from typing import Any, Literal, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from . import components, dualquat, kalman, loess, manifold, pca, quat, validate, windows
from .checks import float_array

__all__ = ["smooth", "METHODS", "SPACES", "DEFAULT_WINDOW"]

METHODS = ("pca", "wpca", "irls", "kalman", "loess")
SPACES = ("dual", "split")
DEFAULT_WINDOW = 19

Method = Literal["pca", "wpca", "irls", "kalman", "loess"]
Space = Literal["dual", "split"]


class Settings(NamedTuple):
    """Everything :func:`smooth` needs once its arguments are resolved."""

    offs: np.ndarray  # static neighbour offsets
    soft: Array | None  # (W,) soft window weights per offset, or None for the hard window
    metric: Array | None  # (6, 6) PSD metric, or None for the default
    scale: Array  # metres per radian
    noise: kalman.KalmanNoise
    relative: bool = False  # metric acts on coordinates divided by the window's RMS radius
    bandwidth: Array | None = None  # kernel half-width (seconds, or samples without times)
    robust_c: Array | None = None  # loess robust cut-off (median residuals)
    placement: Array | None = None  # None: the paper's projection (see pca.LineFit.place)


def _quadratic(Z: Array, D: Array) -> Array:
    """``Z_k^T D Z_k`` for ``Z`` ``(W, d, n)``, ``D`` ``(d, d)`` symmetric."""
    d = Z.shape[1]
    acc = None
    for i in range(d):
        for j in range(i, d):
            c = D[i, j] if i == j else D[i, j] + D[j, i]
            term = c * Z[:, i] * Z[:, j]
            acc = term if acc is None else acc + term
    return acc


def _relative(Z: Array, m: Array) -> Array:
    """Each 3-D block of ``Z`` ``(W, d, n)`` divided by the window's RMS tangent radius
    ``rho`` (the root of the mean squared radius over the neighbours that exist)."""
    out = []
    for b in range(0, Z.shape[1], 3):
        blk = Z[:, b : b + 3]
        r2 = sum(blk[:, i] * blk[:, i] for i in range(3))  # (W, n)
        rho2 = pca.masked_mean(r2, m)
        # windows smaller than rounding (constant poses) count as size eps: their relative
        # coordinates, and the derivatives through rho, stay bounded
        floor = jnp.finfo(Z.dtype).eps ** 2
        inv = jax.lax.rsqrt(jnp.maximum(rho2, floor))
        out.append(blk * inv[None, None])
    return jnp.concatenate(out, axis=1)


def _prior_weights(
    X: Array, m: Array, D: Array | None, method: str, relative: bool = False
) -> Array:
    """``w0_k = m_k exp(-1/2 X_k^T D X_k)`` (eq. 51); all ``m`` for plain PCA. ``X`` is one
    block ``(W, 3, n)`` or both ``(W, 6, n)``; ``D`` the matching block. ``D = None`` is the
    default ``D = I`` on the relative coordinates (``X`` over the window's RMS radius);
    ``relative=True`` applies ``D`` to those coordinates too."""
    if method == "pca" or (method == "loess" and D is None):
        return m  # loess weighs by its time kernel; a metric prior only when asked for
    if D is None or relative:
        X = _relative(X, m)
    if D is None:
        q = sum(X[:, i] * X[:, i] for i in range(X.shape[1]))
    else:
        q = _quadratic(X, D)
    return m * jnp.exp(-0.5 * q)


def _fit(
    Z: Array, w0: Array, m: Array, plan: Plan, tau: Array, robust_c: Any, placement: Any
) -> Array:
    if plan.method == "loess":
        return loess.fit_loess(Z, tau, w0, plan.degree, plan.iters, plan.robust, robust_c)
    if plan.method == "irls":
        fit = pca.irls_line(Z, w0, m, plan.iters, plan.delta, plan.unroll)
    else:
        fit = pca.fit_line(Z, w0)
    if plan.placed:
        return fit.place(Z, tau, placement)
    return fit.project_origin()


class Plan(NamedTuple):
    """Static description of one filter call (hashable: a ``jit`` static argument)."""

    offs: tuple[int, ...]
    method: str
    space: str
    iters: int
    delta: float
    relative: bool = False
    degree: int = 1
    robust: str = "bisquare"
    timed: bool = False  # timestamps given
    unroll: bool = False  # unroll IRLS (the compiled forward-only streaming path)
    placed: bool = False  # a placement other than the paper's (see LineFit.place)

    @property
    def lo(self) -> int:
        return max(0, -min(self.offs))

    @property
    def hi(self) -> int:
        return max(0, max(self.offs))


def _mask(
    n: int, plan: Plan, soft: Array | None, dtype: Any, start: Any = 0, length: int | None = None
) -> Array:
    """Neighbour weights ``(W, length)`` for the centres ``start .. start + length`` of a
    sequence of ``n`` poses: 1 where the neighbour exists, times the soft window. ``start``
    may be traced; centres at or past ``n`` (padding of a last block) get no neighbours."""
    length = n if length is None else length
    idx = start + jnp.arange(length)[None, :] + jnp.asarray(plan.offs)[:, None]
    centre_ok = (start + jnp.arange(length)) < n
    m = ((idx >= 0) & (idx < n) & centre_ok[None, :]).astype(dtype)
    if soft is not None:
        m = m * soft.astype(dtype)[:, None]
    return m


def _pad(Q: Array, plan: Plan) -> Array:
    """Edge-pad ``(B, N, 8)`` along N by the window's reach."""
    return jnp.pad(Q, ((0, 0), (plan.lo, plan.hi), (0, 0)), mode="edge")


def _rows(cs: tuple, plan: Plan, length: int) -> tuple[tuple, list[tuple]]:
    """Centre components and, per offset, neighbour components (each ``(B, length)``) from
    padded components ``(B, length + lo + hi)``."""
    lo = plan.lo
    centre = tuple(c[:, lo : lo + length] for c in cs)
    nbrs = [tuple(c[:, lo + k : lo + k + length] for c in cs) for k in plan.offs]
    return centre, nbrs


def _soa(rows: list[tuple]) -> Array:
    """``W`` tuples of ``d`` arrays ``(B, L)`` -> ``(W, d, B * L)``."""
    return jnp.stack([jnp.stack([c.reshape(-1) for c in row]) for row in rows])


def _split_rows(p: Array, shape: tuple[int, ...]) -> tuple:
    """``(d, B * L)`` -> ``d`` arrays of ``shape``."""
    return tuple(p[i].reshape(shape) for i in range(p.shape[0]))


def _time_weights(Pt: Array | None, m: Array, B: int, L: int, plan: Plan, bw: Any):
    """Offsets ``tau`` ``(W, n)`` (over the bandwidth) and the mask ``m`` ``(W, n)`` with the
    time kernel applied: neighbours at ``|tau| >= 1`` (across a gap wider than the
    bandwidth) get no weight; for loess the tricube kernel weighs the rest."""
    W = len(plan.offs)
    if Pt is None:
        k = jnp.asarray(plan.offs, m.dtype)[:, None, None]
        tau = jnp.broadcast_to(k, (W, B, L)).reshape(W, -1)
    else:
        centre = Pt[:, plan.lo : plan.lo + L]
        tau = jnp.stack([Pt[:, plan.lo + k : plan.lo + k + L] - centre for k in plan.offs])
        tau = tau.reshape(W, -1).astype(m.dtype)
    if bw is None:
        return tau, m
    tau = tau / bw
    if plan.method == "loess":
        return tau, m * loess.tricube(tau)
    if plan.timed:
        return tau, m * (jnp.abs(tau) < 1).astype(m.dtype)
    return tau, m


def _core(P: Array, Pt: Array | None, m: Array, dyn: tuple, plan: Plan) -> Array:
    """Smooth the centres of a padded block ``P`` ``(B, L + lo + hi, 8)`` (timestamps ``Pt``
    ``(B, L + lo + hi)`` or ``None``); ``m`` ``(W, L)`` is the block's neighbour mask and
    ``dyn = (metric, scale, bandwidth, robust_c, placement)``. Returns ``(B, L, 8)``."""
    P = jnp.asarray(P)
    metric, scale, bw, robust_c, placement = dyn
    B, L = P.shape[0], P.shape[1] - plan.lo - plan.hi
    m = jnp.broadcast_to(m[:, None, :], (m.shape[0], B, L)).reshape(m.shape[0], -1)
    tau, m = _time_weights(Pt, m, B, L, plan, bw)
    cs = components.unstack(P)
    if plan.space == "dual":
        x, nbrs = _rows(cs, plan, L)
        X = _soa([manifold.log_at_c(x, y) for y in nbrs])  # (W, 6, n)
        w0 = _prior_weights(X, m, metric, plan.method, plan.relative)
        unit = jnp.concatenate([jnp.ones(3, P.dtype), jnp.broadcast_to(1 / scale, (3,))])
        unit = unit.astype(P.dtype)
        Z = X * unit[None, :, None]
        p = _fit(Z, w0, m, plan, tau, robust_c, placement) / unit[:, None]
        out = manifold.exp_at_c(x, _split_rows(p, (B, L)))
        return components.stack(out)
    # split: rotation and translation as two 3-D problems side by side
    t_all = dualquat.translation_c(cs)
    r, rn = _rows(cs[:4], plan, L)
    t, tn = _rows(t_all, plan, L)
    rc = quat.conj_c(r)
    A = _soa([quat.log_c(quat.mul_c(rc, y)) for y in rn])
    T = _soa([tuple(a - b for a, b in zip(y, t, strict=True)) for y in tn])
    rel = plan.relative
    wa = _prior_weights(A, m, None if metric is None else metric[:3, :3], plan.method, rel)
    wt = _prior_weights(T, m, None if metric is None else metric[3:, 3:], plan.method, rel)
    n = A.shape[-1]
    p = _fit(
        jnp.concatenate([A, T], axis=-1),
        jnp.concatenate([wa, wt], axis=-1),
        jnp.concatenate([m, m], axis=-1),
        plan,
        jnp.concatenate([tau, tau], axis=-1),
        robust_c,
        placement,
    )
    rot = quat.mul_c(r, quat.exp_c(_split_rows(p[:, :n], (B, L))))
    tr = tuple(a + b for a, b in zip(t, _split_rows(p[:, n:], (B, L)), strict=True))
    return components.stack(dualquat.from_rt_c(rot, tr))


# Windows per block when streaming concrete input: small enough for the working set of
# the kernel (the (19, 6, CHUNK) tangent coordinates and the per-neighbour weights) to stay
# in a core's L2 cache. Measured on the 2-core CPU, window 19, float32: dual IRLS 173k
# poses/s at 2^16, 200-240k at 2^11-2^13; dual PCA 0.86M at 2^16, 1.2M at 2^13.
CHUNK = 1 << 13


def _block(
    P: Array,
    Pt: Array | None,
    b0: Any,
    a0: Any,
    dyn: tuple,
    soft: Any,
    n: int,
    gb: int,
    L: int,
    plan: Plan,
) -> Array:
    """One block of a streamed call: trajectories ``b0 .. b0 + gb``, centres ``a0 .. a0 + L``."""
    size = L + plan.lo + plan.hi
    blk = jax.lax.dynamic_slice(P, (b0, a0, 0), (gb, size, 8))
    tblk = None if Pt is None else jax.lax.dynamic_slice(Pt, (b0, a0), (gb, size))
    return _core(blk, tblk, _mask(n, plan, soft, P.dtype, a0, L), dyn, plan)


_block_jit = jax.jit(_block, static_argnames=("n", "gb", "L", "plan"))
_kalman_jit = jax.jit(kalman.kalman_smooth, static_argnames=("rts",))


def _run_windows(Q: Array, t: Array | None, s: Settings, plan: Plan, stream: bool) -> Array:
    """Every window of ``Q`` ``(..., N, 8)`` (timestamps ``t`` ``(..., N)`` or ``None``)
    through :func:`_core`: in one piece (inside a trace), or streamed in blocks of about
    :data:`CHUNK` windows (concrete input)."""
    shape = Q.shape
    n = shape[-2]
    Qf = Q.reshape(-1, n, 8)
    tf = None if t is None else jnp.broadcast_to(t, shape[:-1]).reshape(-1, n)
    b = Qf.shape[0]
    dyn = (s.metric, s.scale, s.bandwidth, s.robust_c, s.placement)

    def pad_t(x: Array, extra_b: int = 0, extra_n: int = 0) -> Array | None:
        if x is None:
            return None
        return jnp.pad(x, ((0, extra_b), (plan.lo, extra_n + plan.hi)), mode="edge")

    if not stream:
        m = _mask(n, plan, s.soft, Q.dtype)
        return _core(_pad(Qf, plan), pad_t(tf), m, dyn, plan).reshape(shape)
    plan = plan._replace(unroll=True)
    L = min(n, CHUNK)
    gb = min(b, max(1, CHUNK // L))
    nb, na = -(-b // gb), -(-n // L)
    # pad the batch to a multiple of gb and the sequence to a multiple of L (edge values)
    P = jnp.pad(Qf, ((0, nb * gb - b), (plan.lo, na * L - n + plan.hi), (0, 0)), mode="edge")
    Pt = pad_t(tf, nb * gb - b, na * L - n)
    rows = [
        jnp.concatenate(
            [
                _block_jit(P, Pt, i * gb, j * L, dyn, s.soft, n=n, gb=gb, L=L, plan=plan)
                for j in range(na)
            ],
            axis=1,
        )
        for i in range(nb)
    ]
    return jnp.concatenate(rows, axis=0)[:b, :n].reshape(shape)


def _resolve(
    n: int,
    window: int,
    metric: ArrayLike | None,
    scale: ArrayLike,
    causal: bool,
    params: Any,
    noise: kalman.KalmanNoise | None,
    dtype: Any,
    concrete: bool,
) -> Settings:
    if params is not None:
        return params.settings(causal=causal, dtype=dtype)
    if concrete or isinstance(window, (int, np.integer)):
        validate.check_window(window, n, "smooth")
    offs = windows.offsets(int(window) // 2, causal)
    D = None
    if metric is not None:
        D = jnp.asarray(metric, dtype)
        if D.shape != (6, 6):
            raise ValueError(f"smooth: metric must have shape (6, 6), got {D.shape}")
        if validate.is_concrete(D):
            Dn = np.asarray(D, np.float64)
            if not np.all(np.isfinite(Dn)):
                raise ValueError("smooth: metric contains NaN or Inf")
            if np.abs(Dn - Dn.T).max() > 1e-6 * max(1.0, np.abs(Dn).max()):
                raise ValueError("smooth: metric must be symmetric")
            if np.linalg.eigvalsh((Dn + Dn.T) / 2).min() < -1e-6 * max(1.0, np.abs(Dn).max()):
                raise ValueError("smooth: metric must be positive semi-definite")
    sc = jnp.asarray(scale, dtype)
    if sc.shape != ():
        raise ValueError(f"smooth: scale must be a scalar, got shape {sc.shape}")
    if validate.is_concrete(sc) and not float(sc) > 0:
        raise ValueError(f"smooth: scale must be positive (metres per radian), got {float(sc)}")
    return Settings(offs, None, D, sc, noise or kalman.DEFAULT_NOISE)


def _median_step(t: Array) -> Array:
    return jnp.median(jnp.diff(t, axis=-1))


def _window_for_bandwidth(bw: Any, t: Array | None, n: int, window: int, causal: bool) -> int:
    """The gathered window (odd count) that covers every neighbour within ``bw``."""
    if not validate.is_concrete(bw) or (t is not None and not validate.is_concrete(t)):
        return window  # inside a trace: the caller's window is the gather size
    bw = float(bw)
    if not bw > 0:
        raise ValueError(f"smooth: bandwidth must be positive, got {bw}")
    if t is None:
        side = int(np.ceil(bw)) - 1
    else:
        tn = np.asarray(t, np.float64).reshape(-1, n)
        side = 0
        idx = np.arange(n)
        for row in tn:
            right = np.searchsorted(row, row + bw, side="left") - idx - 1
            left = idx - np.searchsorted(row, row - bw, side="right")
            side = max(side, int(right.max()), int(left.max()))
    side = max(1, side)
    win = 2 * side + 1
    if win > n:
        win = n if n % 2 == 1 else n - 1
    return max(3, win)


def _with_bandwidth(
    s: Settings, method: str, t: Array | None, bandwidth: Any, params: Any, window: int, dtype: Any
) -> Settings:
    """Fill in the kernel bandwidth (and the learned robust cut-off)."""
    unit = 1.0 if t is None else _median_step(t)
    if bandwidth is not None:
        bw = jnp.asarray(bandwidth, dtype)
    elif params is not None:
        bw = (params.h + 1) * unit
    else:
        bw = (int(window) // 2 + 1) * unit
    if method != "loess" and t is None:
        bw = None
    rc = None if params is None else params.robust_c.astype(dtype)
    return s._replace(bandwidth=None if bw is None else jnp.asarray(bw, dtype), robust_c=rc)


def smooth(
    Q: Float[ArrayLike, "*batch N 8"],
    *,
    method: Method = "loess",
    space: Space = "dual",
    window: int = DEFAULT_WINDOW,
    metric: Float[ArrayLike, "6 6"] | None = None,
    scale: float | Float[ArrayLike, ""] = 1.0,
    iters: int | None = None,
    delta: float = 1e-3,
    causal: bool = False,
    params: Any = None,
    normalize: bool = False,
    rts: bool = False,
    noise: kalman.KalmanNoise | None = None,
    unit_tol: float | None = None,
    timestamps: Float[ArrayLike, "*batch N"] | None = None,
    bandwidth: float | Float[ArrayLike, ""] | None = None,
    degree: int = 1,
    robust: Literal["bisquare", "huber"] = "bisquare",
    placement: float | Float[ArrayLike, ""] = 0.0,
) -> Float[Array, "*batch N 8"]:
    """Smooth pose sequences ``Q`` ``(..., N, 8)`` (unit dual quaternions, one trajectory per
    leading index) and return the smoothed poses, same shape and dtype.

    Args:
      method: ``"loess"`` (default: robust local regression against time, see
        :mod:`dqjax.loess` and the README for why it is the default), ``"pca"``, ``"wpca"``,
        ``"irls"`` (the paper's methods) or ``"kalman"`` (the paper's baseline).
      space: ``"dual"`` (jointly on DH1) or ``"split"`` (rotation and translation separately).
      window: odd number of poses in a full window (>= 3, <= N). Windows are truncated at the
        ends of the sequence (only existing neighbours count).
      metric: the 6x6 PSD ``D`` of eq. (51) over the tangent coordinates of
        :func:`dqjax.dualquat.log` (rotation part first: half-radians, then half length
        units). In ``"split"`` space its diagonal blocks weight ``quat.log(r_i^-1 r_k)`` and
        ``t_k - t_i``. ``None`` (default): ``D = I / rho^2`` for each 3-D block, ``rho^2`` the
        window's mean squared tangent radius -- a Gaussian prior whose width follows the
        data, free of units.
      scale: length units per radian between the two halves of the dual coordinates: the fit
        runs on ``(a, b / scale)`` (1.0 is the paper). Unused in ``"split"`` space.
      iters, delta: IRLS reweighting steps after the first fit (default 10), and the floor
        of eq. (52); for ``"loess"``, the robust reweighting steps (default 3).
      causal: keep only the centre and the past half of each window (online filtering).
      params: a :class:`dqjax.SmootherParams` (learned window, metric, scale, Kalman noise)
        that replaces ``window``/``metric``/``scale``/``noise``.
      normalize: project ``Q`` onto the manifold first instead of rejecting non-unit input.
      rts: with ``method="kalman"``, run the RTS smoother after the filter (not causal).
      noise: :class:`dqjax.kalman.KalmanNoise` for ``method="kalman"``; default the paper's
        ``(q, r) = (0.5, 2)`` for rotation and ``(0.2, 1)`` for translation.
      unit_tol: tolerance of the unit check (default ``1e-4`` float32, ``1e-6`` float64).
      timestamps: ``(..., N)`` seconds, strictly increasing. The kernel is then over time:
        neighbours farther than the bandwidth (across a gap) get no weight; ``"kalman"``
        steps by the time differences. The gathered window stays ``window`` poses.
      bandwidth: kernel half-width in seconds (in samples without ``timestamps``), instead of
        ``window``; the gathered window is then the largest count within the bandwidth
        (computed from concrete timestamps; inside a trace ``window`` gives it). Default
        ``(window // 2 + 1)`` samples, times the median time step with ``timestamps``.
      degree, robust: for ``"loess"``, the local polynomial degree (0, 1 or 2) and the robust
        weights (``"bisquare"`` or ``"huber"``).
      placement: for ``"pca"``/``"wpca"``/``"irls"``, where on the fitted line the centre
        goes (an extension of the paper, see :meth:`dqjax.pca.LineFit.place`): ``0``
        (default) is the paper, the centre's own tangent coordinate projected onto the line;
        ``1`` is the intercept of a weighted straight-line fit of the along-line coordinates
        against time, so that the centre's own error along the line (which the projection
        keeps in full) is averaged away; values between blend the two (learnable through
        ``params``). Geodesics stay fixed points for every value.

    Outside a trace the input is checked and ``ValueError`` names the problem (shape, N < 2,
    window, NaN/Inf with the first bad index, non-unit poses with the index). Inside
    ``jit``/``vmap``/``grad`` only shapes and static arguments are checked.

    Called on concrete arrays, ``smooth`` compiles its kernel once per configuration (cached)
    and streams the windows through it in blocks of about 8,192, which keeps the working set
    in cache (several times faster on CPU than one pass over a million poses). Inside the
    caller's ``jit``/``grad`` it is one traced computation.
    """
    Q = float_array(Q, 8, "Q", "smooth")
    if Q.ndim < 2:
        raise ValueError(f"smooth: Q must have shape (..., N, 8), got {Q.shape}")
    n = Q.shape[-2]
    if n < 2:
        raise ValueError(f"smooth: need at least N = 2 poses, got N = {n}")
    if method not in METHODS:
        raise ValueError(f"smooth: method must be one of {METHODS}, got {method!r}")
    if space not in SPACES:
        raise ValueError(f"smooth: space must be one of {SPACES}, got {space!r}")
    if iters is None:
        iters = 3 if method == "loess" else 10
    if not isinstance(iters, (int, np.integer)) or iters < 0:
        raise ValueError(f"smooth: iters must be a non-negative integer, got {iters!r}")
    if degree not in (0, 1, 2):
        raise ValueError(f"smooth: degree must be 0, 1 or 2, got {degree!r}")
    if robust not in ("bisquare", "huber"):
        raise ValueError(f"smooth: robust must be 'bisquare' or 'huber', got {robust!r}")
    if placement is not None and params is None and validate.is_concrete(placement):
        pl = np.asarray(placement, np.float64)
        if pl.shape != () or not np.isfinite(pl):
            raise ValueError(f"smooth: placement must be a finite scalar, got {placement!r}")
        if float(pl) != 0 and method not in ("pca", "wpca", "irls"):
            raise ValueError("smooth: placement applies to method='pca', 'wpca' or 'irls' only")
        if float(pl) == 0:
            placement = None
    if rts and method != "kalman":
        raise ValueError("smooth: rts=True applies to method='kalman' only")
    if rts and causal:
        raise ValueError("smooth: the RTS smoother is not causal; use rts=False with causal=True")

    concrete = validate.is_concrete(Q)
    if concrete:
        Qn = np.asarray(Q)
        validate.check_finite(Qn, "Q", "smooth")
        if not normalize:
            tol = unit_tol if unit_tol is not None else (1e-4 if Q.dtype == jnp.float32 else 1e-6)
            validate.check_unit(Qn, tol, "smooth")
    if normalize:
        Q = dualquat.normalize(Q)

    t = None
    if timestamps is not None:
        if validate.is_concrete(timestamps):
            # epoch times lose their sub-second digits in float32: shift to the first sample
            # in float64 before casting to Q's dtype
            t64 = np.asarray(timestamps, np.float64)
            if t64.shape != Q.shape[:-1]:
                try:
                    t64 = np.broadcast_to(t64, Q.shape[:-1])
                except ValueError:
                    raise ValueError(
                        f"smooth: timestamps must have shape {Q.shape[:-1]} (..., N), "
                        f"got {t64.shape}"
                    ) from None
            validate.check_timestamps(t64, "smooth")
            t = jnp.asarray(t64 - t64[..., :1], Q.dtype)
        else:
            t = jnp.asarray(timestamps)
            if t.shape != Q.shape[:-1]:
                raise ValueError(
                    f"smooth: timestamps must have shape {Q.shape[:-1]} (..., N), got {t.shape}"
                )
            t = (t - jax.lax.stop_gradient(t[..., :1])).astype(Q.dtype)
    if bandwidth is not None and params is None:
        window = _window_for_bandwidth(bandwidth, t, n, window, causal)

    s = _resolve(n, window, metric, scale, causal, params, noise, Q.dtype, concrete)
    s = _with_bandwidth(s, method, t, bandwidth, params, window, Q.dtype)
    if params is not None:
        placement = params.placement
    if placement is not None and method in ("pca", "wpca", "irls"):
        pl = jnp.asarray(placement, Q.dtype)
        if pl.shape != ():
            raise ValueError(f"smooth: placement must be a scalar, got shape {pl.shape}")
        s = s._replace(placement=pl)
    if method == "kalman":
        dt = None
        if t is not None:
            # steps in units of the median sample interval: the noise parameters keep their
            # per-sample meaning, and a gap of k samples predicts k steps ahead
            dt = jnp.diff(t, axis=-1) / _median_step(t)
            dt = jnp.concatenate([jnp.ones_like(t[..., :1]), dt], axis=-1)
        if concrete:  # one compiled call (op-by-op dispatch around the scan costs ~2x)
            return _kalman_jit(Q, s.noise, dt=dt, rts=rts)
        return kalman.kalman_smooth(Q, s.noise, dt=dt, rts=rts)
    if params is not None and params.max_half * 2 + 1 > n:
        raise ValueError(
            f"smooth: the learned window's maximum ({2 * params.max_half + 1} poses) is longer "
            f"than the sequence (N = {n} poses)"
        )
    plan = Plan(
        tuple(int(k) for k in s.offs),
        method,
        space,
        int(iters),
        float(delta),
        s.relative,
        int(degree),
        robust,
        t is not None,
        placed=s.placement is not None,
    )
    stream = (
        concrete
        and validate.is_concrete(s.scale)
        and (s.metric is None or validate.is_concrete(s.metric))
        and (s.soft is None or validate.is_concrete(s.soft))
    )
    stream = stream and (s.bandwidth is None or validate.is_concrete(s.bandwidth))
    stream = stream and (t is None or validate.is_concrete(t))
    stream = stream and (s.placement is None or validate.is_concrete(s.placement))
    return _run_windows(Q, t, s, plan, stream)
