"""One controller's summary from its step log: the metrics, the timing, the counts, typed.

`summarize_controller` reads a `StepLog` (step_log.py) and returns a `ControllerSummary`
whose `to_dict()` is the controller's entry of summary.json (README.md); the pieces
are computed by the pure functions of performance.py, tracking.py and timing.py.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from hftpc_bench.evaluation.band_exit import band_lost
from hftpc_bench.evaluation.json_values import json_safe
from hftpc_bench.evaluation.performance import (
    band,
    chattering_index,
    chattering_interval,
    closed_loop_growth,
    convergence_time,
    detection_delay,
    error_range,
    fault_estimation_rms,
    iae,
    ise,
    max_violation,
    reference_amplitude,
)
from hftpc_bench.evaluation.run_events import RunEvent
from hftpc_bench.evaluation.signals import NAN, check_ts
from hftpc_bench.evaluation.stability import Stability
from hftpc_bench.evaluation.statuses import mostly_failed, status_group
from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.evaluation.timing import StepSetTiming, step_set_summary
from hftpc_bench.evaluation.tracking import (
    TIGHT_BAND_FACTOR,
    fault_onset_table,
    fault_phases,
    judged_end,
    output_interval,
    union_interval,
)

__all__ = ["ControllerSummary", "Stability", "TrackingMetrics", "setpoint_steps",
           "summarize_controller"]


@dataclass(frozen=True)
class TrackingMetrics:
    """The tracking, constraint and fault metrics of one run (METRIC_DEFINITIONS); NaN is
    "not converged / undefined". Field order is summary.json's key order."""

    convergence_time_s: float
    convergence_time_faulty_s: float
    convergence_time_faulty_per_phase_s: list[float]
    chattering_interval: list[float]
    chattering_interval_faulty: list[float]
    error_range: list[float]
    chattering_index: float
    iae: float
    ise: float
    max_violation: float
    max_input_violation: float
    max_output_violation: float
    fault_estimation_rms: float
    detection_delay_s: float
    false_alarm_time_s: float
    band: float
    output_interval: list[float]
    output_interval_faulty: list[float]
    fault_onsets: list[dict[str, float]]  # tracking.fault_onset_table
    setpoint_steps_s: list[float]
    tight_band: float
    band_lost: dict[str, Any] = field(default_factory=dict)  # band_exit.band_lost; {}: held

    def as_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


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


def _phases(t0: float, t_end: float, onsets: Sequence[float]) -> tuple[list[float], float]:
    """Fault onsets strictly inside the run (sorted, unique) and the end of the initial phase."""
    inside = sorted({float(o) for o in onsets if o is not None and t0 < float(o) < t_end})
    first = inside[0] if inside else t_end
    return inside, first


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


