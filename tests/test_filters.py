"""The shared properties of every filter, driven by one registry (tests/registry.py): oracle
agreement, geodesic fixed point, left invariance, sign flips, batch = loop = vmap, jit =
eager = the block loop, the pytree contract, finite gradients at degenerate inputs in both dtypes,
and gradients against finite differences."""

from __future__ import annotations

import io

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

import dqjax
from dqjax import filters
from dqjax.engine import blocks, compiled
from tests.conftest import tol
from tests.jitted import jdq
from tests.oracles import pose_mats, same_pose
from tests.registry import ENTRIES, WINDOWED, each
from tests.trajectories import curved, geodesic, truth_and_noisy


def _ids(e, opts):
    return e.name + ("" if not opts else "-" + "-".join(sorted(opts)))


# every entry's own configuration in the quick tier, its other options in the full suite
CONFIGS = [pytest.param(e, opts, id=_ids(e, opts), marks=[pytest.mark.slow] if opts else [])
           for e in ENTRIES for opts in ({},) + e.options]  # fmt: skip


@pytest.mark.parametrize("entry,opts", CONFIGS)
def test_matches_the_oracle(entry, opts):
    """float64, <= 1e-8, truncated windows at both ends included."""
    Q = curved(np.random.default_rng(0), 30, noise=0.004)  # the shape of the tests below
    out = dqjax.smooth(jnp.asarray(Q), entry.build(7, **opts))
    np.testing.assert_allclose(pose_mats(out), entry.oracle(Q, 7, **opts), atol=1e-8)


def _screw(N, start=True):
    """A screw motion about an axis through the origin: a geodesic of DH1 and of H1 x R3."""
    xi = np.array([0.01, -0.02, 0.015, 0.01, -0.02, 0.015]) * 2
    G = np.asarray(jdq.exp(np.array([0.3, 1.0, -0.2, 2.0, -1.0, 0.5]))) if start else None
    return geodesic(N, xi, G)


@pytest.mark.parametrize("entry", each(WINDOWED), ids=repr)
def test_geodesic_is_a_fixed_point(dtype, entry):
    Q = _screw(30).astype(dtype)
    out = np.asarray(dqjax.smooth(Q, entry.build(7)))
    tol = 3e-5 if dtype == np.float32 else 1e-10
    assert max(same_pose(a, b) for a, b in zip(out, Q, strict=True)) <= tol


@pytest.mark.parametrize("entry", each(WINDOWED), ids=repr)
def test_left_invariance(dtype, entry):
    Q = curved(np.random.default_rng(2), 30, noise=0.01)
    G = np.asarray(jdq.exp(np.array([0.9, -0.4, 0.3, 5.0, -3.0, 2.0])))
    f = entry.build(7)
    a = np.asarray(dqjax.smooth(np.asarray(jdq.mul(G, Q)).astype(dtype), f))
    b = np.asarray(jdq.mul(G.astype(dtype), dqjax.smooth(Q.astype(dtype), f)))
    tol = 2e-4 if dtype == np.float32 else 1e-9
    assert max(same_pose(x, y) for x, y in zip(a, b, strict=True)) <= tol


@pytest.mark.parametrize("entry", each(ENTRIES), ids=repr)
def test_sign_flips_do_not_change_the_result(dtype, entry):
    rng = np.random.default_rng(3)
    Q = curved(rng, 30, noise=0.01).astype(dtype)
    flips = rng.choice([-1.0, 1.0], size=(30, 1)).astype(dtype)
    f = entry.build(7)
    a, b = np.asarray(dqjax.smooth(Q, f)), np.asarray(dqjax.smooth(Q * flips, f))
    tol = 1e-4 if dtype == np.float32 else 1e-9
    assert max(same_pose(x, y) for x, y in zip(a, b, strict=True)) <= tol
    assert dqjax.smooth(Q, f).dtype == dtype


