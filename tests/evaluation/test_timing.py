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


def test_step_time_ratio_needs_two_finite_times() -> None:
    assert M.step_time_ratio(3.0, 1.5) == 2.0
    assert M.step_time_ratio(0.0, 2.0) == 0.0
    for a, b in ((None, 1.0), (1.0, None), (1.0, 0.0), (float("nan"), 1.0), (1.0, math.inf)):
        assert M.step_time_ratio(a, b) is None


def test_typed_timing_is_the_dict_of_the_arrays_api() -> None:
    solve = np.array([50.0, 1.0, np.nan, 3.0])
    step = np.array([60.0, 1.5, 0.01, 3.5])
    kw = dict(statuses=["optimal", "optimal", "at_target", "optimal"],
              failed=np.zeros(4, bool), warmup=np.arange(4) == 0, Ts=0.1)
    typed = M.step_set_summary(solve, step, **kw)
    assert typed.as_dict() == M.step_set_timing(solve, step, **kw)
    assert typed.step_ms.n == 2 and typed.counts.at_target == 1 and typed.step_set == "solver_steps"


def test_cpu_explained_misses_are_over_ts_by_wall_within_it_by_cpu() -> None:
    wall = np.array([5.0, 25.0, 30.0, 40.0, np.nan])
    cpu = np.array([4.0, 8.0, 20.0, 35.0, 1.0])
    # Ts = 20 ms: misses at 25, 30, 40; CPU <= 20 at the first two (20.0 counts as within)
    assert M.deadline_misses(wall, 0.02) == 3
    assert M.cpu_explained_misses(wall, cpu, 0.02) == 2
    with pytest.raises(ValueError):
        M.cpu_explained_misses(wall, cpu[:2], 0.02)


def test_step_set_summary_carries_cpu_time_over_the_solver_steps() -> None:
    solve = np.array([50.0, 1.0, np.nan, 3.0, 2.0])
    step = np.array([60.0, 1.5, 0.01, 30.0, 2.5])
    cpu = np.array([55.0, 1.4, 0.01, 9.0, 2.4])
    kw = dict(statuses=["optimal", "optimal", "at_target", "optimal", "optimal"],
              failed=np.zeros(5, bool), warmup=np.arange(5) == 0, Ts=0.02)
    typed = M.step_set_summary(solve, step, step_cpu_ms=cpu, **kw)
    assert typed.step_cpu_ms.n == 3 and typed.step_cpu_ms.median == 2.4  # 1.4, 9.0, 2.4
    assert typed.deadline_misses == 1 and typed.deadline_misses_cpu_within_ts == 1
    d = typed.as_dict()
    assert d["step_cpu_ms"]["max"] == 9.0 and d["deadline_misses_cpu_within_ts"] == 1
    # a log without the CPU column (all NaN, or not given) has no CPU fields
    for none in (None, np.full(5, np.nan)):
        assert "step_cpu_ms" not in M.step_set_summary(solve, step, step_cpu_ms=none,
                                                       **kw).as_dict()
