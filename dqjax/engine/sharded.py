"""Smoothing an array that is sharded over devices (:mod:`jax.sharding`), where it lies.

A concrete ``Q`` ``(..., N, 8)`` whose :class:`~jax.sharding.NamedSharding` splits its batch
axes, its time axis ``N``, or both, is smoothed by one :func:`jax.shard_map` program: each
device smooths its own shard through the blocks of :func:`dqjax.engine.blocks.map_blocks`,
and the result has the input's sharding. JAX's sharding is the distributed engine; this
module only says what each shard needs.

- Batch axes: the trajectories are independent, nothing is exchanged.
- The time axis (one mesh axis): each shard's windows reach ``lo`` poses into the shard
  before and ``hi`` into the shard after (the window's reach); those halos are exchanged
  with :func:`jax.lax.ppermute` between neighbouring devices, the ends of the sequence are
  edge-padded as on one device, and each shard's windows are masked by their global
  positions. The result equals the single-device one (the same kernel, the same windows).
  Each shard must hold at least the window's reach.

What the window is made from (its offsets, weights and kernel half-width, from the
timestamps) is settled before, from the whole sequence, as on one device. The input checks
of :func:`dqjax.smooth` run as sharded reductions (:func:`any_bad`), so no step gathers
the poses on one device.

Inside the caller's ``jit`` or ``grad`` the same program is traced in place, where the
placement is known (:func:`placement`): from the array's type, when the mesh's axes are
explicit (``jax.make_mesh(..., axis_types=(AxisType.Explicit,))`` and ``jax.set_mesh``);
else from ``dqjax.smooth(..., sharding=)`` (a ``NamedSharding``, or a ``PartitionSpec``
over the mesh set by ``jax.set_mesh``), which the call's settings carry. Without
either, a traced array's placement is unknown and XLA partitions the single-device program
(it gathers the windows: pass ``sharding=``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import AxisType, NamedSharding, PartitionSpec
from jaxtyping import Array, Float

from . import blocks, compiled, windows
from .lift import Win

__all__ = [
    "spec_of",
    "placement",
    "auto_axes",
    "place_like",
    "whole_in_time",
    "check",
    "run",
    "any_bad",
]


def named(sharding: Any) -> NamedSharding:
    """``sharding`` as a :class:`NamedSharding`: itself, or a :class:`PartitionSpec` over
    the mesh that ``jax.set_mesh`` set (an error that says so where there is none)."""
    if isinstance(sharding, NamedSharding):
        return sharding
    if isinstance(sharding, PartitionSpec):
        mesh = jax.sharding.get_abstract_mesh()
        if mesh.empty:
            raise ValueError(
                "smooth: sharding= is a PartitionSpec but no mesh is set: pass a "
                "NamedSharding(mesh, spec), or call inside `with jax.set_mesh(mesh):`"
            )
        return NamedSharding(mesh, sharding)
    raise TypeError(
        f"smooth: sharding= must be a NamedSharding or a PartitionSpec, got {type(sharding)!r}"
    )


def placement(x: Any, given: Any = None) -> tuple[Any, PartitionSpec] | None:
    """The mesh and partition spec (one entry per axis of ``x``) of a ``Q`` split over more
    than one device: a concrete array's :class:`NamedSharding`; for a traced one, the
    sharding ``given`` for the call (:class:`~dqjax.engine.call.Call`), else the sharding in
    its type (explicit mesh axes). ``None`` where it is on one device, replicated, or
    unknown."""
    s = given
    traced = isinstance(x, jax.core.Tracer)
    if s is not None and traced:  # as given
        s = named(s)
    elif not traced:  # concrete (smooth placed it where sharding= says)
        placed = spec_of(x)
        return None if placed is None else (placed[0].mesh, placed[1])
    else:
        try:
            s = jax.typeof(x).sharding
        except (TypeError, AttributeError):  # pragma: no cover - (not an array)
            return None
    if not isinstance(s, NamedSharding) or s.mesh.empty or s.mesh.size < 2:
        return None
    spec = tuple(s.spec) + (None,) * (x.ndim - len(s.spec))
    if all(e is None for e in spec):
        return None
    return s.mesh, PartitionSpec(*spec)


def spec_of(x: Any) -> tuple[NamedSharding, PartitionSpec] | None:
    """The sharding and its partition spec (one entry per axis of ``x``) when ``x`` is a
    concrete array split over more than one device by a :class:`NamedSharding`; else
    ``None`` (one device, replicated, or not a JAX array)."""
    s = getattr(x, "sharding", None)
    if not isinstance(s, NamedSharding) or len(s.device_set) < 2 or s.is_fully_replicated:
        return None
    spec = tuple(s.spec) + (None,) * (x.ndim - len(s.spec))
    return s, PartitionSpec(*spec)


def _names(entry: Any) -> tuple[str, ...]:
    return () if entry is None else (entry,) if isinstance(entry, str) else tuple(entry)


def _axis_size(mesh: Any, entry: Any) -> int:
    return int(np.prod([mesh.shape[a] for a in _names(entry)], dtype=int))


@contextlib.contextmanager
def auto_axes(Q: Array) -> Iterator[Array]:
    """Within this context: a concrete ``Q`` whose mesh has explicit axes, on the same
    devices in the same layout but over that mesh with its axes typed auto (and that mesh
    set), so that work written for one trajectory at a time (slices, stacks) is XLA's to
    partition; any other ``Q`` as it is."""
    s = getattr(Q, "sharding", None)
    mesh = getattr(s, "mesh", None)
    if isinstance(Q, jax.core.Tracer) or not _explicit(mesh):
        yield Q
        return
    auto = jax.sharding.Mesh(mesh.devices, mesh.axis_names,
                             axis_types=(AxisType.Auto,) * len(mesh.axis_names))  # fmt: skip
    with jax.set_mesh(auto):
        yield jax.device_put(Q, NamedSharding(auto, s.spec))


def place_like(x: Array, Q: Array) -> Array:
    """``x`` placed as the concrete ``Q`` lies (``x`` as it is where ``Q`` is on one
    device)."""
    placed = spec_of(Q)
    return x if placed is None else jax.device_put(x, placed[0])


def _explicit(mesh: Any) -> bool:
    """Whether a mesh has explicit axes (the sharding is then in the arrays' types)."""
    return AxisType.Explicit in getattr(mesh, "axis_types", ())


def whole_in_time(Q: Array, dt: Array | None, given: Any = None) -> tuple[Array, Array | None, Any]:
    """For a filter that runs along the whole sequence (the Kalman scan): ``Q`` with its
    time axis whole on each device (its batch axes as they were), the time steps ``dt``
    ``(..., N)`` placed alike, and the function that places a result back as ``Q`` lay.
    A ``Q`` not split over devices is returned as it is (``given``: :func:`placement`)."""
    placed = placement(Q, given)
    if placed is None:
        return Q, dt, lambda x: x
    mesh, spec = placed
    whole = NamedSharding(mesh, PartitionSpec(*spec[:-2], None, None))
    steps = NamedSharding(mesh, PartitionSpec(*spec[:-2], None))
    back = NamedSharding(mesh, spec)
    if not isinstance(Q, jax.core.Tracer):
        move = jax.device_put
    elif _explicit(mesh):
        move = jax.reshard
    else:
        move = jax.lax.with_sharding_constraint
    if dt is not None:
        dt = move(jnp.broadcast_to(dt, Q.shape[:-1]), steps)
    return move(Q, whole), dt, lambda x: move(x, back)


def check(Q: Array, spec: PartitionSpec, mesh: Any, reach: tuple[int, int]) -> None:
    """Raise ``ValueError`` where the sharding cannot be smoothed in place: the pose axis
    (8) split, the time axis split over more than one mesh axis, or shards along time shorter
    than the window's reach."""
    if spec[-1] is not None:
        raise ValueError(f"smooth: Q's last axis (the 8 pose coordinates) is sharded: {spec}")
    time = spec[-2]
    if len(_names(time)) > 1:
        raise ValueError(
            f"smooth: Q's time axis is sharded over several mesh axes {_names(time)}; "
            "shard it over one"
        )
    if time is not None:
        d = _axis_size(mesh, time)
        n_loc = Q.shape[-2] // d
        if n_loc < max(reach):
            raise ValueError(
                f"smooth: each of the {d} shards along time holds {n_loc} poses, fewer than "
                f"the window reaches ({max(reach)}); use fewer devices along time or a "
                "smaller window"
            )


def _shard(
    Q: Array,
    t: Array | None,
    win: Win,
    *,
    n: int,
    time_axis: str | None,
    devices: int,
    lengths: Array | None = None,
) -> Array:
    """One device's shard ``(..., n_loc, 8)``: its halos, its blocks, its centres
    (``lengths``: the shard's trajectories' valid lengths, :mod:`dqjax.engine.ragged`)."""
    shape = Q.shape
    n_loc = shape[-2]
    lo, hi = windows.reach(win.opts.offs)
    Qf = Q.reshape(-1, n_loc, 8)
    tf = None if t is None else t.reshape(-1, n_loc)
    b = Qf.shape[0]
    L, gb = blocks.layout(n_loc, b)
    nb, na = -(-b // gb), -(-n_loc // L)
    if time_axis is None:
        start = 0
        pad = lambda x: windows.pad(x, lo, hi, nb * gb - b, na * L - n_loc)
    else:
        i = jax.lax.axis_index(time_axis)
        start = i * n_loc

        def pad(x: Array) -> Array:
            """The halos from the neighbouring shards (edge values at the sequence's ends),
            then padding to whole blocks."""
            parts = [x]
            if lo:
                left = jax.lax.ppermute(
                    x[:, n_loc - lo :], time_axis, [(k, k + 1) for k in range(devices - 1)]
                )
                edge = jnp.broadcast_to(x[:, :1], left.shape)
                parts.insert(0, jnp.where(i == 0, edge, left))
            if hi:
                right = jax.lax.ppermute(
                    x[:, :hi], time_axis, [(k + 1, k) for k in range(devices - 1)]
                )
                edge = jnp.broadcast_to(x[:, -1:], right.shape)
                parts.append(jnp.where(i == devices - 1, edge, right))
            y = jnp.concatenate(parts, axis=1)
            return windows.pad(y, 0, 0, nb * gb - b, na * L - n_loc)

    P = pad(Qf)
    Pt = None if tf is None else pad(tf)
    # the shard's half-widths and lengths, padded
    bw, rows = blocks.per_sequence(win.bw, lengths, b=b, rows=nb * gb, n=n, xp=jnp)
    w = win.replace(bw=bw)
    out = blocks.map_blocks(P, Pt, w, n=n, L=L, gb=gb, start=start, rows=rows)
    return out[:b, :n_loc].reshape(shape)


def _program(
    Q: Array,
    t: Array | None,
    win: Win,
    *,
    mesh: Any,
    spec: PartitionSpec,
    lengths: Array | None = None,
) -> Array:
    n = Q.shape[-2]
    time_axis = spec[-2]
    devices = _axis_size(mesh, time_axis)
    tspec = PartitionSpec(*spec[:-1])
    bw = win.bw

    def body(q: Array, tq: Array | None, parts: tuple, ln: Array | None) -> Array:
        f, w, h = parts
        here = Win(f, w, h, win.opts)
        return _shard(q, tq, here, n=n, time_axis=time_axis, devices=devices, lengths=ln)

    rep = PartitionSpec()
    lspec = None if lengths is None else PartitionSpec(*spec[:-2])
    per_row = bw is not None and jnp.ndim(bw) >= 2  # one per sequence: placed as they are
    bspec = PartitionSpec(*spec[:-2], None) if per_row else rep
    in_specs = (spec, None if t is None else tspec, (rep, rep, bspec), lspec)
    # check_vma off: the fits start loops from window masks, which do not vary by device
    return jax.shard_map(body, mesh=mesh, in_specs=in_specs, out_specs=spec, check_vma=False)(
        Q, t, (win.filt, win.weights, bw), lengths
    )


def run(
    Q: Float[Array, "*batch N 8"],
    t: Float[Array, "*batch N"] | None,
    win: Win,
    *,
    placed: tuple[Any, PartitionSpec],
    traced: bool = False,
    lengths: Array | None = None,
) -> Float[Array, "*batch N 8"]:
    """:func:`dqjax.engine.blocks.run` of a ``Q`` that lies as ``placed`` (its mesh and
    partition spec, :func:`placement`) says (module doc), on its devices; returns an array
    with that sharding. Timestamps are placed with the same sharding (less the pose axis).
    ``traced``: inside the caller's trace (the program is traced in place, not compiled
    apart). ``lengths``: the valid length of each trajectory of a padded batch
    (:mod:`dqjax.engine.ragged`), placed as the batch axes are."""
    mesh, spec = placed
    check(Q, spec, mesh, windows.reach(win.opts.offs))
    bw = win.bw
    rows = NamedSharding(mesh, PartitionSpec(*spec[:-2]))  # per sequence: as the batch axes
    place = jax.device_put if not traced else jax.reshard if _explicit(mesh) else None
    if place is not None and bw is not None and jnp.ndim(bw) >= 2:
        bw = place(bw, NamedSharding(mesh, PartitionSpec(*spec[:-2], None)))
    if place is not None and lengths is not None:
        lengths = place(jnp.asarray(lengths, jnp.int32), rows)
    if traced:
        if t is not None:
            t = jnp.broadcast_to(jnp.asarray(t, Q.dtype), Q.shape[:-1])
            if _explicit(mesh):  # placed as Q's type is
                t = jax.reshard(t, NamedSharding(mesh, PartitionSpec(*spec[:-1])))
        return _program(Q, t, win.replace(bw=bw), mesh=mesh, spec=spec, lengths=lengths)
    if t is not None:
        t = jax.device_put(
            jnp.broadcast_to(jnp.asarray(t, Q.dtype), Q.shape[:-1]),
            NamedSharding(mesh, PartitionSpec(*spec[:-1])),
        )
    kernel = compiled.jit(_program, win.filt.compiler_options, ("mesh", "spec"))
    return kernel(Q, t, win.replace(bw=bw), mesh=mesh, spec=spec, lengths=lengths)


def any_bad(Q: Array, tol: float | None) -> bool:
    """For the checks of a sharded ``Q``, on its devices (sharded reductions): whether any
    pose holds NaN/Inf, or (``tol`` given) is not unit (``|r| = 1`` and ``r . s = 0`` within
    ``tol``). The caller names the first bad pose only then."""
    finite, err = jax.device_get(compiled.jit(_finite_and_unit)(Q))  # two scalars
    return bool(not finite or (tol is not None and err > tol))


def _finite_and_unit(Q: Array) -> tuple[Array, Array]:
    r, s = Q[..., :4], Q[..., 4:]
    nr = jnp.sqrt(jnp.sum(r * r, -1))
    ns = jnp.sqrt(jnp.sum(s * s, -1))
    err = jnp.maximum(jnp.abs(nr - 1), jnp.abs(jnp.sum(r * s, -1)) / jnp.maximum(1, ns))
    return jnp.all(jnp.isfinite(Q)), jnp.max(jnp.where(jnp.isnan(err), 0, err))
