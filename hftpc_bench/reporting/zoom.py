"""Where a run's figures zoom in: short windows after each fault onset and set-point step,
where the controllers differ (the full run shows them all on top of the reference)."""

from __future__ import annotations

import math

import numpy as np

#: at most this many zoom windows below a full-run panel
MAX_WINDOWS = 4


def events(meta: dict, t_end: float) -> list[tuple[float, str]]:
    """(time, what) of the fault onsets after the start and the set-point steps, within the
    run, in time order, duplicates (within two samples) merged."""
    Ts = float(meta.get("Ts", 1.0) or 1.0)
    out: list[tuple[float, str]] = []
    for what, key in (("fault onset", "fault_onsets"), ("set-point step", "setpoint_steps")):
        for v in meta.get(key) or []:
            if v is None:
                continue
            t = float(v)
            if Ts * 0.5 < t < t_end - 2 * Ts:
                out.append((t, what))
    out.sort()
    merged: list[tuple[float, str]] = []
    for t, what in out:
        if merged and t - merged[-1][0] <= 2 * Ts:
            continue
        merged.append((t, what))
    return merged[:MAX_WINDOWS]


def window(t0: float, t_end: float, meta: dict, n_events: int) -> tuple[float, float]:
    """A window from a little before the event to ~1/8 of the run after it (at least 15
    samples), clipped to the run."""
    Ts = float(meta.get("Ts", 1.0) or 1.0)
    width = max(15 * Ts, min(t_end / 8.0, t_end / max(n_events + 1, 2)))
    return max(0.0, t0 - 0.15 * width), min(t_end, t0 + width)


def y_limits(series: list[tuple[np.ndarray, np.ndarray]], lo: float, hi: float
             ) -> tuple[float, float] | None:
    """y-limits fitting every series inside [lo, hi] with a 10 % margin, or None."""
    vals = [y[(t >= lo) & (t <= hi)] for t, y in series]
    vals = [v[np.isfinite(v)] for v in vals if v.size]
    vals = [v for v in vals if v.size]
    if not vals:
        return None
    a = float(min(v.min() for v in vals))
    b = float(max(v.max() for v in vals))
    pad = 0.1 * (b - a) if b > a else max(abs(a) * 0.05, 1e-6)
    if not (math.isfinite(a) and math.isfinite(b)):
        return None
    return a - pad, b + pad
