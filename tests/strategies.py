"""hypothesis strategies: rotations and translations at separate scales, including points
just below and just above every series switch point of dqjax.series (for both dtypes)."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from dqjax import series

BATCH_SHAPES = [(), (5,), (3, 1, 2)]


def _switch_angles() -> list[float]:
    """Half-angles phi just below/above each switch point (exp: on phi^2; log: on sin^2)."""
    out = []
    for dt in ("float32", "float64"):
        for name in ("cos", "sinc", "gamma"):
            p = np.sqrt(series.threshold(name, dt))
            out += [p * (1 - 1e-4), p * (1 + 1e-4)]
        for name in ("asin_ratio", "asin_beta"):
            p = float(np.arcsin(np.sqrt(series.threshold(name, dt))))
            out += [p * (1 - 1e-4), p * (1 + 1e-4)]
    return [x for x in out if x < np.pi / 2]


SWITCH_ANGLES = _switch_angles()

half_angles = st.one_of(
    st.just(0.0),
    st.floats(1e-12, 1e-6),
    st.floats(1e-6, 1e-2),
    st.sampled_from(SWITCH_ANGLES),
    st.floats(1e-2, np.pi / 2 - 1e-3),
    st.floats(np.pi / 2 - 1e-3, np.pi / 2 - 1e-7),  # near 180 degrees
)
trans_scales = st.one_of(
    st.just(0.0), st.floats(1e-9, 1e-4), st.floats(1e-2, 1.0), st.floats(1.0, 10.0)
)


@st.composite
def unit_vectors(draw, shape):
    seed = draw(st.integers(0, 2**32 - 1))
    v = np.random.default_rng(seed).normal(size=(*shape, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@st.composite
def tangents(draw, shape=None, max_half_angle=np.pi / 2):
    """Tangent 6-vectors (a, b): |a| drawn from the half-angle regimes, b at its own scale."""
    if shape is None:
        shape = draw(st.sampled_from(BATCH_SHAPES))
    n = int(np.prod(shape)) if shape else 1
    phis = np.array([min(draw(half_angles), max_half_angle) for _ in range(n)])
    scales = np.array([draw(trans_scales) for _ in range(n)])
    axes = draw(unit_vectors((n,)))
    dirs = draw(unit_vectors((n,)))
    xi = np.concatenate([axes * phis[:, None], dirs * scales[:, None]], axis=-1)
    return xi.reshape(*shape, 6)
