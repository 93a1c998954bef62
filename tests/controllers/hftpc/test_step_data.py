"""The step data: the weight factor of a singular weight."""

from __future__ import annotations

import numpy as np

from hftpc_bench.controllers.hftpc.step_data import weight_factor


def test_singular_weight_factor_drops_zero_rows() -> None:
    L = weight_factor(np.array([[1.0, 0.0], [0.0, 0.0]]))
    assert L.shape == (1, 2) and np.allclose(L.T @ L, [[1.0, 0.0], [0.0, 0.0]])
    M = np.array([[2.0, 1.0], [1.0, 2.0]])
    L = weight_factor(M)
    assert L.shape == (2, 2) and np.allclose(L.T @ L, M)
