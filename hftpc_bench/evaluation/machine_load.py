"""How busy the machine was during a run: the load average at start and end and the
process's CPU share, recorded in the manifest and summary.json, and the busy rule the
table warns by (as pyperf warns on an unstable run).

A wall-clock step time on a shared machine measures the other processes too; the step's own
thread CPU time (`step_cpu_ms`) does not. The busy rule says when the wall figures should not
be read alone: the 1-minute load average (start or end) above the number of cores, or this
process getting less than `MIN_CPU_SHARE` of the wall time as CPU time (it was waiting for a
core, not computing).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

#: below this process CPU time / wall time the run waited for a core more than it computed
MIN_CPU_SHARE = 0.8

BUSY_RULE = (f"busy: the 1-minute load average at the start or end of the run above the "
             f"number of cores, or the process CPU share (process CPU time / wall time) "
             f"below {MIN_CPU_SHARE:g}")


def _loadavg() -> list[float] | None:
    try:
        return [float(v) for v in os.getloadavg()]
    except (OSError, AttributeError):  # not on every platform
        return None


@dataclass
class LoadProbe:
    """Started before the loops, finished after them: `finish()` is the manifest's `load`."""

    load_start: list[float] | None = None
    cpu0: float = 0.0
    wall0: float = 0.0

    @classmethod
    def start(cls) -> LoadProbe:
        return cls(_loadavg(), time.process_time(), time.perf_counter())

    def finish(self) -> dict[str, Any]:
        wall = time.perf_counter() - self.wall0
        cpu = time.process_time() - self.cpu0
        record = {"loadavg_start": self.load_start, "loadavg_end": _loadavg(),
                  "cpu_count": os.cpu_count(), "process_cpu_s": cpu, "wall_s": wall,
                  "cpu_share": cpu / wall if wall > 0 else None}
        return {**record, "busy": busy_reasons(record)}


def busy_reasons(load: Mapping[str, Any] | None) -> list[str]:
    """Why the run counts as busy under BUSY_RULE (empty: not busy, or nothing recorded)."""
    if not isinstance(load, Mapping):
        return []
    out = []
    cores = load.get("cpu_count")
    for when in ("start", "end"):
        avg = load.get(f"loadavg_{when}")
        if cores and isinstance(avg, (list, tuple)) and avg and float(avg[0]) > float(cores):
            out.append(f"load average {float(avg[0]):.2f} at the {when} > {cores} cores")
    share = load.get("cpu_share")
    if isinstance(share, (int, float)) and math.isfinite(share) and share < MIN_CPU_SHARE:
        out.append(f"process CPU share {share:.2f} < {MIN_CPU_SHARE:g}")
    return out
