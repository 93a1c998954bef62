"""The numbers behind the comparison table's cells, and which controller is better per row.

table.py prints each row as text (table.md, the terminal); this module reads the same
summary values as numbers, for `run --json` and the API (a number beside its text) and for
the report's "best value per row" mark. A metric's row takes its side from its record
(evaluation/metric_catalog.py); every other row of table.py has an entry here: where its
number comes from and which way is better ("lower", "narrower" for an interval's width,
"sooner" for a time that may never come, "lower_each" for one value per fault onset, None
where a row has no better side: counts, verdicts, status).
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from typing import Any

from hftpc_bench.evaluation.metric_catalog import metric_by_label
from hftpc_bench.reporting import table as T
from hftpc_bench.reporting.cells import DASH, NA, as_float, value_at

Number = float | list | None


def _num(x: Any) -> float | None:
    v = as_float(x)
    return v if math.isfinite(v) else None


def _pair(x: Any) -> list | None:
    if not isinstance(x, (list, tuple)) or len(x) != 2:
        return None
    lo, hi = _num(x[0]), _num(x[1])
    return None if lo is None or hi is None else [lo, hi]


def _metric(key: str, kind: Callable[[Any], Number] = _num) -> Callable[[Mapping], Number]:
    return lambda c: kind(value_at(c, "metrics", key))


def _faulty(key: str, fallback: str) -> Callable[[Mapping], Number]:
    def get(c: Mapping) -> Number:
        m = value_at(c, "metrics") or {}
        per = m.get("convergence_time_faulty_per_phase_s")
        if not isinstance(per, (list, tuple)) or not per:
            return None  # n/a: no fault after the start
        return _pair(m.get(key, m.get(fallback)))
    return get


def _faulty_time(c: Mapping) -> Number:
    per = value_at(c, "metrics", "convergence_time_faulty_per_phase_s")
    if not isinstance(per, (list, tuple)) or not per:
        return None
    vals = [_num(p) for p in per]
    return None if any(v is None for v in vals) else max(vals)  # the worst phase


def _onsets(key: str) -> Callable[[Mapping], Number]:
    def get(c: Mapping) -> Number:
        rows = value_at(c, "metrics", "fault_onsets")
        if not isinstance(rows, (list, tuple)) or not rows:
            return None
        return [_num(r.get(key)) if isinstance(r, Mapping) else None for r in rows]
    return get


def _at(*keys: str) -> Callable[[Mapping], Number]:
    return lambda c: _num(value_at(c, *keys))


def _ran(key: str) -> Callable[[Mapping], Number]:
    return lambda c: _num(c.get(key)) if as_float(c.get("steps_run")) != 0 else None


def _position(c: Mapping) -> Number:
    m = value_at(c, "metrics") or {}
    return _pair(m.get("output_interval", m.get("chattering_interval")))


#: row name -> (the number of a controller's cell, which way is better), for the rows that
#: are not one metric's (timing, counts, per fault onset); a metric's row reads its value by
#: its record (`_metric_spec`)
ROW_VALUES: dict[str, tuple[Callable[[Mapping], Number], str | None]] = {
    T.PEAK_ROW: (_onsets("peak_abs_error"), "lower_each"),
    T.RECOVERY_ROW: (_onsets("recovery_s"), "lower_each"),
    T.RECOVERY_TIGHT_ROW: (_onsets("recovery_tight_s"), "lower_each"),
    T.SOLVE_MEDIAN_ROW: (_at("timing", "solve_ms", "median"), "lower"),
    T.SOLVE_P99_ROW: (_at("timing", "solve_ms", "p99"), "lower"),
    T.STEP_MEDIAN_ROW: (_at("timing", "step_ms", "median"), "lower"),
    T.STEP_P99_ROW: (_at("timing", "step_ms", "p99"), "lower"),
    T.ALL_STEPS_ROW: (_at("timing", "step_ms_all_steps", "median"), "lower"),
    T.MISSES_ROW: (_at("timing", "deadline_misses"), "lower"),
    T.FAILED_ROW: (_ran("failed_steps"), "lower"),
    T.UNCERTIFIED_ROW: (_ran("uncertified_steps"), "lower"),
    T.RHO_ROW: (_at("stability", "spectral_radius"), None),
}

#: the numbers of the metric rows whose cells are more than the value (table.py's cells)
_METRIC_NUMBERS: dict[str, Callable[[Mapping], Number]] = {
    # the output's range: set by the reference when tracking (the record has no better
    # side; the error intervals carry the comparison)
    "output_interval": _position,
    "output_interval_faulty": _faulty("output_interval_faulty", "chattering_interval_faulty"),
    "chattering_interval_faulty": _faulty("chattering_interval_faulty",
                                          "chattering_interval_faulty"),
    "convergence_time_faulty_s": _faulty_time,
}


def _metric_spec(canonical: str) -> tuple[Callable[[Mapping], Number], str | None] | None:
    """A metric row's number (its value; [lo, hi] for an interval) and its record's side."""
    m = metric_by_label(canonical)
    if m is None:
        return None
    number = _METRIC_NUMBERS.get(m.key) or _metric(m.key, _pair if m.fmt == "interval"
                                                   else _num)
    return number, m.better


def _spec(canonical: str) -> tuple[Callable[[Mapping], Number], str | None] | None:
    return ROW_VALUES.get(canonical) or _metric_spec(canonical)


#: what "better" means, as the report's legend says it
DIRECTION_TEXT = {"lower": "lower is better", "narrower": "narrower interval is better",
                  "sooner": "sooner is better; never (—) is worst",
                  "lower_each": "lower at every fault onset is better"}


def row_numbers(canonical: str, ctrls: Mapping[str, Mapping]) -> dict[str, Number]:
    """Each controller's number for one row (None where the cell is —, n/a or text only)."""
    spec = _spec(canonical)
    if spec is None:
        return {n: None for n in ctrls}
    return {n: spec[0](c) for n, c in ctrls.items()}


