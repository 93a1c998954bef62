"""The CPU-time side of the comparison table: rows beside the wall-time rows, the subject /
reference ratio by CPU time (wall beside it; reporting/pair_rows.py), and the machine-load
lines with the busy warning.

A step's wall time on a shared machine includes waiting for a core; its thread CPU time
(`timing.step_cpu_ms`, evaluation/timing.py) does not, so it is the figure two runs can
compare. Summaries written before the CPU column existed print "—" (and no load line).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from hftpc_bench.evaluation.machine_load import BUSY_RULE, busy_reasons
from hftpc_bench.evaluation.timing import step_time_ratio
from hftpc_bench.reporting.cells import (
    DASH,
    as_float,
    count,
    fixed,
    general,
    ratio_text,
    value_at,
)

CPU_MEDIAN_ROW = "Step CPU time median (ms), solver steps"
CPU_P99_ROW = "Step CPU time p99 (ms), solver steps"
CPU_MISSES_ROW = "Deadline misses with step CPU time ≤ Ts (the machine's)"


def _with_n(c: Mapping, stat: str) -> str:
    v = fixed(value_at(c, "timing", "step_cpu_ms", stat))
    n = value_at(c, "timing", "step_cpu_ms", "n")
    return v if v == DASH or n is None else f"{v} (n={count(n)})"


def cpu_time_rows(ctrls: Mapping[str, Mapping], names: list[str]) -> list[tuple[str, list[str]]]:
    """The CPU-time median and p99 over the solver steps, one cell per controller."""
    return [(CPU_MEDIAN_ROW, [_with_n(ctrls[n], "median") for n in names]),
            (CPU_P99_ROW, [_with_n(ctrls[n], "p99") for n in names])]


def cpu_misses_row(ctrls: Mapping[str, Mapping], names: list[str]) -> tuple[str, list[str]]:
    """Of the deadline misses, those whose CPU time stayed within Ts."""
    return (CPU_MISSES_ROW, [count(value_at(ctrls[n], "timing",
                                            "deadline_misses_cpu_within_ts")) for n in names])


def _median(c: Mapping, key: str) -> float:
    return as_float(value_at(c, "timing", key, "median"))


def ratio_cell(ctrls: Mapping[str, Mapping], a: str, b: str) -> str:
    """`a` / `b` (the run's subject / reference): "r by CPU time (wall w)", or the wall
    ratio alone (as printed before) for a summary without CPU times."""
    wall = step_time_ratio(_median(ctrls[a], "step_ms"), _median(ctrls[b], "step_ms"))
    cpu = step_time_ratio(_median(ctrls[a], "step_cpu_ms"), _median(ctrls[b], "step_cpu_ms"))
    if cpu is None:
        return DASH if wall is None else ratio_text(wall)
    return f"{ratio_text(cpu)} by CPU time (wall {DASH if wall is None else ratio_text(wall)})"


def cpu_speed_sentence(ctrls: Mapping[str, Mapping], a: str, b: str) -> str | None:
    """The Findings' per-step comparison by CPU time (None without CPU times)."""
    ta, tb = _median(ctrls[a], "step_cpu_ms"), _median(ctrls[b], "step_cpu_ms")
    r = step_time_ratio(ta, tb)
    if r is None or not ta > 0:
        return None
    return (f"By the steps' own CPU time (which other processes cannot inflate): median "
            f"{fixed(ta)} ms for {a} against {fixed(tb)} ms for {b}, ratio {a} / {b} = "
            f"{r:.3g}, over the same solver steps.")


def load_lines(summary: Mapping, ctrls: Mapping[str, Mapping], names: list[str]) -> list[str]:
    """The machine load during the run, the busy warning (BUSY_RULE) when it applies, and per
    controller with deadline misses how many of them CPU time alone puts within Ts."""
    load = summary.get("load")
    lines: list[str] = []
    if isinstance(load, Mapping):
        avg = [value_at(load, f"loadavg_{w}") for w in ("start", "end")]
        first = [general(a[0], 3) if isinstance(a, (list, tuple)) and a else DASH for a in avg]
        share = as_float(load.get("cpu_share"))
        lines.append(f"Machine load: 1-minute load average {first[0]} at the start, {first[1]} "
                     f"at the end, on {count(load.get('cpu_count'))} cores; process CPU share "
                     f"{general(share, 3) if math.isfinite(share) else DASH} "
                     "(process CPU time / wall time).")
        reasons = busy_reasons(load)
        if reasons:
            lines.append(f"**Warning: the machine was busy** ({'; '.join(reasons)}): wall-clock "
                         "step times include waiting for a core; compare the CPU-time rows. "
                         f"Rule: {BUSY_RULE}.")
    for n in names:
        misses = as_float(value_at(ctrls[n], "timing", "deadline_misses"))
        within = as_float(value_at(ctrls[n], "timing", "deadline_misses_cpu_within_ts"))
        if misses > 0 and math.isfinite(within):
            lines.append(f"{n}: {count(misses)} deadline misses by wall time, {count(within)} "
                         "of them with the step's CPU time within Ts (the machine's, not the "
                         "step's work).")
    return lines