@pytest.mark.parametrize("entry", each(ENTRIES), ids=repr)
def test_batch_equals_loop_vmap_jit_and_the_block_loop(entry, monkeypatch):
    rng = np.random.default_rng(4)
    # 30 poses: the one-trajectory kernels are those of the tests above
    Qs = np.stack([curved(rng, 30, noise=0.01) for _ in range(6)]).reshape(2, 3, 30, 8)
    f = entry.build(7)
    batched = np.asarray(dqjax.smooth(Qs, f))
    loop = np.stack([np.asarray(dqjax.smooth(q, f)) for q in Qs.reshape(6, 30, 8)])
    np.testing.assert_allclose(batched.reshape(6, 30, 8), loop, atol=1e-10)
    # jit of vmap: the traced path, one trajectory at a time (one compilation for both)
    vm = jax.jit(jax.vmap(dqjax.smooth, in_axes=(0, None)))(Qs.reshape(6, 30, 8), f)
    np.testing.assert_allclose(np.asarray(vm), loop, atol=1e-10)
    # streaming in small blocks (several along each sequence and along the batch, the last
    # one padded) gives the same result
    monkeypatch.setattr(blocks, "CHUNK", 16)
    np.testing.assert_allclose(np.asarray(dqjax.smooth(Qs, f)), batched, atol=1e-10)
    # inside a trace (one piece at this size: the traced blocks, the gradient test below)
    traced = jax.jit(dqjax.smooth)(Qs, f)
    np.testing.assert_allclose(np.asarray(traced), batched, atol=1e-10)


@pytest.fixture
def traced_blocks(monkeypatch):
    """``traced_blocks(size)`` sets the windows per block inside a trace for the test. Every
    trace is dropped then and at the end (``jax.clear_caches``): ``smooth``'s jitted
    functions keep their traces, keyed on their arguments, not on the constant."""

    def size(windows: int) -> None:
        monkeypatch.setattr(blocks, "TRACED", windows)
        jax.clear_caches()

    yield size
    jax.clear_caches()


@pytest.mark.parametrize("name", [pytest.param("pca-dual", marks=pytest.mark.slow), "loess-split"])
def test_gradients_through_the_traced_blocks_equal_the_one_piece_gradient(
    dtype, name, traced_blocks, monkeypatch
):
    """Inside ``grad`` a sequence longer than a block goes through the blocks one at a time
    (lax.map, each checkpointed); value and gradient equal those of the sequence in one
    piece (TRACED above its length): a principal line in the dual space, and Loess in the
    split space (the default's fit)."""
    entry = next(e for e in ENTRIES if e.name == name)
    f = entry.build(5).astype(dtype)
    Q = curved(np.random.default_rng(13), 70, noise=0.01).astype(dtype)
    loss = lambda q: jnp.sum(dqjax.smooth(q, f)[..., 4:] ** 2)
    value_and_grad = lambda: jax.jit(jax.value_and_grad(loss))(Q)
    v1, g1 = value_and_grad()
    traced_blocks(32)  # three blocks along the sequence
    ran, real = [], blocks.map_blocks
    monkeypatch.setattr(
        blocks, "map_blocks", lambda *a, **k: ran.append(a[0].shape) or real(*a, **k)
    )
    v3, g3 = value_and_grad()
    assert ran, "the blocks' lax.map did not run"
    atol = tol(dtype, 10)
    np.testing.assert_allclose(float(v3), float(v1), rtol=tol(dtype))
    np.testing.assert_allclose(np.asarray(g3), np.asarray(g1), atol=atol * np.abs(g1).max())
    assert np.isfinite(np.asarray(g3)).all()


