"""Metrics: pure functions of arrays, the same for every controller (docs/formulations.md §8).

Every function here is a plain computation on numpy arrays so that it can be tested against
exact numbers; nothing does I/O. `summarize_controller` is the one place that reads a
per-step DataFrame (it only indexes columns, so pandas is not imported here).

Conventions shared by all functions:

* time windows are half-open, ``[start, end)``; a sample whose time is within a tiny
  tolerance (1e-6 of the sample spacing) of ``start`` counts as inside, so that fault onsets
  such as 1.6 s on a 20 ms grid are not lost to floating-point noise;
* "not converged" and "undefined" are NaN in the arrays API; `json_safe` turns them into
  ``None`` for summary.json.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - typing only
    import pandas as pd

__all__ = [
    "METRIC_DEFINITIONS",
    "STATUS_GROUPS",
    "status_group",
    "band",
    "reference_amplitude",
    "convergence_time",
    "chattering_interval",
    "error_range",
    "chattering_index",
    "iae",
    "ise",
    "max_violation",
    "timing_stats",
    "solver_steps",
    "step_set_timing",
    "deadline_misses",
    "closed_loop_growth",
    "detection_delay",
    "fault_estimation_rms",
    "shifted_geometric_mean",
    "summarize_controller",
    "json_safe",
]

NAN = float("nan")

#: Plain-English definitions; every report prints them so a number is never read without them.
METRIC_DEFINITIONS: dict[str, str] = {
    "error": "e(t) = y_true(t) - r(t) of the tracked output (true plant output, not the "
    "possibly faulty measurement).",
    "band": "eps = max(eps_abs, eps_rel * A), where A = max(peak-to-peak of the reference "
    "over the run, |e(0)|).",
    "convergence_time_s": "Initial phase (start of the run up to the first fault onset or "
    "set-point step after the start, or the end): the first time t_c after which |e| <= eps "
    "at every sample until "
    "the end of the phase, minus the phase start. 0 if |e| <= eps throughout; not converged "
    "(—) if |e| > eps at the last sample of the phase. A fault present from start-up belongs "
    "to this phase.",
    "convergence_time_faulty_s": "For each fault onset after the start: the convergence time "
    "measured from the onset within [onset, next onset or set-point step, or end); the figure "
    "reported is the "
    "largest over the fault phases (not converged if any phase did not converge).",
    "chattering_interval": "[min e, max e] over the initial phase after its convergence instant.",
    "chattering_interval_faulty": "[min e, max e] over the union of the fault phases, each "
    "taken after its own convergence instant (phases that never converge contribute nothing).",
    "error_range": "Error dynamics: [min e, max e] over the whole run.",
    "chattering_index": "Total variation of the input, sum_k sum_j |u_j(k+1) - u_j(k)|, "
    "divided by the duration (N-1)*Ts; units of u per second.",
    "iae": "Integral of absolute error, rectangle rule: sum_k |e(k)| * Ts.",
    "ise": "Integral of squared error, rectangle rule: sum_k e(k)^2 * Ts.",
    "max_violation": "Largest constraint violation over samples and channels, "
    "max(v - v_max, v_min - v, 0); infinite bounds are ignored. Inputs u against u bounds, "
    "true outputs against y bounds; the overall figure is the larger of the two.",
    "fault_estimation_rms": "Root mean square of (fault estimate - fault truth) over all "
    "actuator and sensor fault channels and all samples where both are finite.",
    "detection_delay_s": "First time at or after the first fault onset at which the fault "
    "detector is raised, minus that onset; — if never raised. A detector still raised at "
    "the onset by an earlier false alarm has not detected anything: then only a new rise "
    "at or after the onset counts (— if there is none).",
    "false_alarm_time_s": "Time at which the fault detector was raised before any fault "
    "existed (a false alarm; the detector then stays raised); — if it was not.",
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


#: Every per-step status word, grouped like cvxpy's statuses (docs/methods.md, "Status
#: words"): "solution" (a fresh solution the solver called optimal, or a certified one from
#: the fallback solver or the offline table), "inaccurate" (the solver said
#: optimal_inaccurate and the numpy certificate passed), "skipped" (no solve needed: at the
#: target, the previous certified gain is kept), "infeasible" (no input satisfies the
#: constraints, or the state is outside the certified region), "failed" (no usable fresh
#: solution, or the loop diverged).
STATUS_GROUPS: dict[str, str] = {
    "optimal": "solution", "solved": "solution", "interpolated": "solution",
    "analytic": "solution", "fallback": "solution",
    "inaccurate_certified": "inaccurate",
    "at_target": "skipped",
    "infeasible": "infeasible", "target_infeasible": "infeasible",
    "outside_table": "infeasible",
    "failed": "failed", "failed_no_gain": "failed", "failed_kept_previous": "failed",
    "uncertified_kept_previous": "failed", "diverged": "failed",
}


def status_group(word: str) -> str:
    """The group of a status word; an unknown word is "failed" (never read as a success)."""
    return STATUS_GROUPS.get(str(word), "failed")


# --------------------------------------------------------------------------- helpers


def _as_1d(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional; got shape {a.shape}")
    return a


def _as_2d(x: Any, name: str) -> np.ndarray:
    """Samples along axis 0, channels along axis 1 (a 1-D signal is one channel)."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ValueError(f"{name} must be 1-D or 2-D (samples x channels); got shape {a.shape}")
    return a


