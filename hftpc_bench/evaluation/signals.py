"""Shared helpers of the metrics: array coercion and half-open time windows.

Both the error metrics (performance.py) and the tracking metrics (tracking.py) judge a signal
inside a window [start, end) with the same tolerance at its edges; the helpers live here so
that neither module imports the other's internals (docs/formulations.md §8).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

NAN = float("nan")


def as_1d(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim == 0:
        a = a.reshape(1)
    if a.ndim != 1:
        raise ValueError(f"{name} must be one-dimensional; got shape {a.shape}")
    return a


def as_2d(x: Any, name: str) -> np.ndarray:
    """Samples along axis 0, channels along axis 1 (a 1-D signal is one channel)."""
    a = np.asarray(x, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2:
        raise ValueError(f"{name} must be 1-D or 2-D (samples x channels); got shape {a.shape}")
    return a


def truthy(v: Any) -> bool:
    """bool(v), with None / NaN / pandas.NA read as False (a missing flag is not raised)."""
    try:
        if v is None or v != v:
            return False
        return bool(v)
    except (TypeError, ValueError):
        return False


def bool_array(values: Any) -> np.ndarray:
    arr = np.asarray(values)
    if arr.dtype == bool:
        return arr.reshape(-1)
    return np.array([truthy(v) for v in arr.astype(object).reshape(-1)], dtype=bool)


def check_ts(Ts: float) -> float:
    Ts = float(Ts)
    if not (math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts must be a positive finite number; got {Ts}")
    return Ts


def time_tolerance(t: np.ndarray) -> float:
    """A tolerance well below one sample, so window edges are not lost to rounding."""
    if t.size >= 2:
        dt = np.diff(t)
        dt = dt[np.isfinite(dt) & (dt > 0)]
        if dt.size:
            return 1e-6 * float(np.median(dt))
    return 1e-12


#: below this magnitude a figure is float noise (the IAE of a run at rest, a time of 4e-16 s):
#: reports call it noise instead of printing it or a ratio of it (compare, sweep figures)
FLOAT_NOISE = 1e-12


def on_sample_grid(d: float, t: np.ndarray) -> float:
    """A duration between two sample instants, snapped to a whole number of sample periods
    when it is one to rounding (t = k Ts in floating point makes 6.0 - 5.999999999 read
    4.4e-16 s instead of 0, or 0.30000000000000004 instead of 0.3); unchanged otherwise."""
    if not math.isfinite(d) or t.size < 2:
        return d
    dt = np.diff(t)
    dt = dt[np.isfinite(dt) & (dt > 0)]
    if not dt.size:
        return d
    ts = float(np.median(dt))
    k = round(d / ts)
    return round(k * ts, 12) if abs(d - k * ts) <= 1e-6 * ts else d


def window_mask(t: np.ndarray, start: float | None, end: float | None) -> tuple[np.ndarray, float]:
    """Boolean mask of the samples in [start, end) and the effective start time."""
    tol = time_tolerance(t)
    mask = np.isfinite(t)
    if start is None:
        start = float(t[mask][0]) if mask.any() else NAN
    else:
        mask &= t >= float(start) - tol
    if end is not None:
        mask &= t < float(end) - tol
    return mask, float(start)


def pair_signal(t: Any, e: Any) -> tuple[np.ndarray, np.ndarray]:
    t = as_1d(t, "t")
    e = as_1d(e, "e")
    if t.shape != e.shape:
        raise ValueError(f"t and e must have the same length; got {t.size} and {e.size}")
    return t, e


def convergence_index(e_win: np.ndarray, eps: float) -> int | None:
    """Index (into the window) from which |e| <= eps for good; None if never."""
    outside = ~(np.abs(e_win) <= eps)  # NaN counts as outside the band
    if e_win.size == 0 or outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    return 0 if idx.size == 0 else int(idx[-1]) + 1

