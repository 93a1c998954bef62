"""A lost loop: the tracking error leaves the band and never comes back before the run ends.

`band_lost` finds the final stretch of samples with |e| > eps. It counts as lost when that
stretch reaches the end of the run and lasts at least LOST_MIN_FRACTION of the run (and
LOST_MIN_STEPS samples): a controller that is outside the band only in the last few samples
(a late fault onset, a last transient) has not lost the loop. The failed and uncertified
steps inside the stretch say whether the controller still had a usable, certified solution.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: the final out-of-band stretch must last this share of the run's duration ...
LOST_MIN_FRACTION = 0.1
#: ... and at least this many samples
LOST_MIN_STEPS = 5

BAND_LOST_DEFINITION = (
    "the loop is lost at t when |e| > ε at every sample from t to the end of the run and "
    f"that stretch lasts at least {LOST_MIN_FRACTION:.0%} of the run ({LOST_MIN_STEPS} samples "
    "or more); the Findings name it with the failed and uncertified steps inside the stretch")


def band_lost(t: Any, e: Any, eps: float, Ts: float, failed: Any = None,
              certified: Any = None) -> dict[str, float | int | bool]:
    """{} if the loop is not lost, else {t_s, duration_s, peak_abs_error, failed_steps,
    uncertified_steps, steps, entered}: where the final out-of-band stretch starts, how long
    it lasts, its largest |e|, the failed / uncertified (certified == 0) steps inside it,
    its number of samples, and whether |e| was ever inside the band before it."""
    t = np.asarray(t, dtype=float).reshape(-1)
    a = np.abs(np.asarray(e, dtype=float).reshape(-1))
    n = len(a)
    if n == 0 or not np.isfinite(eps):
        return {}
    inside = a <= eps  # NaN |e| (a diverged state) counts as outside
    if inside[-1]:
        return {}
    last_in = np.flatnonzero(inside)
    start = int(last_in[-1]) + 1 if last_in.size else 0
    steps = n - start
    duration = float(t[-1] - t[start]) + Ts
    run = float(t[-1] - t[0]) + Ts
    if steps < LOST_MIN_STEPS or duration < LOST_MIN_FRACTION * run:
        return {}
    tail = a[start:]
    fin = tail[np.isfinite(tail)]
    bad = np.zeros(steps, dtype=bool) if failed is None else np.asarray(
        failed, dtype=bool).reshape(-1)[start:]
    cert = np.full(steps, np.nan) if certified is None else np.asarray(
        certified, dtype=float).reshape(-1)[start:]
    return {"t_s": float(t[start]), "duration_s": duration,
            "peak_abs_error": float(fin.max()) if fin.size else float("nan"),
            "failed_steps": int(np.count_nonzero(bad)),
            "uncertified_steps": int(np.count_nonzero(cert == 0.0)),
            "steps": int(steps), "entered": bool(last_in.size)}