def direction(canonical: str) -> str | None:
    spec = _spec(canonical)
    return spec[1] if spec else None


def best(canonical: str, numbers: Mapping[str, Number], texts: Mapping[str, str]) -> set[str]:
    """The controllers whose cell is the best of the row, by the row's direction; empty when
    the row has no direction, fewer than two comparable cells, or every cell prints alike
    (a tie at the printed precision is no win)."""
    how = direction(canonical)
    if how is None or len(numbers) < 2 or len({texts[n] for n in numbers}) == 1:
        return set()
    if how == "lower_each":
        lists = {n: v for n, v in numbers.items() if isinstance(v, list)
                 and v and all(x is not None for x in v)}
        if len(lists) < 2 or len({len(v) for v in lists.values()}) != 1:
            return set()
        winners = {n for n, v in lists.items()
                   if all(all(a <= b for a, b in zip(v, w, strict=True))
                          for w in lists.values())}
        return winners if len(winners) < len(lists) else set()
    key: dict[str, float] = {}
    for n, v in numbers.items():
        if how == "narrower" and isinstance(v, list):
            key[n] = v[1] - v[0]
        elif how == "sooner":
            key[n] = math.inf if v is None and texts[n].startswith(DASH) else (
                v if isinstance(v, float) else math.nan)
        elif isinstance(v, float):
            key[n] = v
    key = {n: k for n, k in key.items() if not math.isnan(k)}
    if len(key) < 2 or all(math.isinf(k) for k in key.values()):
        return set()
    low = min(key.values())
    winners = {n for n, k in key.items() if k == low}
    win_text = {texts[n] for n in winners}
    winners |= {n for n in key if texts[n] in win_text}  # equal as printed: equal
    return winners if len(winners) < len(key) else set()


def no_information(cells: list[str], numbers: Mapping[str, Number]) -> str | None:
    """Why a row carries nothing to compare, or None: every cell empty, —, n/a, or zero."""
    if all(str(c).strip() in ("", DASH, NA) for c in cells):
        return "no value for any controller"
    def zero(v: Number) -> bool:
        if isinstance(v, list):
            return bool(v) and all(x == 0 for x in v)
        return isinstance(v, float) and v == 0

    if numbers and all(zero(v) for v in numbers.values()):
        return "zero for every controller"
    if cells and all(re.fullmatch(r"[\s.\-/~]*0[\s0.\-/~]*", str(c)) for c in cells):
        return "zero for every controller (as printed)"
    return None


class Cell(str):
    """A table cell: the text as table.md prints it (it *is* that str, so code reading the
    text keeps working) with its number beside it in ``.value``: a float, [lo, hi] for an
    interval, one float (or None) per fault onset, or None where the cell has no number."""

    value: Number

    def __new__(cls, text: str, value: Number = None) -> Cell:
        cell = super().__new__(cls, text)
        cell.value = value
        return cell


def numbered_rows(summary: Mapping, meta: Mapping) -> list[tuple[str, dict[str, Cell]]]:
    """table_rows with each cell a Cell: (row name, {controller: Cell})."""
    ctrls = T.summary_controllers(summary)
    names = list(ctrls)
    out = []
    for canonical, cells in T.table_rows(summary, meta or {}):
        nums = row_numbers(canonical, ctrls)
        out.append((canonical, {n: Cell(c, nums.get(n)) for n, c in zip(names, cells,
                                                                       strict=True)}))
    return out
