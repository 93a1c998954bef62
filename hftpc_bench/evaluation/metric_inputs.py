"""What every metric function reads: one controller's step log, its tracked error and the
run's facts, with the quantities several metrics share (the band, the phases) computed once.

metric_catalog.py's functions take a `MetricInputs`; summary.py builds one per controller
run (docs/methods.md). The phases follow summarize_controller's docstring: the initial phase
runs from the first sample to the first fault onset or set-point step strictly after it; the
fault phases are tracking.fault_phases.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from hftpc_bench.evaluation.performance import (
    band,
    chattering_interval,
    convergence_time,
    max_violation,
    reference_amplitude,
)
from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.evaluation.tracking import FaultPhase, fault_phases, judged_end

__all__ = ["MetricInputs", "column_major", "setpoint_steps"]


def _phases(t0: float, t_end: float, onsets: Sequence[float]) -> list[float]:
    """Fault onsets strictly inside the run (sorted, unique)."""
    return sorted({float(o) for o in onsets if o is not None and t0 < float(o) < t_end})


def setpoint_steps(t: np.ndarray, r: np.ndarray, eps: float) -> list[float]:
    """Instants where the reference jumps by more than the band in one sample (batch phases):
    convergence is judged within the set-point it is converging to, not across a step."""
    if r.size < 2:
        return []
    jumps = np.flatnonzero(np.abs(np.diff(r)) > eps) + 1
    return [float(t[j]) for j in jumps]


def _next_boundary(after: float, boundaries: Sequence[float], t_end: float) -> float:
    later = [b for b in boundaries if b > after + 1e-12]
    return min(later) if later else t_end


def column_major(a: np.ndarray) -> np.ndarray:
    """A (T, channels) signal laid out column by column, as the metrics have always summed
    it (it came from a DataFrame): the order of a float sum sets its last bits."""
    return np.asfortranarray(a)


@dataclass(frozen=True, eq=False)
class MetricInputs:
    """One controller's run as the metric functions see it (at least one step ran).

    `e = y - r` is the tracked error (true output minus its reference); `t` the sample times.
    The bounds are per-channel arrays (None or +-inf: unbounded). The derived properties are
    computed on first use and kept, so metrics that share a quantity compute it once."""

    log: StepLog
    Ts: float
    t: np.ndarray
    y: np.ndarray
    r: np.ndarray
    e: np.ndarray
    band_abs: float
    band_rel: float
    fault_onsets: Sequence[float]
    u_min: Any = None
    u_max: Any = None
    y_min: Any = None
    y_max: Any = None
    setpoint_times: Sequence[float] | None = None
    anticipation_s: float = 0.0
    fault_windows: Sequence[Sequence[float | None]] | None = None

    @cached_property
    def eps(self) -> float:
        """The convergence band (METRIC_DEFINITIONS "band")."""
        return band(reference_amplitude(self.r, self.e), self.band_abs, self.band_rel)

    @cached_property
    def t0(self) -> float:
        return float(self.t[0])

    @cached_property
    def t_end(self) -> float:
        """Exclusive end: the last sample belongs to the last phase."""
        return float(self.t[-1]) + self.Ts

    @cached_property
    def setpoint_steps(self) -> list[float]:
        """Set-point steps inside the run: the specification's, else the reference's jumps."""
        if self.setpoint_times is None:
            return setpoint_steps(self.t, self.r, self.eps)
        return sorted({float(s) for s in self.setpoint_times if self.t0 < float(s) < self.t_end})

    def judged_end(self, start: float, end: float) -> float:
        """tracking.judged_end of the phase [start, end) with this run's set-point steps."""
        return judged_end(self.t, self.e, self.eps, start, end, self.setpoint_steps,
                          self.anticipation_s)

    @cached_property
    def first_end(self) -> float:
        """Where the initial phase is judged up to."""
        onsets_in = _phases(self.t0, self.t_end, self.fault_onsets)
        boundaries = sorted(set(onsets_in) | set(self.setpoint_steps))
        return self.judged_end(self.t0, _next_boundary(self.t0, boundaries, self.t_end))

    @cached_property
    def fault_phases(self) -> list[FaultPhase]:
        return fault_phases(self.t0, self.t_end, self.Ts,
                            _phases(self.t0, self.t_end, self.fault_onsets),
                            self.setpoint_steps, self.fault_windows)

    @cached_property
    def phase_windows(self) -> list[tuple[float, float]]:
        """(start, end) of every fault phase."""
        return [(ph.start, ph.end) for ph in self.fault_phases]

    @cached_property
    def judged_phases(self) -> list[tuple[float, float]]:
        """(start, judged end) of every fault phase."""
        return [(on, self.judged_end(on, end)) for on, end in self.phase_windows]

    @cached_property
    def per_phase_convergence(self) -> list[float]:
        return [convergence_time(self.t, self.e, self.eps, on, nxt)
                for on, nxt in self.judged_phases]

    @cached_property
    def faulty_chattering(self) -> list[float]:
        """[min e, max e] over the fault phases after their convergence, NaNs if none."""
        lo_f, hi_f = math.inf, -math.inf
        for on, nxt in self.judged_phases:
            lo, hi = chattering_interval(self.t, self.e, self.eps, on, nxt)
            if not math.isnan(lo):
                lo_f, hi_f = min(lo_f, lo), max(hi_f, hi)
        return [lo_f, hi_f] if math.isfinite(lo_f) else [math.nan, math.nan]

    @cached_property
    def u(self) -> np.ndarray:
        return column_major(np.asarray(self.log.u, dtype=float))

    @cached_property
    def y_all(self) -> np.ndarray:
        """Every true output channel."""
        return column_major(np.asarray(self.log.y_true, dtype=float))

    @cached_property
    def input_violation(self) -> float:
        return max_violation(self.u, self.u_min, self.u_max) if self.u.shape[1] else 0.0

    @cached_property
    def output_violation(self) -> float:
        return (max_violation(self.y_all, self.y_min, self.y_max) if self.y_all.shape[1]
                else 0.0)

    @cached_property
    def sorted_onsets(self) -> list[float]:
        """Every fault onset given, inside the run or not, sorted."""
        return sorted(float(o) for o in self.fault_onsets if o is not None)

    @cached_property
    def detected(self) -> np.ndarray:
        return np.asarray(self.log.fault_detected, dtype=bool)