def test_stream_layout_rounds_the_block_up_to_a_bucket():
    """Block lengths: powers of two (at least 32) to 1,024, then multiples of 1,024, at
    most CHUNK, of an equal share of a long sequence; an equal share of the batch."""
    assert [blocks.bucket(n) for n in (1, 30, 32, 33, 600, 1024, 1025, 5000, 9000)] == [
        32, 32, 32, 64, 1024, 1024, 2048, 5120, blocks.CHUNK,
    ]  # fmt: skip
    for n, b in [(30, 9), (1000, 9), (10_000, 1), (10_000, 9), (100_000, 3), (200, 100)]:
        L, gb = blocks.layout(n, b)
        na, nb = -(-n // L), -(-b // gb)
        assert L in (blocks.bucket(L), blocks.CHUNK) and L <= blocks.CHUNK
        assert (na - 1) * L < n <= na * L and (nb - 1) * gb < b <= nb * gb
        assert gb * L <= max(blocks.CHUNK, L)
    assert blocks.layout(10_000, 9) == (5120, 1)  # two blocks of 5,120, not 2 x 8,192
    assert blocks.layout(1000, 9) == (1024, 5)  # two blocks of 5 sequences, not 8 + 1


@pytest.mark.slow
def test_lengths_in_one_bucket_share_the_compiled_kernel(monkeypatch):
    """Streamed calls compile the block kernel per block shape, not per sequence length:
    40 and 57 poses (one bucket of 64) compile it at most once (not at all when an earlier
    test compiled it), and both equal the plain per-window loop."""
    names = []

    def listener(event, secs, fun_name=None, **kw):
        if event.endswith("backend_compile_duration"):
            names.append(str(fun_name))

    entry = ENTRIES[0]
    f = entry.build(5)
    Q = curved(np.random.default_rng(11), 57, noise=0.01)
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        outs = [np.asarray(dqjax.smooth(Q[:n], f)) for n in (40, 57)]
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert sum("_block" in n for n in names) <= 1, names
    for out, n in zip(outs, (40, 57), strict=True):
        np.testing.assert_allclose(pose_mats(out), entry.oracle(Q[:n], 5), atol=1e-8)


@pytest.mark.slow
def test_a_filters_compiler_options_reach_its_block_kernel(monkeypatch):
    """Loess's kernels are compiled with its XLA options (no YNN reduction fusions), the
    line filters' with none; an option XLA does not know, or one that XLA_FLAGS sets, is
    dropped; the options do not change the result."""
    from dqjax.fits import loess

    assert filters.Loess.compiler_options == compiled.PLAIN_REDUCTIONS
    assert filters.PCA.compiler_options == filters.IRLS.compiler_options == ()
    Q = curved(np.random.default_rng(12), 40, noise=0.01)
    out = np.asarray(dqjax.smooth(Q, filters.Loess(5)))
    assert (blocks._block, compiled.PLAIN_REDUCTIONS, ("L",)) in compiled.KERNELS
    oracle = next(e for e in ENTRIES if e.name == "loess-dual").oracle
    np.testing.assert_allclose(pose_mats(out), oracle(Q, 5), atol=1e-8)
    assert compiled.supported((("xla_dqjax_no_such_option", "1"),)) is None
    args = (jnp.ones((9, 3, 64)), jnp.zeros((9, 64)), jnp.ones((9, 64)))
    fit = lambda Z, t, w: jnp.sum(Z * w[:, None], 0) + loess.fit_loess(Z, t, w, 2, 1)
    opts = compiled.supported(compiled.PLAIN_REDUCTIONS)
    if jax.default_backend() == "cpu" and opts is not None:
        text = jax.jit(fit, compiler_options=opts).lower(*args).compile().as_text()
        assert "ynn_fusion" not in text
    np.testing.assert_allclose(compiled.jit(fit, compiled.PLAIN_REDUCTIONS)(*args), fit(*args))
    monkeypatch.setenv("XLA_FLAGS", "--xla_cpu_experimental_ynn_fusion_type=reduce")
    compiled.supported.cache_clear()
    try:
        assert compiled.supported(compiled.PLAIN_REDUCTIONS) is None  # the user's flag wins
    finally:
        compiled.supported.cache_clear()


def test_a_block_loop_reports_its_progress(monkeypatch):
    """The progress bar (``smooth(..., progress=)``, the command line's): one update per
    block, in poses, and the same result. The shapes and blocks of the test above (its
    kernels). Two calls at once on two threads keep their own settings (no shared state)."""
    Qs = np.stack([curved(np.random.default_rng(4), 30, noise=0.01) for _ in range(6)])
    f = ENTRIES[0].build(7)
    monkeypatch.setattr(blocks, "CHUNK", 16)
    plain = np.asarray(dqjax.smooth(Qs.reshape(2, 3, 30, 8), f))
    log = io.StringIO()
    shown = np.asarray(dqjax.smooth(Qs.reshape(2, 3, 30, 8), f, progress=("smoothing test", log)))
    np.testing.assert_array_equal(shown, plain)
    text = log.getvalue()
    assert "smoothing test" in text and "100%" in text and "180/180" in text, text
    from concurrent.futures import ThreadPoolExecutor

    logs = [io.StringIO(), io.StringIO()]
    with ThreadPoolExecutor(2) as pool:
        bars = [None, ("call 1", logs[1])]
        runs = [pool.submit(dqjax.smooth, Qs.reshape(2, 3, 30, 8), f, progress=b) for b in bars]
        outs = [np.asarray(r.result()) for r in runs]
    np.testing.assert_array_equal(outs[0], plain)
    np.testing.assert_array_equal(outs[1], plain)
    assert "call 1" in logs[1].getvalue() and not logs[0].getvalue()


def _learnable(entry, dtype=None):
    """The entry's filter with every leaf in play: a soft window and non-default values."""
    if not entry.windowed:
        return filters.Kalman((0.4, 1.5, 0.3, 0.8), dtype=dtype)
    kw = {"scale": 0.8, "blend": (0.7, 0.9)}
    if not entry.name.startswith(("pca", "loess")):
        kw["metric"] = np.eye(6) * 1.5 + 0.2
    if not entry.name.startswith("loess"):
        kw["placement"] = 0.4
    if entry.name.startswith("irls"):
        kw["iters"] = 2
    f = entry.build(3, max_window=5, tau=0.3, dtype=dtype, **kw)
    # a half-width between integers: at h = 1 loess's kernel reaches the outermost
    # neighbours with weight exactly 0, and they join the robust median as h grows (a kink
    # of the loss that a finite difference straddles)
    return f.replace(window=f.window.replace(h=np.asarray(1.3, f.window.h.dtype)))


def _loss(out, truth):
    ang, dist = jdq.distance(out, truth)
    return jnp.mean(ang**2) + jnp.mean(dist**2)


TRAJ = {
    "constant": lambda: np.tile(np.asarray(jdq.exp(np.array([0.2, 0.1, 0, 1, 2, 3]))), (12, 1)),
    "geodesic": lambda: geodesic(12, np.array([0.02, 0.01, -0.03, 0.1, 0.0, 0.05])),
    "noisy": lambda: curved(np.random.default_rng(5), 12, noise=0.02),
    "identity": lambda: np.tile(np.eye(8)[0], (12, 1)),
    "half-turn": lambda: geodesic(12, np.array([np.pi / 2 / 11, 0, 0, 0.0, 0.1, 0])),
}


def _perturbed_loss(delta, Q, truth, f):
    """The loss of the filter's output on the poses ``Q exp(delta)``, against ``truth``."""
    return _loss(dqjax.smooth(jdq.mul(Q, jdq.exp(delta)), f), truth)


# one jitted gradient for the degenerate-input test and the finite-difference test (12 poses,
# float64): one compilation per entry serves both
_grads = jax.jit(jax.grad(_perturbed_loss, argnums=(0, 3)))


@pytest.mark.parametrize("entry", each(ENTRIES, quick=("loess-split",)), ids=repr)
def test_gradients_finite_at_degenerate_inputs(dtype, entry):
    """Constant poses, a geodesic, the identity, a turn up to 180 degrees and noise: the
    gradient with respect to the poses and to every leaf is finite (one compilation)."""
    f = _learnable(entry, dtype)
    truth = jnp.asarray(curved(np.random.default_rng(6), 12, noise=0.0), dtype)
    delta = jnp.zeros((12, 6), dtype)
    for name, make in TRAJ.items():
        gQ, gf = _grads(delta, jnp.asarray(make(), dtype), truth, f)
        assert isinstance(gf, type(f))
        for leaf in jax.tree_util.tree_leaves((gQ, gf)):
            assert np.all(np.isfinite(leaf)), (name, gf)


@pytest.mark.slow
@pytest.mark.parametrize("entry", each(ENTRIES), ids=repr)
def test_gradients_match_finite_differences(entry):
    """float64: the gradient with respect to the poses (tangent perturbations) and to each
    leaf, against central differences in random directions."""
    rng = np.random.default_rng(7)
    truth, Q = (jnp.asarray(x) for x in truth_and_noisy(rng, 12, noise=0.01, speed=0.06))
    f = _learnable(entry, np.float64)
    loss = jax.jit(_perturbed_loss)
    delta = np.zeros((12, 6))
    gd, gf = _grads(delta, Q, truth, f)
    eps = 1e-6
    u = rng.normal(size=delta.shape)
    fd = float(loss(delta + eps * u, Q, truth, f)) - float(loss(delta - eps * u, Q, truth, f))
    fd /= 2 * eps
    np.testing.assert_allclose(np.sum(np.asarray(gd) * u), fd, rtol=1e-5, atol=1e-10)
    leaves, tree = jax.tree_util.tree_flatten_with_path(f)
    grads = jax.tree_util.tree_leaves(gf)
    assert len(grads) == len(leaves)
    for k, (path, x) in enumerate(leaves):
        name = path[-1].name  # the window's h is (window, h)
        x = np.asarray(x)
        u = rng.normal(size=x.shape)
        if name == "L":
            u = np.tril(u)

        def step(s, k=k, x=x, u=u):
            moved = [jnp.asarray(x + s * u) if i == k else v for i, (_, v) in enumerate(leaves)]
            return float(loss(delta, Q, truth, jax.tree_util.tree_unflatten(tree, moved)))

        fd = (step(eps) - step(-eps)) / (2 * eps)
        got = float(np.sum(np.asarray(grads[k]) * u))
        if name == "log_scale" and (entry.name.endswith("split") or entry.name.startswith("loess")):
            # the scale couples the dual coordinates of a joint fit only: a split fit and
            # loess's blocks fitted apart are invariant to it
            assert abs(got) < 1e-9 and abs(fd) < 1e-6
            continue
        # 5e-5: the eigenvector's derivative is the implicit one of the converged direction,
        # regularised by 1e-6 trace(C) (fits/lines.top_eigvec), a relative bias of 1e-6 over
        # the eigen-gap (1.6e-5 seen for PCA's log_scale at these poses)
        np.testing.assert_allclose(got, fd, rtol=5e-5, atol=1e-10, err_msg=name)
        assert abs(fd) > 1e-9, name  # the leaf does move the loss


@pytest.mark.parametrize("entry", each(ENTRIES), ids=repr)
def test_pytree_contract_and_optax(entry):
    f = _learnable(entry)
    leaves, tree = jax.tree_util.tree_flatten(f)
    assert len(leaves) == len(f.leaf_names)
    g = jax.tree_util.tree_unflatten(tree, leaves)
    assert type(g) is type(f) and repr(g) == repr(f)
    # the settings are static: a different one is a different treedef (a jit cache key)
    other = f.replace(**{f._static[0]: getattr(f, f._static[0]) or 1})
    assert jax.tree_util.tree_structure(other) != tree or other._aux() == f._aux()
    opt = optax.adam(0.1)
    state = opt.init(f)
    up, _ = opt.update(jax.tree_util.tree_map(jnp.ones_like, f), state, f)
    stepped = optax.apply_updates(f, up)
    assert type(stepped) is type(f)
    assert any(
        not np.allclose(a, b)
        for a, b in zip(jax.tree_util.tree_leaves(stepped), leaves, strict=True)
    )
    with pytest.raises(AttributeError, match="immutable"):
        f.space = "dual"
    with pytest.raises(ValueError, match="unknown fields"):
        f.replace(nonsense=1)


@pytest.mark.parametrize("entry", each(ENTRIES), ids=repr)
def test_default_filter_equals_the_string_form(entry):
    """A filter built with no arguments is the method's default, and the string form builds
    the same pytree (settings and leaves): the same computation."""
    method = entry.name.split("-")[0]
    kw = {} if not entry.windowed else {"space": entry.name.split("-")[1]}
    a, b = filters.METHODS[method](**kw), filters.make(method, **kw)
    assert jax.tree_util.tree_structure(a) == jax.tree_util.tree_structure(b)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)
    if entry.windowed:
        assert a.window.size == filters.DEFAULT_WINDOW


