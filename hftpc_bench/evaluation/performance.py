"""Error, constraint, stability and fault metrics: pure functions of arrays.

Each is a plain computation on numpy arrays, testable against exact numbers
(docs/formulations.md §8); windows and NaN follow signals.py (half-open windows [start,
end), NaN for "not converged").
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hftpc_bench.evaluation.signals import (
    NAN,
    as_1d,
    as_2d,
    bool_array,
    check_ts,
    convergence_index,
    on_sample_grid,
    pair_signal,
    window_mask,
)
from hftpc_bench.evaluation.stability import Stability


def reference_amplitude(r: Any, e: Any) -> float:
    """A = max(|ptp(r)|, |e(0)|): the size of the move the loop has to make.

    A constant reference has no peak-to-peak, so the initial error stands in for it.
    """
    r = as_1d(r, "r")
    e = as_1d(e, "e")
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
    t, e = pair_signal(t, e)
    eps = float(eps)
    if not eps >= 0:
        raise ValueError(f"eps must be non-negative; got {eps}")
    mask, start_eff = window_mask(t, start, end)
    tw, ew = t[mask], e[mask]
    i = convergence_index(ew, eps)
    if i is None:
        return NAN
    return on_sample_grid(max(0.0, float(tw[i]) - start_eff), t)


def chattering_interval(
    t: Any, e: Any, eps: float, start: float | None = None, end: float | None = None
) -> tuple[float, float]:
    """(min e, max e) after the convergence instant within [start, end).

    This is how far the error still wanders once it has settled; (NaN, NaN) if the error
    never converges in the window.
    """
    t, e = pair_signal(t, e)
    eps = float(eps)
    if not eps >= 0:
        raise ValueError(f"eps must be non-negative; got {eps}")
    mask, _ = window_mask(t, start, end)
    ew = e[mask]
    i = convergence_index(ew, eps)
    if i is None:
        return NAN, NAN
    tail = ew[i:]
    return float(np.min(tail)), float(np.max(tail))


def error_range(e: Any) -> tuple[float, float]:
    """(min e, max e) over the whole run ("error dynamics"); NaNs ignored, empty -> NaN."""
    e = as_1d(e, "e")
    ef = e[~np.isnan(e)]
    if ef.size == 0:
        return NAN, NAN
    return float(np.min(ef)), float(np.max(ef))


def chattering_index(u: Any, Ts: float) -> float:
    """Input total variation per second: sum_k sum_j |u_j(k+1) - u_j(k)| / ((N-1) Ts).

    A bang-bang or chattering input scores high even when its tracking error is small.
    NaN for fewer than two samples.
    """
    Ts = check_ts(Ts)
    u = as_2d(u, "u")
    n = u.shape[0]
    if n < 2:
        return NAN
    tv = float(np.sum(np.abs(np.diff(u, axis=0))))
    return tv / ((n - 1) * Ts)


def iae(e: Any, Ts: float) -> float:
    """Integral of absolute error, rectangle rule: sum |e(k)| * Ts (NaN propagates)."""
    Ts = check_ts(Ts)
    e = as_1d(e, "e")
    return float(np.sum(np.abs(e)) * Ts)


def ise(e: Any, Ts: float) -> float:
    """Integral of squared error, rectangle rule: sum e(k)^2 * Ts (NaN propagates)."""
    Ts = check_ts(Ts)
    e = as_1d(e, "e")
    return float(np.sum(e * e) * Ts)


def max_violation(v: Any, lo: Any, hi: Any) -> float:
    """max over samples and channels of max(v - hi, lo - v, 0); infinite bounds are ignored.

    `v` is (N,) or (N, c); `lo`/`hi` are scalars or length-c arrays (None means unbounded).
    NaN samples are ignored; 0 when nothing is bounded or there are no samples.
    """
    v = as_2d(v, "v")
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


# --------------------------------------------------------------------------- stability

#: the last part of a run that the growth rate is fitted over (fraction of its steps)
GROWTH_TAIL = 0.5
#: the fitted trend must change ||dx|| by this factor over the window to be called a trend
GROWTH_FACTOR = 2.0


def closed_loop_growth(x: Any, *, tail: float = GROWTH_TAIL, factor: float = GROWTH_FACTOR,
                       min_points: int = 20) -> Stability:
    """Growth rate per step of the closed loop, fitted over the last `tail` of the run (a
    Stability; its spectral_radius is the caller's, None here).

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
    X = as_2d(x, "x")
    X = X[np.all(np.isfinite(X), axis=1)] if X.size else X
    d = np.linalg.norm(np.diff(X, axis=0), axis=1) if X.shape[0] > 1 else np.zeros(0)
    n = int(math.ceil(tail * d.size))
    if n < min_points:
        return Stability(NAN, "undefined", 0)
    w = d[-n:]
    floor = 1e-12 * max(1.0, float(np.max(np.linalg.norm(X, axis=1))))
    if np.max(w[-max(1, n // 10):]) <= floor:  # at rest: the state stopped moving
        return Stability(NAN, "converging", n)
    k = np.arange(n, dtype=float)
    slope = float(np.polyfit(k, np.log(np.maximum(w, floor)), 1)[0])
    change = slope * (n - 1)
    earlier = float(np.max(d[:-n])) if d.size > n else 0.0
    grows = change >= math.log(factor) and float(w[-1]) > earlier
    return Stability(math.exp(slope), "growing" if grows else
                     "converging" if change <= -math.log(factor) else "bounded", n)


# --------------------------------------------------------------------------- faults


def detection_delay(t: Any, detected: Any, onset: float | None) -> float:
    """First time t >= onset with the detector raised, minus onset; NaN if never (or no onset).

    A detector already raised at the last sample before the onset (a latched false alarm)
    has not detected the fault: only a rise at or after the onset counts then."""
    t = as_1d(t, "t")
    d = np.asarray(detected).reshape(-1)
    if d.size != t.size:
        raise ValueError(f"t and detected must have the same length; got {t.size} and {d.size}")
    if onset is None or not math.isfinite(float(onset)):
        return NAN
    onset = float(onset)
    d = bool_array(d)
    mask, _ = window_mask(t, onset, None)
    before = np.flatnonzero(~mask & (t < onset))
    if before.size and d[before[-1]]:
        rise = np.zeros_like(d)
        rise[1:] = d[1:] & ~d[:-1]
        d = rise
    idx = np.flatnonzero(mask & d)
    if idx.size == 0:
        return NAN
    return on_sample_grid(max(0.0, float(t[idx[0]]) - onset), t)


def fault_estimation_rms(true: Any, est: Any, mask: Any = None) -> float:
    """RMS of (est - true) over samples (and channels) where both are finite.

    `mask` (same number of samples) restricts the samples, e.g. to fault phases.
    NaN when nothing is left (e.g. a controller without a fault estimator).
    """
    a = as_2d(true, "true")
    b = as_2d(est, "est")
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
