"""One controller's summary from its step log: the metrics, the timing, the counts, typed.

`summarize_controller` reads a `StepLog` (step_log.py) and returns a `ControllerSummary`
whose `to_dict()` is the controller's entry of summary.json (README.md); the metrics are
the catalog's (metric_catalog.py, each a pure function of the run), the timing timing.py's.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hftpc_bench.evaluation import metric_catalog
from hftpc_bench.evaluation.json_values import json_safe
from hftpc_bench.evaluation.metric_inputs import MetricInputs, column_major, setpoint_steps
from hftpc_bench.evaluation.performance import closed_loop_growth
from hftpc_bench.evaluation.run_events import RunEvent
from hftpc_bench.evaluation.signals import check_ts
from hftpc_bench.evaluation.stability import Stability
from hftpc_bench.evaluation.statuses import mostly_failed, status_group
from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.evaluation.timing import StepSetTiming, step_set_summary

__all__ = ["ControllerSummary", "Stability", "TrackingMetrics", "setpoint_steps",
           "summarize_controller"]


@dataclass(frozen=True)
class TrackingMetrics:
    """The tracking, constraint and fault metrics of one run, one value per metric of the
    catalog (evaluation/metric_catalog.py) in its order, summary.json's key order; NaN is
    "not converged / undefined". `m.iae` reads a value by its key."""

    values: Mapping[str, Any]

    @classmethod
    def empty(cls) -> TrackingMetrics:
        """Every metric's value when no step ran."""
        return cls({m.key: m.empty() for m in metric_catalog.metrics()})

    @classmethod
    def computed(cls, inputs: MetricInputs) -> TrackingMetrics:
        """Every metric of the catalog, computed from one run."""
        return cls({m.key: m.compute(inputs) for m in metric_catalog.metrics()})

    def __getattr__(self, key: str) -> Any:
        if key.startswith("__") or key == "values":
            raise AttributeError(key)
        try:
            return self.values[key]
        except KeyError:
            metric_catalog.metric(key)  # UnknownMetricError for a key not in the catalog
            raise AttributeError(f"metric {key!r} was registered after this summary") from None

    def as_dict(self) -> dict[str, Any]:
        return dict(self.values)


@dataclass(frozen=True)
class ControllerSummary:
    """One controller's entry of summary.json. `metrics`/`timing` are None when no step ran
    (written as {}); the other optional parts are written only when set: the counts by
    `summarize_controller`, the run's own facts (status word, events, design, wall time) by
    the run (studies/run_summary.py)."""

    status: str  # ok | growing | diverged | failed
    metrics: TrackingMetrics | None
    timing: StepSetTiming | None
    failed_steps: int
    uncertified_steps: int
    steps_run: int
    steps_total: int
    status_counts: dict[str, int] | None = None
    status_groups: dict[str, int] | None = None
    stability: Stability | None = None
    run_status: str | None = None  # the closed loop's own status (loop.ControllerRun)
    solver_status_counts: dict[str, int] | None = None  # the backends' own words
    message: str | None = None
    events: Sequence[RunEvent] | None = None
    design: Mapping[str, Any] | None = None  # the controller's describe() (DesignFacts)
    wall: dict | None = None  # studies/run.py's wall_partition

    def with_run(self, **facts: Any) -> ControllerSummary:
        """The same summary with the run's own facts (run_status, events, ...) set."""
        return replace(self, **facts)

    def to_dict(self) -> dict[str, Any]:
        """The JSON-safe entry, keys in summary.json's order (NaN -> None)."""
        d: dict[str, Any] = {
            "status": self.status,
            "metrics": {} if self.metrics is None else self.metrics.as_dict(),
            "timing": {} if self.timing is None else self.timing.as_dict(),
            "failed_steps": self.failed_steps, "uncertified_steps": self.uncertified_steps,
            "steps_run": self.steps_run, "steps_total": self.steps_total}
        optional = {"status_counts": self.status_counts, "status_groups": self.status_groups,
                    "stability": None if self.stability is None else self.stability.as_dict(),
                    "run_status": self.run_status,
                    "solver_status_counts": self.solver_status_counts,
                    "message": self.message,
                    "events": None if self.events is None else [e.to_dict() for e in self.events],
                    "design": self.design,
                    "wall": self.wall}
        d.update({k: v for k, v in optional.items() if v is not None})
        return json_safe(d)


