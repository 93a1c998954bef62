"""Metrics that tell two good trackers apart (Table 4.4's rows as the dissertation means them).

Pure functions of arrays, on the conventions of signals.py (half-open windows [start, end),
NaN for "not converged / undefined"):

* `output_interval`: the range of the tracked *output* after convergence (Table 4.4's
  "chattering interval of position" 0 ~ 0.6 is the position range of a 0.6 rad swing);
* `peak_abs_error` and `fault_onset_table`: per fault onset, the peak |e| in the window
  after it and the recovery time back into the band eps and into a tighter band eps/4
  (two good trackers both read 0 in the band eps);
* `judged_end`: a controller that leaves the band only within the preview lead before a
  *known* set-point step (because it previews the step) has still converged: the phase is
  judged up to that last excursion.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hftpc_bench.evaluation.performance import convergence_time
from hftpc_bench.evaluation.signals import (
    convergence_index,
    pair_signal,
    time_tolerance,
    window_mask,
)

__all__ = ["MIN_PHASE_SAMPLES", "TIGHT_BAND_FACTOR", "TRACKING_DEFINITIONS", "FaultPhase",
           "fault_onset_table", "fault_phases", "judged_end", "output_interval",
           "peak_abs_error", "union_interval"]

NAN = float("nan")
#: a set-point step within this many samples after a fault onset belongs to the fault's phase
#: (the phase is not cut to a few samples; its row names the step)
MIN_PHASE_SAMPLES = 10
#: the tighter second band of the recovery times: eps * TIGHT_BAND_FACTOR
TIGHT_BAND_FACTOR = 0.25

TRACKING_DEFINITIONS: dict[str, str] = {
    "fault_phases": "A fault phase starts at a fault onset, or at a set-point step while a "
    "fault is still active (a permanent fault is judged in every phase after it, each row "
    "naming the fault's onset). A set-point step at the onset or within "
    f"{MIN_PHASE_SAMPLES} samples after it stays in the onset's phase: that row's peak |e| "
    "includes the set-point jump, and the row says so (`setpoint_step_s`).",
    "setpoint_steps": "Set-point steps are the instants the reference's specification jumps "
    "(step time, phase changes with a new value), not sample-to-sample differences. When |e| "
    "leaves the band only within the preview lead N Ts (the qp-mpc horizon: the preview both "
    "controllers get) before a set-point step and stays out until it, that excursion is "
    "anticipation of the known step: the phase is judged up to it (convergence, intervals).",
}


def judged_end(t: Any, e: Any, eps: float, start: float, end: float,
               setpoints: Sequence[float], lead: float) -> float:
    """End of the window in which a phase [start, end) is judged.

    When the phase ends at a known set-point step and |e| leaves the band only within the
    last `lead` seconds before it (and stays out until the step), that last excursion is
    anticipation: the phase is judged up to its first sample. Otherwise (an excursion that
    starts earlier, a phase ending at a fault onset or at the end of the run) it is judged
    whole.
    """
    lead = float(lead)
    if not lead >= 0:
        raise ValueError(f"lead must be non-negative; got {lead}")
    if not any(abs(float(s) - end) <= 1e-9 * max(1.0, abs(end)) for s in setpoints):
        return end
    t, e = pair_signal(t, e)
    mask, _ = window_mask(t, start, end)
    tw, ew = t[mask], e[mask]
    inside = np.abs(ew) <= float(eps)  # NaN counts as outside
    if not tw.size or inside[-1] or not inside.any():
        return end
    first_out = int(np.flatnonzero(inside)[-1]) + 1  # the trailing excursion starts here
    t_out = float(tw[first_out])
    return t_out if t_out >= end - lead - time_tolerance(t) else end


def output_interval(t: Any, y: Any, e: Any, eps: float, start: float | None = None,
                    end: float | None = None) -> tuple[float, float]:
    """(min y, max y) after the convergence instant of e within [start, end); (NaN, NaN)
    if e does not converge there."""
    t, e = pair_signal(t, e)
    _, y = pair_signal(t, y)
    mask, _ = window_mask(t, start, end)
    i = convergence_index(e[mask], float(eps))
    if i is None:
        return NAN, NAN
    tail = y[mask][i:]
    return float(np.min(tail)), float(np.max(tail))


def peak_abs_error(t: Any, e: Any, start: float | None = None,
                   end: float | None = None) -> float:
    """max |e| over [start, end) (NaN samples ignored; NaN for an empty window)."""
    t, e = pair_signal(t, e)
    mask, _ = window_mask(t, start, end)
    a = np.abs(e[mask])
    a = a[~np.isnan(a)]
    return float(a.max()) if a.size else NAN


def fault_onset_table(t: Any, e: Any, eps: float, phases: Sequence[tuple[float, float]],
                      tight_factor: float = TIGHT_BAND_FACTOR, setpoints: Sequence[float] = (),
                      lead: float = 0.0) -> list[dict[str, float]]:
    """Per fault phase (onset, end): onset, peak |e|, recovery time into eps and into
    eps * tight_factor (`convergence_time` from the onset), each band judged up to its own
    anticipation of a set-point step that ends the phase (`judged_end`)."""
    eps = float(eps)
    tight = eps * float(tight_factor)
    out = []
    for on, end in phases:
        end_eps = judged_end(t, e, eps, on, end, setpoints, lead)
        end_tight = judged_end(t, e, tight, on, end, setpoints, lead)
        out.append({"onset_s": float(on), "peak_abs_error": peak_abs_error(t, e, on, end_eps),
                    "recovery_s": convergence_time(t, e, eps, on, end_eps),
                    "recovery_tight_s": convergence_time(t, e, tight, on, end_tight),
                    "tight_band": tight})
    return out


@dataclass(frozen=True)
class FaultPhase:
    """One judged fault phase [start, end): begun by the fault at `fault_onset_s` (start ==
    onset) or by a set-point step while that fault is active; `setpoint_step_s` is a
    set-point step inside the phase's first samples (or at its start), else None."""

    start: float
    end: float
    fault_onset_s: float
    setpoint_step_s: float | None


