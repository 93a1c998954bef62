"""The cells of the report tables: how one summary value prints.

summary.json stores NaN as null, so every formatter here reads None, NaN and a non-number
alike (as "—"); table.md, the terminal summary and `compare` print through these.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

DASH = "—"  # not converged / undefined
NA = "n/a"  # does not apply (e.g. faulty-case rows of a run without faults)


def fmt_value(v: Any, digits: int = 4) -> str:
    """A table cell: "—" for a missing value, floats to `digits` significant digits."""
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def as_float(x: Any) -> float:
    """A float from a summary value; None, NaN and non-numbers all become NaN."""
    if x is None or isinstance(x, bool):
        return math.nan
    try:
        return float(x)
    except (TypeError, ValueError):
        return math.nan


def is_finite(x: Any) -> bool:
    return math.isfinite(as_float(x))


def fixed(x: Any, digits: int = 3) -> str:
    v = as_float(x)
    if not math.isfinite(v):
        return DASH
    s = f"{v:.{digits}f}"
    return s[1:] if s.startswith("-") and float(s) == 0.0 else s  # no "-0.000"


def general(x: Any, sig: int = 4) -> str:
    v = as_float(x)
    if not math.isfinite(v):
        return DASH
    return "0" if v == 0 else f"{v:.{sig}g}"


def count(x: Any) -> str:
    v = as_float(x)
    return str(int(v)) if math.isfinite(v) else DASH


def interval(pair: Any) -> str:
    if not isinstance(pair, (list, tuple)) or len(pair) != 2:
        return DASH
    lo, hi = pair
    if not (is_finite(lo) and is_finite(hi)):
        return DASH
    return f"{fixed(lo)} ~ {fixed(hi)}"


def value_at(d: Any, *keys: str) -> Any:
    """d[k1][k2]..., or None where a key is missing or a level is no mapping (summaries
    written before a key existed lack it)."""
    for k in keys:
        if not isinstance(d, Mapping):
            return None
        d = d.get(k)
    return d


def ratio_text(x: Any) -> str:
    """A ratio to three significant digits without an exponent: 0.0123, 1.87, 18.7, 1870."""
    v = as_float(x)
    if not math.isfinite(v):
        return DASH
    if abs(v) >= 100:
        return f"{v:.0f}"
    return f"{v:.3g}" if abs(v) >= 1e-3 else f"{v:.2g}"
