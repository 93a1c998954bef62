"""Timing statistics by hand, and the hftpc / qp-mpc step-time ratio."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hftpc_bench.evaluation import metrics as M

# --------------------------------------------------------------------------- timing


def test_timing_stats_by_hand() -> None:
    s = M.timing_stats([4.0, 1.0, np.nan, 3.0, 100.0, 2.0])
    # sorted finite values 1, 2, 3, 4, 100; linear percentile at rank q*(n-1)
    assert s["n"] == 5
    assert s["median"] == 3.0
    assert s["p95"] == pytest.approx(4.0 + 0.8 * 96.0)
    assert s["p99"] == pytest.approx(4.0 + 0.96 * 96.0)
    assert s["max"] == 100.0
    assert s["mean"] == pytest.approx(22.0)
    empty = M.timing_stats([])
    assert empty["n"] == 0 and all(math.isnan(empty[k]) for k in ("median", "p99", "max"))


def test_deadline_misses_counts_strictly_longer_steps() -> None:
    assert M.deadline_misses([1.0, 20.0, 20.001, 35.0, np.nan], 0.02) == 2


def test_shifted_geometric_mean() -> None:
    assert M.shifted_geometric_mean([0.0, 0.0]) == pytest.approx(0.0)
    assert M.shifted_geometric_mean([5.0]) == pytest.approx(5.0)
    x = np.array([1.0, 10.0, 100.0])
    expected = math.exp(np.mean(np.log(x + 10.0))) - 10.0
    assert M.shifted_geometric_mean(x) == pytest.approx(expected)
    with pytest.raises(ValueError):
        M.shifted_geometric_mean([-20.0])