def fault_phases(t0: float, t_end: float, Ts: float, onsets: Sequence[float],
                 steps: Sequence[float],
                 windows: Sequence[Sequence[float | None]] | None = None) -> list[FaultPhase]:
    """The fault phases of a run (TRACKING_DEFINITIONS["fault_phases"]).

    onsets: fault onsets strictly inside (t0, t_end); steps: set-point steps; windows:
    (onset, end or None for a permanent fault) of every fault event, None if unknown (then
    a fault is judged only in the phase its onset starts)."""
    tol = 1e-6 * Ts
    onsets = sorted(float(o) for o in onsets)
    steps = sorted(float(s) for s in steps if t0 < float(s) < t_end)
    bounds = sorted(set(onsets) | set(steps))

    def active_since(t: float) -> float | None:
        """The latest onset of a fault active at t (None if none is)."""
        best = None
        for w in windows or ():
            on, end = float(w[0]), (None if w[1] is None else float(w[1]))
            if on <= t + tol and (end is None or t < end - tol) and t0 < on + tol:
                best = on if best is None else max(best, on)
        return best

    def next_bound(after: float) -> float:
        return next((b for b in bounds if b > after + tol), t_end)

    out: list[FaultPhase] = []
    taken: set[float] = set()
    starts = sorted(set(onsets) | {s for s in steps if active_since(s) is not None})
    for st in starts:
        if st in taken:
            continue
        is_onset = any(abs(st - o) <= tol for o in onsets)
        near = [s for s in steps if st - tol <= s < st + MIN_PHASE_SAMPLES * Ts - tol]
        if is_onset:
            taken.update(near)
            last = max(near, default=st)
            end = next_bound(last)
            out.append(FaultPhase(st, end, st, near[0] if near else None))
        else:
            on = active_since(st)
            out.append(FaultPhase(st, next_bound(st), st if on is None else on, st))
    return out


def union_interval(pairs: Sequence[tuple[float, float]]) -> tuple[float, float]:
    """The smallest interval holding every finite (lo, hi) pair; (NaN, NaN) if none."""
    lo = [p[0] for p in pairs if math.isfinite(p[0])]
    hi = [p[1] for p in pairs if math.isfinite(p[1])]
    return (min(lo), max(hi)) if lo and hi else (NAN, NAN)