def _column_major(a: np.ndarray) -> np.ndarray:
    """A (T, channels) signal laid out column by column, as the metrics have always summed
    it (it came from a DataFrame): the order of a float sum sets its last bits."""
    return np.asfortranarray(a)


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
    """All metrics of ONE controller's run from its step log (docs/methods.md).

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

    metrics: TrackingMetrics
    if n_rows == 0:
        eps = NAN
        metrics = TrackingMetrics(
            convergence_time_s=NAN,
            convergence_time_faulty_s=NAN,
            convergence_time_faulty_per_phase_s=[],
            chattering_interval=[NAN, NAN],
            chattering_interval_faulty=[NAN, NAN],
            error_range=[NAN, NAN],
            chattering_index=NAN,
            iae=NAN,
            ise=NAN,
            max_violation=NAN,
            max_input_violation=NAN,
            max_output_violation=NAN,
            fault_estimation_rms=NAN,
            detection_delay_s=NAN,
            false_alarm_time_s=NAN,
            band=NAN,
            output_interval=[NAN, NAN],
            output_interval_faulty=[NAN, NAN],
            fault_onsets=[],
            setpoint_steps_s=[],
            tight_band=NAN,
        )
    else:
        eps = band(reference_amplitude(r, e), band_abs, band_rel)
        t0 = float(t[0])
        t_end = float(t[-1]) + Ts  # exclusive end: the last sample belongs to the last phase
        onsets_in, _ = _phases(t0, t_end, fault_onsets)
        steps_in = (setpoint_steps(t, r, eps) if setpoint_times is None else
                    sorted({float(s) for s in setpoint_times if t0 < float(s) < t_end}))
        boundaries = sorted(set(onsets_in) | set(steps_in))
        first_end = judged_end(t, e, eps, t0, _next_boundary(t0, boundaries, t_end),
                               steps_in, anticipation_s)

        ct = convergence_time(t, e, eps, t0, first_end)
        ci = chattering_interval(t, e, eps, t0, first_end)
        oi = output_interval(t, y, e, eps, t0, first_end)

        per_phase: list[float] = []
        fault_phases_: list[tuple[float, float]] = []
        lo_f, hi_f = math.inf, -math.inf
        phases = fault_phases(t0, t_end, Ts, onsets_in, steps_in, fault_windows)
        for ph in phases:
            on, phase_end = ph.start, ph.end
            nxt = judged_end(t, e, eps, on, phase_end, steps_in, anticipation_s)
            fault_phases_.append((on, phase_end))
            per_phase.append(convergence_time(t, e, eps, on, nxt))
            lo, hi = chattering_interval(t, e, eps, on, nxt)
            if not math.isnan(lo):
                lo_f, hi_f = min(lo_f, lo), max(hi_f, hi)
        if per_phase:
            ct_faulty = NAN if any(math.isnan(p) for p in per_phase) else max(per_phase)
        else:
            ct_faulty = NAN
        ci_faulty = [lo_f, hi_f] if math.isfinite(lo_f) else [NAN, NAN]

        u = _column_major(np.asarray(log.u, dtype=float))
        yall = _column_major(np.asarray(log.y_true, dtype=float))
        has_u, has_y = u.shape[1] > 0, yall.shape[1] > 0
        v_in = max_violation(u, u_min, u_max) if has_u else 0.0
        v_out = max_violation(yall, y_min, y_max) if has_y else 0.0

        # each fault channel whose truth and estimate are both recorded
        fa_c = min(log.fa_true.shape[1], log.fa_hat.shape[1])
        fs_c = min(log.fs_true.shape[1], log.fs_hat.shape[1])
        if fa_c + fs_c:
            fe_rms = fault_estimation_rms(
                np.hstack([log.fa_true[:, :fa_c], log.fs_true[:, :fs_c]]),
                np.hstack([log.fa_hat[:, :fa_c], log.fs_hat[:, :fs_c]]))
        else:
            fe_rms = NAN

        all_onsets = sorted(float(o) for o in fault_onsets if o is not None)
        det = np.asarray(log.fault_detected, dtype=bool)
        if all_onsets:
            dd = detection_delay(t, det, max(all_onsets[0], t0))
        else:
            dd = NAN
        # a detector raised before any fault exists is a false alarm, not a fast detection
        first_fault = all_onsets[0] if all_onsets else math.inf
        early = np.flatnonzero(det & (t < first_fault - 1e-12))
        false_alarm = float(t[early[0]]) if early.size else NAN

        metrics = TrackingMetrics(
            convergence_time_s=ct,
            convergence_time_faulty_s=ct_faulty,
            convergence_time_faulty_per_phase_s=per_phase,
            chattering_interval=list(ci),
            chattering_interval_faulty=ci_faulty,
            error_range=list(error_range(e)),
            chattering_index=chattering_index(u, Ts) if has_u else NAN,
            iae=iae(e, Ts),
            ise=ise(e, Ts),
            max_violation=max(v_in, v_out),
            max_input_violation=v_in,
            max_output_violation=v_out,
            fault_estimation_rms=fe_rms,
            detection_delay_s=dd,
            false_alarm_time_s=false_alarm,
            band=eps,
            output_interval=list(oi),
            output_interval_faulty=list(union_interval(
                [output_interval(t, y, e, eps, on,
                                 judged_end(t, e, eps, on, end, steps_in, anticipation_s))
                 for on, end in fault_phases_])),
            fault_onsets=[{**row, "fault_onset_s": ph.fault_onset_s,
                           "setpoint_step_s": ph.setpoint_step_s}
                          for row, ph in zip(fault_onset_table(
                              t, e, eps, fault_phases_, TIGHT_BAND_FACTOR, steps_in,
                              anticipation_s), phases, strict=True)],
            setpoint_steps_s=steps_in,
            tight_band=eps * TIGHT_BAND_FACTOR,
            band_lost=band_lost(t, e, eps, Ts, log.failed, log.certified),
        )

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

    x = _column_major(np.asarray(log.x, dtype=float))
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
