"""Metrics: pure functions of arrays, the same for every controller (docs/formulations.md §8).

This module holds the plain-English definitions every report prints and is the one import
point of the metrics, which live in:

* signals.py: shared array helpers and the half-open time windows;
* statuses.py: the per-step status words and their groups;
* performance.py: error, constraint, stability and fault metrics;
* tracking.py: the metrics that tell two good trackers apart;
* timing.py: timing over declared step sets, and the hftpc / qp-mpc step-time ratio;
* step_log.py: the typed per-step record the metrics read;
* metric_catalog.py: one record per metric (key, label, definition, format, gate, sweep
  aggregate, its function), the one list summary.json, the tables, sweeps and regress read;
* metric_inputs.py: the run as the metric functions read it (band, phases computed once);
* summary.py: one controller's typed summary from its step log;
* json_values.py: strict-JSON values for summary.json.

Conventions shared by all functions:

* time windows are half-open, ``[start, end)``; a sample whose time is within a tiny
  tolerance (1e-6 of the sample spacing) of ``start`` counts as inside, so that fault onsets
  such as 1.6 s on a 20 ms grid are not lost to floating-point noise;
* "not converged" and "undefined" are NaN in the arrays API; `json_safe` turns them into
  ``None`` for summary.json.
"""

from __future__ import annotations

from hftpc_bench.evaluation.json_values import json_safe
from hftpc_bench.evaluation.performance import (
    GROWTH_FACTOR,
    GROWTH_TAIL,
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
from hftpc_bench.evaluation.statuses import STATUS_GROUPS, status_group
from hftpc_bench.evaluation.step_log import StepLog
from hftpc_bench.evaluation.summary import (
    ControllerSummary,
    Stability,
    TrackingMetrics,
    setpoint_steps,
    summarize_controller,
)
from hftpc_bench.evaluation.timing import (
    StepCounts,
    StepSetTiming,
    TimingStats,
    cpu_explained_misses,
    deadline_misses,
    shifted_geometric_mean,
    solver_steps,
    step_set_summary,
    step_set_timing,
    step_time_ratio,
    timing_stats,
    timing_summary,
)

__all__ = [
    "GROWTH_FACTOR",
    "GROWTH_TAIL",
    "METRIC_DEFINITIONS",
    "STATUS_GROUPS",
    "ControllerSummary",
    "Stability",
    "StepCounts",
    "StepLog",
    "StepSetTiming",
    "TimingStats",
    "TrackingMetrics",
    "band",
    "chattering_index",
    "chattering_interval",
    "closed_loop_growth",
    "convergence_time",
    "cpu_explained_misses",
    "deadline_misses",
    "detection_delay",
    "error_range",
    "fault_estimation_rms",
    "iae",
    "ise",
    "json_safe",
    "max_violation",
    "reference_amplitude",
    "setpoint_steps",
    "shifted_geometric_mean",
    "solver_steps",
    "status_group",
    "step_set_summary",
    "step_set_timing",
    "step_time_ratio",
    "summarize_controller",
    "timing_stats",
    "timing_summary",
]

#: Plain-English definitions of what the metrics are computed on and over (the error, the
#: timing's step sets, the counts); the metrics' own definitions are in their records
#: (metric_catalog.py). Every report prints them so a number is never read without them.
METRIC_DEFINITIONS: dict[str, str] = {
    "error": "e(t) = y_true(t) - r(t) of the tracked output (true plant output, not the "
    "possibly faulty measurement).",
    "timing": "solve_ms: the solver's own time per step; step_ms: the whole controller step "
    "(model update, problem build, solve, gain recovery). Both, and every time ratio and "
    "'faster' sentence, are over the solver steps (see step_sets); step_ms_all_steps is "
    "over every timed step. Row 0 of each controller (the warm-up row: qp-mpc's first QP "
    "with the backend's set-up; hftpc compiles its problems at design time, so its row 0 is "
    "an ordinary first step, which may be at target or failed) is not timed. Medians and "
    "percentiles by linear interpolation, each printed with its n.",
    "step_sets": "timed steps: every step but the warm-up row; solver steps: the timed "
    "steps on which the controller called its solver (a finite solve_ms), whatever the "
    "outcome; solved: solver steps whose solution was used; at_target: timed steps on "
    "which hftpc skipped the solve because the scaled state was already at its target "
    "(||x - x_target|| below 1e-9, the previous gain is kept); failed: timed steps with "
    "no fresh usable solution (failed_steps, also the uncertifiable-mode steps that call no "
    "solver).",
    "deadline_misses": "Number of steps whose controller step time exceeded the sample time Ts.",
    "step_cpu_ms": "The controller step's own thread CPU time (time.thread_time around the "
    "same call as step_ms), over the same solver steps: other processes on the machine "
    "stretch step_ms, not this; the hftpc / qp-mpc ratio is printed by CPU time with the "
    "wall-time ratio beside it. A deadline miss whose CPU time is within Ts is the "
    "machine's (the step waited for a core), not the step's work.",
    "overhead_ratio": "median(step_ms) / median(solve_ms), both over the solver steps: how "
    "much of a step is spent outside the solver (>= 1: each step contains its solve).",
    "failed_steps": "Steps where the controller could not use a fresh solution.",
    "stability": "growth_rate: per-step growth of ||x(k+1) - x(k)|| of the true state, "
    "fitted (least squares on its log) over the last half of the run; for a closed loop "
    "with a fixed target it is the growth rate of ||x - x_target|| (rho of the closed loop). "
    "verdict: growing if the fitted trend at least doubles over that window, converging if "
    "it at least halves (or the state stopped moving), else bounded; a growing loop makes "
    "the run status 'growing'. spectral_radius: rho(A_true + B_true F) of the true closed "
    "loop, only for a single-mode linear plant with a fixed parameter, no delay, measured "
    "state and the same gain F (to 1e-6 relative: solver accuracy) on every step of that "
    "window; — otherwise.",
    "status_groups": "Per-step status words counted by group, like cvxpy's statuses: "
    "solution (optimal, or a certified fallback / table solution), inaccurate (the solver "
    "said optimal_inaccurate and the numpy certificate passed: inaccurate_certified), "
    "skipped (at_target: no solve needed), infeasible, failed (no usable fresh solution, "
    "or diverged).",
    "uncertified_steps": "Steps whose LMI solution failed its certificate check (certified "
    "== 0); not applicable to the QP controller.",
}
