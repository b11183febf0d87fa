"""Shared test set-up: float64 is enabled so that both dtypes can be exercised; every math
test takes the ``dtype`` fixture and builds its inputs in that dtype (dqjax preserves it)."""

from __future__ import annotations

import jax
import numpy as np
import pytest

jax.config.update("jax_enable_x64", True)

# Tolerances per dtype (absolute, for quantities of order one).
TOL = {np.float32: 5e-5, np.float64: 1e-10}


@pytest.fixture(params=[np.float32, np.float64], ids=["f32", "f64"])
def dtype(request):
    return request.param


def tol(dtype, scale: float = 1.0) -> float:
    return TOL[dtype] * scale