def summarize_controller(
    log: StepLog,
    *,
    Ts: float,
    tracked_output: int = 0,
    band_abs: float,
    band_rel: float,
    fault_onsets: Sequence[float],
    steps_total: int,
    u_min: Any = None,
    u_max: Any = None,
    y_min: Any = None,
    y_max: Any = None,
    reference_index: int = 0,
    setpoint_times: Sequence[float] | None = None,
    anticipation_s: float = 0.0,
    fault_windows: Sequence[Sequence[float | None]] | None = None,
) -> ControllerSummary:
    """All metrics of ONE controller's run from its step log (docs/methods.md): every
    metric of the catalog (metric_catalog.py), the timing and the counts.

    The tracked error is e = y_true[:, tracked_output] - r[:, reference_index] (default the
    reference of the first tracked output); `tracked_output` indexes the channels of y.
    Bounds `u_min`/`u_max`/`y_min`/`y_max` are per-channel arrays (None or +-inf: unbounded).
    Phases: the initial phase runs
    from the first sample to the first fault onset strictly after it (a start-up fault, onset
    <= first sample, is part of the initial phase); each later onset opens a fault phase that
    ends at the next onset or at the end of the run. Warm-up rows (each controller's first step)
    are excluded from the timing statistics only. `to_dict()` of the result is JSON-safe.

    `setpoint_times`: the set-point steps of the reference's specification
    (references.setpoint_steps); None falls back to jumps of r by more than the band in one
    sample. A phase ending at one of them whose error leaves the band only within
    `anticipation_s` (the preview lead) before it is judged up to that excursion
    (tracking.judged_end). `fault_windows`: (onset, end or None) of every fault event; the
    fault phases are tracking.fault_phases (a fault still active at a set-point step is
    judged in the phase after it too; None: each onset's phase only).
    """
    Ts = check_ts(Ts)
    n_rows = len(log)
    t = np.asarray(log.t, dtype=float)
    if not (0 <= tracked_output < log.y_true.shape[1]
            and 0 <= reference_index < log.r.shape[1]):
        raise ValueError(
            f"the step log needs output channel {tracked_output} and reference channel "
            f"{reference_index} to compute the tracking error")
    y = np.asarray(log.y_true[:, tracked_output], dtype=float)
    r = np.asarray(log.r[:, reference_index], dtype=float)
    e = y - r

    metrics = TrackingMetrics.empty() if n_rows == 0 else TrackingMetrics.computed(
        MetricInputs(log=log, Ts=Ts, t=t, y=y, r=r, e=e, band_abs=band_abs, band_rel=band_rel,
                     fault_onsets=fault_onsets, u_min=u_min, u_max=u_max, y_min=y_min,
                     y_max=y_max, setpoint_times=setpoint_times, anticipation_s=anticipation_s,
                     fault_windows=fault_windows))

    failed = np.asarray(log.failed, dtype=bool)
    statuses = [str(s) for s in log.status]
    timing = step_set_summary(
        np.asarray(log.solve_ms, dtype=float),
        np.asarray(log.step_ms, dtype=float),
        statuses=statuses,
        failed=failed,
        warmup=np.asarray(log.warmup, dtype=bool),
        Ts=Ts,
        step_cpu_ms=np.asarray(log.step_cpu_ms, dtype=float),
    )

    cert = np.asarray(log.certified, dtype=float)
    uncertified = int(np.count_nonzero(cert == 0.0))
    counts: dict[str, int] = {}
    for s in statuses:
        counts[s] = counts.get(s, 0) + 1
    status_counts = {k: counts[k] for k in sorted(counts)}
    groups: dict[str, int] = {}
    for word, c in status_counts.items():  # an unknown word raises (statuses.StepStatus);
        g = status_group(word) if word else "failed"  # no word (no status column): failed
        groups[g] = groups.get(g, 0) + c

    x = column_major(np.asarray(log.x, dtype=float))
    nonfinite = not (np.all(np.isfinite(x)) and np.all(np.isfinite(log.y_true)))
    stability = closed_loop_growth(x if x.shape[1] else np.zeros((0, 1)))
    if "diverged" in counts or nonfinite:
        run_status = "diverged"
    elif n_rows == 0 or mostly_failed(int(np.count_nonzero(failed)), n_rows):
        run_status = "failed"
    elif stability.verdict == "growing":
        run_status = "growing"
    else:
        run_status = "uncertified" if uncertified else "ok"  # never plain ok (statuses.py)

    return ControllerSummary(
        status=run_status,
        metrics=metrics,
        timing=timing,
        failed_steps=int(np.count_nonzero(failed)),
        uncertified_steps=uncertified,
        steps_run=n_rows,
        steps_total=int(steps_total),
        status_counts=status_counts,
        status_groups={g: groups[g] for g in sorted(groups)},
        stability=stability,
    )