def _truthy(v: Any) -> bool:
    """bool(v), with None / NaN / pandas.NA read as False (a missing flag is not raised)."""
    try:
        if v is None or v != v:
            return False
        return bool(v)
    except (TypeError, ValueError):
        return False


def _bool_array(values: Any) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype == bool:
        return arr.reshape(-1)
    return np.array([_truthy(v) for v in arr.astype(object).reshape(-1)], dtype=bool)


def _check_ts(Ts: float) -> float:
    Ts = float(Ts)
    if not (math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts must be a positive finite number; got {Ts}")
    return Ts


def _time_tolerance(t: np.ndarray) -> float:
    """A tolerance well below one sample, so window edges are not lost to rounding."""
    if t.size >= 2:
        dt = np.diff(t)
        dt = dt[np.isfinite(dt) & (dt > 0)]
        if dt.size:
            return 1e-6 * float(np.median(dt))
    return 1e-12


def _window_mask(t: np.ndarray, start: float | None, end: float | None) -> tuple[np.ndarray, float]:
    """Boolean mask of the samples in [start, end) and the effective start time."""
    tol = _time_tolerance(t)
    mask = np.isfinite(t)
    if start is None:
        start = float(t[mask][0]) if mask.any() else NAN
    else:
        mask &= t >= float(start) - tol
    if end is not None:
        mask &= t < float(end) - tol
    return mask, float(start)


def _pair_signal(t: Any, e: Any) -> tuple[np.ndarray, np.ndarray]:
    t = _as_1d(t, "t")
    e = _as_1d(e, "e")
    if t.shape != e.shape:
        raise ValueError(f"t and e must have the same length; got {t.size} and {e.size}")
    return t, e


def _convergence_index(e_win: np.ndarray, eps: float) -> int | None:
    """Index (into the window) from which |e| <= eps for good; None if never."""
    outside = ~(np.abs(e_win) <= eps)  # NaN counts as outside the band
    if e_win.size == 0 or outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    return 0 if idx.size == 0 else int(idx[-1]) + 1


# --------------------------------------------------------------------------- error metrics


def reference_amplitude(r: Any, e: Any) -> float:
    """A = max(|ptp(r)|, |e(0)|): the size of the move the loop has to make.

    A constant reference has no peak-to-peak, so the initial error stands in for it.
    """
    r = _as_1d(r, "r")
    e = _as_1d(e, "e")
    rf = r[np.isfinite(r)]
    ptp = float(np.ptp(rf)) if rf.size else 0.0
    e0 = abs(float(e[0])) if e.size and math.isfinite(float(e[0])) else 0.0
    return max(abs(ptp), e0)


def band(amplitude: float, band_abs: float, band_rel: float) -> float:
    """Convergence band eps = max(band_abs, band_rel * amplitude).

    `amplitude` is A = max(|ptp(r)|, |e(0)|) over the run (see `reference_amplitude`), so the
    band scales with the size of the move but never shrinks below an absolute floor.
    """
    band_abs = float(band_abs)
    band_rel = float(band_rel)
    amplitude = float(amplitude)
    if band_abs < 0 or band_rel < 0 or not (math.isfinite(band_abs) and math.isfinite(band_rel)):
        raise ValueError(
            f"band_abs and band_rel must be finite and non-negative; got {band_abs}, {band_rel}"
        )
    if not math.isfinite(amplitude):
        raise ValueError(f"amplitude must be finite; got {amplitude}")
    return max(band_abs, band_rel * abs(amplitude))


def convergence_time(
    t: Any, e: Any, eps: float, start: float | None = None, end: float | None = None
) -> float:
    """Settling time into the band |e| <= eps within the window [start, end).

    Returns t_c - start, where t_c >= start is the first sample time after which
    |e| <= eps at every sample up to the end of the window. 0 if |e| <= eps throughout the
    window; NaN if |e| > eps at the window's last sample (never converged) or the window is
    empty. NaN errors count as outside the band. Defaults: the whole signal.
    """
    t, e = _pair_signal(t, e)
    eps = float(eps)
    if not eps >= 0:
        raise ValueError(f"eps must be non-negative; got {eps}")
    mask, start_eff = _window_mask(t, start, end)
    tw, ew = t[mask], e[mask]
    i = _convergence_index(ew, eps)
    if i is None:
        return NAN
    return max(0.0, float(tw[i]) - start_eff)


def chattering_interval(
    t: Any, e: Any, eps: float, start: float | None = None, end: float | None = None
) -> tuple[float, float]:
    """(min e, max e) after the convergence instant within [start, end).

    This is how far the error still wanders once it has settled; (NaN, NaN) if the error
    never converges in the window.
    """
    t, e = _pair_signal(t, e)
    eps = float(eps)
    if not eps >= 0:
        raise ValueError(f"eps must be non-negative; got {eps}")
    mask, _ = _window_mask(t, start, end)
    ew = e[mask]
    i = _convergence_index(ew, eps)
    if i is None:
        return NAN, NAN
    tail = ew[i:]
    return float(np.min(tail)), float(np.max(tail))


def error_range(e: Any) -> tuple[float, float]:
    """(min e, max e) over the whole run ("error dynamics"); NaNs ignored, empty -> NaN."""
    e = _as_1d(e, "e")
    ef = e[~np.isnan(e)]
    if ef.size == 0:
        return NAN, NAN
    return float(np.min(ef)), float(np.max(ef))


def chattering_index(u: Any, Ts: float) -> float:
    """Input total variation per second: sum_k sum_j |u_j(k+1) - u_j(k)| / ((N-1) Ts).

    A bang-bang or chattering input scores high even when its tracking error is small.
    NaN for fewer than two samples.
    """
    Ts = _check_ts(Ts)
    u = _as_2d(u, "u")
    n = u.shape[0]
    if n < 2:
        return NAN
    tv = float(np.sum(np.abs(np.diff(u, axis=0))))
    return tv / ((n - 1) * Ts)


def iae(e: Any, Ts: float) -> float:
    """Integral of absolute error, rectangle rule: sum |e(k)| * Ts (NaN propagates)."""
    Ts = _check_ts(Ts)
    e = _as_1d(e, "e")
    return float(np.sum(np.abs(e)) * Ts)


def ise(e: Any, Ts: float) -> float:
    """Integral of squared error, rectangle rule: sum e(k)^2 * Ts (NaN propagates)."""
    Ts = _check_ts(Ts)
    e = _as_1d(e, "e")
    return float(np.sum(e * e) * Ts)


def max_violation(v: Any, lo: Any, hi: Any) -> float:
    """max over samples and channels of max(v - hi, lo - v, 0); infinite bounds are ignored.

    `v` is (N,) or (N, c); `lo`/`hi` are scalars or length-c arrays (None means unbounded).
    NaN samples are ignored; 0 when nothing is bounded or there are no samples.
    """
    v = _as_2d(v, "v")
    c = v.shape[1]

    def _bound(b: Any, fill: float, name: str) -> np.ndarray:
        if b is None:
            return np.full(c, fill)
        arr = np.asarray(b, dtype=float).reshape(-1)
        if arr.size == 1:
            return np.full(c, float(arr[0]))
        if arr.size != c:
            raise ValueError(f"{name} has {arr.size} entries but the signal has {c} channels")
        return arr

    lo_a = _bound(lo, -np.inf, "lo")
    hi_a = _bound(hi, np.inf, "hi")
    if v.shape[0] == 0:
        return 0.0
    with np.errstate(invalid="ignore"):
        over = np.where(np.isfinite(hi_a), v - hi_a, 0.0)
        under = np.where(np.isfinite(lo_a), lo_a - v, 0.0)
    viol = np.maximum(np.maximum(over, under), 0.0)
    viol = viol[~np.isnan(viol)]
    return float(np.max(viol)) if viol.size else 0.0


# --------------------------------------------------------------------------- timing


def timing_stats(ms: Any) -> dict[str, float | int]:
    """Median, p95, p99, max, mean and count of per-step times (NaNs dropped).

    Percentiles use numpy's linear interpolation; an empty input gives NaNs and n = 0.
    """
    a = _as_1d(ms, "ms") if np.size(ms) else np.zeros(0)
    a = a[~np.isnan(a)]
    if a.size == 0:
        return {"median": NAN, "p95": NAN, "p99": NAN, "max": NAN, "mean": NAN, "n": 0}
    return {
        "median": float(np.percentile(a, 50, method="linear")),
        "p95": float(np.percentile(a, 95, method="linear")),
        "p99": float(np.percentile(a, 99, method="linear")),
        "max": float(np.max(a)),
        "mean": float(np.mean(a)),
        "n": int(a.size),
    }


def deadline_misses(step_ms: Any, Ts: float) -> int:
    """Number of steps whose controller time exceeded the sample time (step_ms > Ts*1000)."""
    Ts = _check_ts(Ts)
    a = _as_1d(step_ms, "step_ms") if np.size(step_ms) else np.zeros(0)
    with np.errstate(invalid="ignore"):
        return int(np.count_nonzero(a > Ts * 1000.0))


def solver_steps(solve_ms: Any, warmup: Any) -> np.ndarray:
    """Mask of the timed steps that called a solver: a finite solve_ms, warm-up row excluded.

    This is the step set of every headline time and ratio: hftpc skips the solve near its
    target (`at_target`) and on steps it cannot certify, where a step costs microseconds,
    so a median over all steps would mix two kinds of step (see METRIC_DEFINITIONS)."""
    solve = _as_1d(solve_ms, "solve_ms") if np.size(solve_ms) else np.zeros(0)
    warm = np.asarray(warmup, dtype=bool).reshape(-1)
    return np.isfinite(solve) & ~warm


def step_set_timing(solve_ms: Any, step_ms: Any, *, statuses: Sequence[str], failed: Any,
                    warmup: Any, Ts: float) -> dict[str, Any]:
    """Timing over declared step sets (METRIC_DEFINITIONS "timing", "step_sets").

    Headline `solve_ms` / `step_ms` / `overhead_ratio`: the solver steps (`solver_steps`);
    `step_ms_all_steps`: every timed step; `counts`: how the timed steps split (solver
    called, solved, skipped at target, failed; warm-up rows are not timed);
    `deadline_misses`: over every timed step (a deadline concerns every step)."""
    solve = _as_1d(solve_ms, "solve_ms") if np.size(solve_ms) else np.zeros(0)
    step = _as_1d(step_ms, "step_ms") if np.size(step_ms) else np.zeros(0)
    warm = np.asarray(warmup, dtype=bool).reshape(-1)
    fail = np.asarray(failed, dtype=bool).reshape(-1)
    status = np.asarray(list(statuses), dtype=object).astype(str)
    timed = ~warm
    called = solver_steps(solve, warm)
    solve_stats = timing_stats(solve[called])
    step_stats = timing_stats(step[called])
    sm, stm = solve_stats["median"], step_stats["median"]
    overhead = stm / sm if (math.isfinite(sm) and math.isfinite(stm) and sm > 0) else NAN
    return {
        "step_set": "solver_steps",
        "solve_ms": solve_stats,
        "step_ms": step_stats,
        "step_ms_all_steps": timing_stats(step[timed]),
        "counts": {
            "timed": int(np.count_nonzero(timed)),
            "solver_called": int(np.count_nonzero(called)),
            "solved": int(np.count_nonzero(called & ~fail)),
            "at_target": int(np.count_nonzero(timed & (status == "at_target"))),
            "failed": int(np.count_nonzero(timed & fail)),
            "warmup": int(np.count_nonzero(warm)),
        },
        "deadline_misses": deadline_misses(step[timed], Ts),
        "overhead_ratio": overhead,
    }


# --------------------------------------------------------------------------- stability

#: the last part of a run that the growth rate is fitted over (fraction of its steps)
GROWTH_TAIL = 0.5
#: the fitted trend must change ||dx|| by this factor over the window to be called a trend
GROWTH_FACTOR = 2.0


def closed_loop_growth(x: Any, *, tail: float = GROWTH_TAIL, factor: float = GROWTH_FACTOR,
                       min_points: int = 20) -> dict[str, Any]:
    """Growth rate per step of the closed loop, fitted over the last `tail` of the run.

    Fitted on d(k) = ||x(k+1) - x(k)|| (least squares on log d against k): for a closed loop
    x+ = A_cl x + c with a constant target (a fixed point x* = A_cl x* + c),
    x(k+1) - x(k) = A_cl^k (x(1) - x(0)) grows like x(k) - x*, by rho(A_cl) per step, so the
    rate is that of ||x - x_target|| without the target having to be recorded. Verdict:
    `growing` when the fitted trend multiplies d by >= `factor` over the window, `converging`
    when it divides it by >= `factor` (or d has reached 0 to machine precision), else
    `bounded`. A growth that ends below the largest step of the earlier part of the run is
    a start-up transient, not an instability (`bounded`). Runs with fewer than `min_points`
    increments in the window are `undefined` (too short to tell). Non-finite samples (a
    diverged run) are left out.
    """
    X = _as_2d(x, "x")
    X = X[np.all(np.isfinite(X), axis=1)] if X.size else X
    out: dict[str, Any] = {"growth_rate": NAN, "verdict": "undefined", "window_steps": 0}
    d = np.linalg.norm(np.diff(X, axis=0), axis=1) if X.shape[0] > 1 else np.zeros(0)
    n = int(math.ceil(tail * d.size))
    if n < min_points:
        return out
    w = d[-n:]
    floor = 1e-12 * max(1.0, float(np.max(np.linalg.norm(X, axis=1))))
    out["window_steps"] = int(n)
    if np.max(w[-max(1, n // 10):]) <= floor:  # at rest: the state stopped moving
        out["verdict"] = "converging"
        return out
    k = np.arange(n, dtype=float)
    slope = float(np.polyfit(k, np.log(np.maximum(w, floor)), 1)[0])
    out["growth_rate"] = math.exp(slope)
    change = slope * (n - 1)
    earlier = float(np.max(d[:-n])) if d.size > n else 0.0
    grows = change >= math.log(factor) and float(w[-1]) > earlier
    out["verdict"] = ("growing" if grows else
                      "converging" if change <= -math.log(factor) else "bounded")
    return out


# --------------------------------------------------------------------------- faults


def detection_delay(t: Any, detected: Any, onset: float | None) -> float:
    """First time t >= onset with the detector raised, minus onset; NaN if never (or no onset).

    A detector already raised at the last sample before the onset (a latched false alarm)
    has not detected the fault: only a rise at or after the onset counts then."""
    t = _as_1d(t, "t")
    d = np.asarray(detected).reshape(-1)
    if d.size != t.size:
        raise ValueError(f"t and detected must have the same length; got {t.size} and {d.size}")
    if onset is None or not math.isfinite(float(onset)):
        return NAN
    onset = float(onset)
    d = _bool_array(d)
    mask, _ = _window_mask(t, onset, None)
    before = np.flatnonzero(~mask & (t < onset))
    if before.size and d[before[-1]]:
        rise = np.zeros_like(d)
        rise[1:] = d[1:] & ~d[:-1]
        d = rise
    idx = np.flatnonzero(mask & d)
    if idx.size == 0:
        return NAN
    return max(0.0, float(t[idx[0]]) - onset)


def fault_estimation_rms(true: Any, est: Any, mask: Any = None) -> float:
    """RMS of (est - true) over samples (and channels) where both are finite.

    `mask` (same number of samples) restricts the samples, e.g. to fault phases.
    NaN when nothing is left (e.g. a controller without a fault estimator).
    """
    a = _as_2d(true, "true")
    b = _as_2d(est, "est")
    if a.shape != b.shape:
        raise ValueError(f"true and est must have the same shape; got {a.shape} and {b.shape}")
    keep = np.isfinite(a) & np.isfinite(b)
    if mask is not None:
        m = np.asarray(mask, dtype=bool).reshape(-1)
        if m.size != a.shape[0]:
            raise ValueError(f"mask has {m.size} entries but there are {a.shape[0]} samples")
        keep &= m[:, None]
    if not keep.any():
        return NAN
    d = (b - a)[keep]
    return float(np.sqrt(np.mean(d * d)))


def shifted_geometric_mean(x: Any, shift: float = 10.0) -> float:
    """exp(mean(log(x + shift))) - shift, as in qpbenchmark: robust to a few huge times.

    Requires x + shift > 0; NaNs are dropped; empty -> NaN.
    """
    a = _as_1d(x, "x") if np.size(x) else np.zeros(0)
    a = a[~np.isnan(a)]
    if a.size == 0:
        return NAN
    s = a + float(shift)
    if np.any(s <= 0):
        raise ValueError("shifted_geometric_mean needs x + shift > 0 for every value")
    return float(np.exp(np.mean(np.log(s))) - float(shift))


# --------------------------------------------------------------------------- summary


def _indexed_columns(columns: Iterable[str], prefix: str) -> list[str]:
    """Columns named prefix + integer, in integer order (x_10 after x_9)."""
    out = []
    for c in columns:
        if c.startswith(prefix):
            tail = c[len(prefix) :]
            if tail.isdigit():
                out.append((int(tail), c))
    return [c for _, c in sorted(out)]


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


def summarize_controller(
    df: pd.DataFrame,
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
) -> dict[str, Any]:
    """All metrics of ONE controller's run from its per-step DataFrame (docs/methods.md).

    The tracked error is e = ytrue_{tracked_output} - r_{reference_index} (default r_0, the
    reference of the first tracked output); `tracked_output` indexes the columns of y.
    Bounds `u_min`/`u_max`/`y_min`/`y_max` are per-channel arrays (None or +-inf: unbounded).
    Phases: the initial phase runs
    from the first sample to the first fault onset strictly after it (a start-up fault, onset
    <= first sample, is part of the initial phase); each later onset opens a fault phase that
    ends at the next onset or at the end of the run. Warm-up rows (each controller's first step)
    are excluded from the timing statistics only. The result is JSON-safe (NaN -> None).

    `setpoint_times`: the set-point steps of the reference's specification
    (references.setpoint_steps); None falls back to jumps of r by more than the band in one
    sample. A phase ending at one of them whose error leaves the band only within
    `anticipation_s` (the preview lead) before it is judged up to that excursion
    (tracking_metrics.judged_end).
    """
    from hftpc_bench.evaluation.tracking import (
        TIGHT_BAND_FACTOR,
        fault_onset_table,
        judged_end,
        output_interval,
        union_interval,
    )

    Ts = _check_ts(Ts)
    if "k" in df.columns:
        df = df.sort_values("k", kind="stable")
    cols = list(df.columns)
    n_rows = int(len(df))
    t = np.asarray(df["t"], dtype=float) if "t" in cols else np.arange(n_rows) * Ts

    y_name = f"ytrue_{tracked_output}" if f"ytrue_{tracked_output}" in cols else None
    if y_name is None and f"y_{tracked_output}" in cols:
        y_name = f"y_{tracked_output}"
    r_name = f"r_{reference_index}"
    if y_name is None or r_name not in cols:
        raise ValueError(
            f"the steps table needs columns ytrue_{tracked_output} (or y_{tracked_output}) "
            f"and {r_name} to compute the tracking error"
        )
    y = np.asarray(df[y_name], dtype=float)
    r = np.asarray(df[r_name], dtype=float)
    e = y - r

    metrics: dict[str, Any]
    if n_rows == 0:
        eps = NAN
        metrics = {
            "convergence_time_s": NAN,
            "convergence_time_faulty_s": NAN,
            "convergence_time_faulty_per_phase_s": [],
            "chattering_interval": [NAN, NAN],
            "chattering_interval_faulty": [NAN, NAN],
            "error_range": [NAN, NAN],
            "chattering_index": NAN,
            "iae": NAN,
            "ise": NAN,
            "max_violation": NAN,
            "max_input_violation": NAN,
            "max_output_violation": NAN,
            "fault_estimation_rms": NAN,
            "detection_delay_s": NAN,
            "false_alarm_time_s": NAN,
            "band": NAN,
            "output_interval": [NAN, NAN],
            "output_interval_faulty": [NAN, NAN],
            "fault_onsets": [],
            "setpoint_steps_s": [],
            "tight_band": NAN,
        }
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
        fault_phases: list[tuple[float, float]] = []
        lo_f, hi_f = math.inf, -math.inf
        for on in onsets_in:
            phase_end = _next_boundary(on, boundaries, t_end)
            nxt = judged_end(t, e, eps, on, phase_end, steps_in, anticipation_s)
            fault_phases.append((on, phase_end))
            per_phase.append(convergence_time(t, e, eps, on, nxt))
            lo, hi = chattering_interval(t, e, eps, on, nxt)
            if not math.isnan(lo):
                lo_f, hi_f = min(lo_f, lo), max(hi_f, hi)
        if per_phase:
            ct_faulty = NAN if any(math.isnan(p) for p in per_phase) else max(per_phase)
        else:
            ct_faulty = NAN
        ci_faulty = [lo_f, hi_f] if math.isfinite(lo_f) else [NAN, NAN]

        u_cols = _indexed_columns(cols, "u_")
        u = np.asarray(df[u_cols], dtype=float) if u_cols else np.zeros((n_rows, 0))
        ytrue_cols = _indexed_columns(cols, "ytrue_") or _indexed_columns(cols, "y_")
        yall = np.asarray(df[ytrue_cols], dtype=float) if ytrue_cols else np.zeros((n_rows, 0))
        v_in = max_violation(u, u_min, u_max) if u_cols else 0.0
        v_out = max_violation(yall, y_min, y_max) if ytrue_cols else 0.0

        true_cols: list[str] = []
        hat_cols: list[str] = []
        for kind in ("fa", "fs"):
            tc = _indexed_columns(cols, f"{kind}_true_")
            hc = _indexed_columns(cols, f"{kind}_hat_")
            for c in tc:
                h = c.replace("_true_", "_hat_")
                if h in hc:
                    true_cols.append(c)
                    hat_cols.append(h)
        if true_cols:
            fe_rms = fault_estimation_rms(
                np.asarray(df[true_cols], dtype=float), np.asarray(df[hat_cols], dtype=float)
            )
        else:
            fe_rms = NAN

        all_onsets = sorted(float(o) for o in fault_onsets if o is not None)
        det = _bool_array(df["fault_detected"]) if "fault_detected" in cols else None
        if all_onsets and det is not None:
            dd = detection_delay(t, det, max(all_onsets[0], t0))
        else:
            dd = NAN
        # a detector raised before any fault exists is a false alarm, not a fast detection
        first_fault = all_onsets[0] if all_onsets else math.inf
        early = (np.flatnonzero(det & (t < first_fault - 1e-12)) if det is not None
                 else np.zeros(0, dtype=int))
        false_alarm = float(t[early[0]]) if early.size else NAN

        metrics = {
            "convergence_time_s": ct,
            "convergence_time_faulty_s": ct_faulty,
            "convergence_time_faulty_per_phase_s": per_phase,
            "chattering_interval": list(ci),
            "chattering_interval_faulty": ci_faulty,
            "error_range": list(error_range(e)),
            "chattering_index": chattering_index(u, Ts) if u_cols else NAN,
            "iae": iae(e, Ts),
            "ise": ise(e, Ts),
            "max_violation": max(v_in, v_out),
            "max_input_violation": v_in,
            "max_output_violation": v_out,
            "fault_estimation_rms": fe_rms,
            "detection_delay_s": dd,
            "false_alarm_time_s": false_alarm,
            "band": eps,
            "output_interval": list(oi),
            "output_interval_faulty": list(union_interval(
                [output_interval(t, y, e, eps, on,
                                 judged_end(t, e, eps, on, end, steps_in, anticipation_s))
                 for on, end in fault_phases])),
            "fault_onsets": fault_onset_table(t, e, eps, fault_phases, TIGHT_BAND_FACTOR,
                                              steps_in, anticipation_s),
            "setpoint_steps_s": steps_in,
            "tight_band": eps * TIGHT_BAND_FACTOR,
        }

    failed = _bool_array(df["failed"]) if "failed" in cols else np.zeros(n_rows, dtype=bool)
    timing = step_set_timing(
        np.asarray(df["solve_ms"], dtype=float) if "solve_ms" in cols else np.full(n_rows, NAN),
        np.asarray(df["step_ms"], dtype=float) if "step_ms" in cols else np.full(n_rows, NAN),
        statuses=[str(s) for s in df["status"]] if "status" in cols else [""] * n_rows,
        failed=failed,
        warmup=_bool_array(df["warmup"]) if "warmup" in cols else np.zeros(n_rows, dtype=bool),
        Ts=Ts,
    )

    if "certified" in cols:
        cert = np.asarray(df["certified"], dtype=float)
        uncertified = int(np.count_nonzero(cert == 0.0))
    else:
        uncertified = 0
    statuses = [str(s) for s in df["status"]] if "status" in cols else []
    counts: dict[str, int] = {}
    for s in statuses:
        counts[s] = counts.get(s, 0) + 1
    status_counts = {k: counts[k] for k in sorted(counts)}
    groups: dict[str, int] = {}
    for word, c in status_counts.items():
        groups[status_group(word)] = groups.get(status_group(word), 0) + c

    state_cols = _indexed_columns(cols, "x_") + _indexed_columns(cols, "ytrue_")
    nonfinite = bool(
        state_cols and not np.all(np.isfinite(np.asarray(df[state_cols], dtype=float)))
    )
    stability = closed_loop_growth(np.asarray(df[_indexed_columns(cols, "x_")], dtype=float)
                                   if _indexed_columns(cols, "x_") else np.zeros((0, 1)))
    if "diverged" in counts or nonfinite:
        run_status = "diverged"
    elif n_rows == 0 or bool(np.all(failed)):
        run_status = "failed"
    elif stability["verdict"] == "growing":
        run_status = "growing"
    else:
        run_status = "ok"

    return json_safe(
        {
            "status": run_status,
            "metrics": metrics,
            "timing": timing,
            "failed_steps": int(np.count_nonzero(failed)),
            "uncertified_steps": uncertified,
            "steps_run": n_rows,
            "steps_total": int(steps_total),
            "status_counts": status_counts,
            "status_groups": {g: groups[g] for g in sorted(groups)},
            "stability": stability,
        }
    )


# --------------------------------------------------------------------------- JSON


def json_safe(obj: Any) -> Any:
    """Recursively make `obj` strict-JSON-safe: numpy -> Python, NaN/inf -> None.

    JSON has no NaN; `None` (null) is what a reader sees as "not converged / undefined".
    Tuples and arrays become lists; mapping keys become strings.
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        f = float(obj)
        return f if math.isfinite(f) else None
    if isinstance(obj, Mapping):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return [json_safe(v) for v in obj.tolist()]
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        return json_safe(obj.item())
    return obj
