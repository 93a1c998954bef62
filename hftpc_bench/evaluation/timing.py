"""Timing statistics over declared step sets (METRIC_DEFINITIONS "timing", "step_sets").

Every headline time is over the solver steps, printed with its n, so two controllers' times
are compared over the same kind of step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hftpc_bench.evaluation.signals import NAN, as_1d, check_ts


@dataclass(frozen=True)
class TimingStats:
    """Median, p95, p99, max, mean (ms) of one step set, always with its n."""

    median: float
    p95: float
    p99: float
    max: float
    mean: float
    n: int

    def as_dict(self) -> dict[str, float | int]:
        return {"median": self.median, "p95": self.p95, "p99": self.p99, "max": self.max,
                "mean": self.mean, "n": self.n}


def timing_summary(ms: Any) -> TimingStats:
    """Median, p95, p99, max, mean and count of per-step times (NaNs dropped).

    Percentiles use numpy's linear interpolation; an empty input gives NaNs and n = 0.
    """
    a = as_1d(ms, "ms") if np.size(ms) else np.zeros(0)
    a = a[~np.isnan(a)]
    if a.size == 0:
        return TimingStats(NAN, NAN, NAN, NAN, NAN, 0)
    return TimingStats(
        median=float(np.percentile(a, 50, method="linear")),
        p95=float(np.percentile(a, 95, method="linear")),
        p99=float(np.percentile(a, 99, method="linear")),
        max=float(np.max(a)),
        mean=float(np.mean(a)),
        n=int(a.size),
    )


def timing_stats(ms: Any) -> dict[str, float | int]:
    """`timing_summary` as a plain dict (NaN kept), for array-level callers."""
    return timing_summary(ms).as_dict()


def deadline_misses(step_ms: Any, Ts: float) -> int:
    """Number of steps whose controller time exceeded the sample time (step_ms > Ts*1000)."""
    Ts = check_ts(Ts)
    a = as_1d(step_ms, "step_ms") if np.size(step_ms) else np.zeros(0)
    with np.errstate(invalid="ignore"):
        return int(np.count_nonzero(a > Ts * 1000.0))


def cpu_explained_misses(step_ms: Any, step_cpu_ms: Any, Ts: float) -> int:
    """Deadline misses the machine explains: steps over Ts by wall time whose own thread CPU
    time is within Ts (the step was preempted or slowed by other load, not too much work)."""
    Ts = check_ts(Ts)
    wall = as_1d(step_ms, "step_ms") if np.size(step_ms) else np.zeros(0)
    cpu = as_1d(step_cpu_ms, "step_cpu_ms") if np.size(step_cpu_ms) else np.zeros(0)
    if cpu.shape != wall.shape:
        raise ValueError("step_ms and step_cpu_ms need the same length")
    with np.errstate(invalid="ignore"):
        return int(np.count_nonzero((wall > Ts * 1000.0) & (cpu <= Ts * 1000.0)))


def solver_steps(solve_ms: Any, warmup: Any) -> np.ndarray:
    """Mask of the timed steps that called a solver: a finite solve_ms, warm-up row excluded.

    This is the step set of every headline time and ratio: hftpc skips the solve near its
    target (`at_target`) and on steps it cannot certify, where a step costs microseconds,
    so a median over all steps would mix two kinds of step (see METRIC_DEFINITIONS)."""
    solve = as_1d(solve_ms, "solve_ms") if np.size(solve_ms) else np.zeros(0)
    warm = np.asarray(warmup, dtype=bool).reshape(-1)
    return np.isfinite(solve) & ~warm


@dataclass(frozen=True)
class StepCounts:
    """How the timed steps split (METRIC_DEFINITIONS "step_sets")."""

    timed: int
    solver_called: int
    solved: int
    at_target: int
    failed: int
    warmup: int

    def as_dict(self) -> dict[str, int]:
        return {"timed": self.timed, "solver_called": self.solver_called,
                "solved": self.solved, "at_target": self.at_target, "failed": self.failed,
                "warmup": self.warmup}


@dataclass(frozen=True)
class StepSetTiming:
    """A controller's timing, each figure over its declared step set (`step_set`)."""

    step_set: str
    solve_ms: TimingStats
    step_ms: TimingStats
    step_ms_all_steps: TimingStats
    counts: StepCounts
    deadline_misses: int
    overhead_ratio: float
    # the step's own thread CPU time over the same solver steps; misses whose CPU time is
    # within Ts (cpu_explained_misses); None for a log without the CPU column
    step_cpu_ms: TimingStats | None = None
    deadline_misses_cpu_within_ts: int | None = None

    def as_dict(self) -> dict[str, Any]:
        """summary.json's `timing` (NaN kept; the summary makes it JSON-safe)."""
        return {"step_set": self.step_set, "solve_ms": self.solve_ms.as_dict(),
                "step_ms": self.step_ms.as_dict(),
                "step_ms_all_steps": self.step_ms_all_steps.as_dict(),
                "counts": self.counts.as_dict(), "deadline_misses": self.deadline_misses,
                "overhead_ratio": self.overhead_ratio,
                **({} if self.step_cpu_ms is None else {
                    "step_cpu_ms": self.step_cpu_ms.as_dict(),
                    "deadline_misses_cpu_within_ts": self.deadline_misses_cpu_within_ts})}