def test_smooth_without_a_filter_is_the_data_only_choice():
    Q = curved(np.random.default_rng(8), 40, noise=0.01)
    a = np.asarray(dqjax.smooth(Q))
    np.testing.assert_array_equal(a, np.asarray(dqjax.smooth(Q, filters.Auto())))
    # a method's options without the method are an error, not a silent swap for loess
    b = np.asarray(dqjax.smooth(Q, filters.Loess(9)))
    np.testing.assert_array_equal(b, np.asarray(dqjax.smooth(Q, method="loess", window=9)))
    with pytest.raises(ValueError, match="window= are options of a method: give method="):
        dqjax.smooth(Q, window=9)


@pytest.mark.parametrize("entry", each(ENTRIES), ids=repr)
def test_causal_output_does_not_depend_on_the_future(entry):
    rng = np.random.default_rng(9)
    Q = curved(rng, 30, noise=0.01)  # the oracle test's causal kernels serve
    Q2 = Q.copy()
    Q2[20:] = np.asarray(jdq.mul(Q2[20:], jdq.exp(np.full(6, 0.3))))
    f = entry.build(7, causal=True) if entry.windowed else entry.build(7)
    a, b = np.asarray(dqjax.smooth(Q, f)), np.asarray(dqjax.smooth(Q2, f))
    np.testing.assert_allclose(a[:20], b[:20], atol=1e-12)
    assert np.abs(a[20:] - b[20:]).max() > 1e-3  # the change does reach the output


@pytest.mark.parametrize("entry", each(WINDOWED), ids=repr)
def test_smoothing_reduces_the_error_on_noisy_motion(dtype, entry):
    # 30 poses and window 7, the shapes of the tests above: their compiled kernels serve
    truth, noisy = truth_and_noisy(np.random.default_rng(10), 30, noise=0.02, speed=0.02)
    ang0, d0 = jdq.distance(noisy, truth)
    out = dqjax.smooth(noisy.astype(dtype), entry.build(7))
    ang, d = jdq.distance(jnp.asarray(out, np.float64), truth)
    assert float(jnp.mean(ang**2)) < 0.7 * float(jnp.mean(ang0**2))
    assert float(jnp.mean(d**2)) < 0.7 * float(jnp.mean(d0**2))
