"""The CPU-time rows of the comparison table, the ratio by CPU time and the busy warning."""

from __future__ import annotations

import copy

from hftpc_bench.reporting.cpu_rows import CPU_MEDIAN_ROW, CPU_MISSES_ROW, ratio_cell
from hftpc_bench.reporting.table import RATIO_ROW, table_markdown, table_rows


def _summary(load: dict | None) -> dict:
    def ctrl(wall: float, cpu: float, misses: int, within: int) -> dict:
        return {"status": "ok", "steps_run": 10, "steps_total": 10, "failed_steps": 0,
                "uncertified_steps": 0, "metrics": {},
                "timing": {"step_ms": {"median": wall, "p99": wall, "n": 9},
                           "step_cpu_ms": {"median": cpu, "p99": cpu, "n": 9},
                           "deadline_misses": misses,
                           "deadline_misses_cpu_within_ts": within}}

    s = {"scenario": "s", "controllers": {"hftpc": ctrl(20.0, 5.0, 4, 3),
                                          "qp-mpc": ctrl(0.1, 0.05, 0, 0)}}
    if load is not None:
        s["load"] = load
    return s


BUSY = {"loadavg_start": [6.0, 5.0, 4.0], "loadavg_end": [7.0, 6.0, 5.0], "cpu_count": 2,
        "cpu_share": 0.4}
QUIET = {"loadavg_start": [0.3, 0.2, 0.1], "loadavg_end": [1.0, 0.5, 0.2], "cpu_count": 2,
         "cpu_share": 0.98}


def test_cpu_rows_and_the_ratio_by_cpu_time_with_wall_beside_it() -> None:
    rows = dict(table_rows(_summary(QUIET), {}))
    assert rows[CPU_MEDIAN_ROW] == ["5.000 (n=9)", "0.050 (n=9)"]
    assert rows[CPU_MISSES_ROW] == ["3", "0"]
    assert rows[RATIO_ROW] == ["100 by CPU time (wall 200)", "1 (reference)"]


def test_a_summary_without_cpu_times_keeps_the_wall_ratio() -> None:
    s = _summary(None)
    for c in s["controllers"].values():
        del c["timing"]["step_cpu_ms"]
    assert ratio_cell(s["controllers"], "hftpc", "qp-mpc") == "200"
    assert dict(table_rows(s, {}))[CPU_MEDIAN_ROW] == ["—", "—"]


def test_the_table_warns_when_the_machine_was_busy_and_counts_the_machines_misses() -> None:
    busy = table_markdown(_summary(BUSY), {})
    assert "**Warning: the machine was busy** (load average 6.00 at the start > 2 cores; " \
           "load average 7.00 at the end > 2 cores; process CPU share 0.40 < 0.8)" in busy
    assert "hftpc: 4 deadline misses by wall time, 3 of them with the step's CPU time " \
           "within Ts" in busy
    assert "ratio hftpc / qp-mpc = 100" in busy  # the Findings' CPU sentence
    quiet = table_markdown(_summary(QUIET), {})
    assert "Machine load: 1-minute load average 0.3 at the start, 1 at the end, on 2 cores" \
        in quiet
    assert "Warning" not in quiet
    # a summary written before the load was recorded prints no load line at all
    assert "Machine load" not in table_markdown(_summary(None), {})
    assert table_markdown(copy.deepcopy(_summary(BUSY)), {}) == busy