def step_set_summary(solve_ms: Any, step_ms: Any, *, statuses: Sequence[str], failed: Any,
                     warmup: Any, Ts: float, step_cpu_ms: Any = None) -> StepSetTiming:
    """Timing over declared step sets (METRIC_DEFINITIONS "timing", "step_sets").

    Headline `solve_ms` / `step_ms` / `overhead_ratio`: the solver steps (`solver_steps`);
    `step_ms_all_steps`: every timed step; `counts`: how the timed steps split (solver
    called, solved, skipped at target, failed; warm-up rows are not timed);
    `deadline_misses`: over every timed step (a deadline concerns every step);
    `step_cpu_ms` (optional, the step's thread CPU time): over the solver steps too, with
    the misses whose CPU time stays within Ts (`cpu_explained_misses`)."""
    solve = as_1d(solve_ms, "solve_ms") if np.size(solve_ms) else np.zeros(0)
    step = as_1d(step_ms, "step_ms") if np.size(step_ms) else np.zeros(0)
    warm = np.asarray(warmup, dtype=bool).reshape(-1)
    fail = np.asarray(failed, dtype=bool).reshape(-1)
    status = np.asarray(list(statuses), dtype=object).astype(str)
    timed = ~warm
    called = solver_steps(solve, warm)
    solve_stats = timing_summary(solve[called])
    step_stats = timing_summary(step[called])
    sm, stm = solve_stats.median, step_stats.median
    overhead = stm / sm if (math.isfinite(sm) and math.isfinite(stm) and sm > 0) else NAN
    return StepSetTiming(
        step_set="solver_steps",
        solve_ms=solve_stats,
        step_ms=step_stats,
        step_ms_all_steps=timing_summary(step[timed]),
        counts=StepCounts(
            timed=int(np.count_nonzero(timed)),
            solver_called=int(np.count_nonzero(called)),
            solved=int(np.count_nonzero(called & ~fail)),
            at_target=int(np.count_nonzero(timed & (status == "at_target"))),
            failed=int(np.count_nonzero(timed & fail)),
            warmup=int(np.count_nonzero(warm)),
        ),
        deadline_misses=deadline_misses(step[timed], Ts),
        overhead_ratio=overhead,
        **({} if step_cpu_ms is None or not np.size(step_cpu_ms) else _cpu_part(
            as_1d(step_cpu_ms, "step_cpu_ms"), step, called, timed, Ts)),
    )


def _cpu_part(cpu: np.ndarray, step: np.ndarray, called: np.ndarray, timed: np.ndarray,
              Ts: float) -> dict[str, Any]:
    """The CPU-time fields of StepSetTiming (a log written before the column was: all NaN)."""
    if np.all(np.isnan(cpu)):
        return {}
    return {"step_cpu_ms": timing_summary(cpu[called]),
            "deadline_misses_cpu_within_ts": cpu_explained_misses(step[timed], cpu[timed], Ts)}


def step_set_timing(solve_ms: Any, step_ms: Any, *, statuses: Sequence[str], failed: Any,
                    warmup: Any, Ts: float, step_cpu_ms: Any = None) -> dict[str, Any]:
    """`step_set_summary` as a plain dict (NaN kept), for array-level callers."""
    return step_set_summary(solve_ms, step_ms, statuses=statuses, failed=failed,
                            warmup=warmup, Ts=Ts, step_cpu_ms=step_cpu_ms).as_dict()


def step_time_ratio(numerator_ms: float | None, denominator_ms: float | None) -> float | None:
    """numerator / denominator of two median step times (the run's subject over its
    reference everywhere it is printed: the run summary, the report, the regression gate,
    the sweep; evaluation/comparison.py); None when either
    is missing or not finite, or the denominator is not positive."""
    if numerator_ms is None or denominator_ms is None:
        return None
    a, b = float(numerator_ms), float(denominator_ms)
    if not (math.isfinite(a) and math.isfinite(b)) or b <= 0:
        return None
    return a / b


def shifted_geometric_mean(x: Any, shift: float = 10.0) -> float:
    """exp(mean(log(x + shift))) - shift, as in qpbenchmark: robust to a few huge times.

    Requires x + shift > 0; NaNs are dropped; empty -> NaN.
    """
    a = as_1d(x, "x") if np.size(x) else np.zeros(0)
    a = a[~np.isnan(a)]
    if a.size == 0:
        return NAN
    s = a + float(shift)
    if np.any(s <= 0):
        raise ValueError("shifted_geometric_mean needs x + shift > 0 for every value")
    return float(np.exp(np.mean(np.log(s))) - float(shift))
