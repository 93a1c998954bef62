"""The machine-load record of a run and the busy rule the table warns by."""

from __future__ import annotations

import math

from hftpc_bench.evaluation.machine_load import MIN_CPU_SHARE, LoadProbe, busy_reasons


def _load(start: float, end: float, share: float, cores: int = 2) -> dict:
    return {"loadavg_start": [start, 0.0, 0.0], "loadavg_end": [end, 0.0, 0.0],
            "cpu_count": cores, "cpu_share": share}


def test_busy_when_the_load_average_exceeds_the_cores_or_the_share_is_low() -> None:
    assert busy_reasons(_load(1.5, 2.0, 0.99)) == []  # 2.0 is not above 2 cores
    assert busy_reasons(_load(2.5, 1.0, 0.99)) == ["load average 2.50 at the start > 2 cores"]
    assert busy_reasons(_load(0.5, 6.0, 0.99, cores=4)) == [
        "load average 6.00 at the end > 4 cores"]
    low = busy_reasons(_load(0.5, 0.5, MIN_CPU_SHARE - 0.1))
    assert len(low) == 1 and low[0].startswith("process CPU share 0.70")
    assert busy_reasons(_load(0.5, 0.5, MIN_CPU_SHARE)) == []
    # nothing recorded (an old summary, a platform without getloadavg): no warning
    assert busy_reasons(None) == []
    assert busy_reasons({"loadavg_start": None, "loadavg_end": None, "cpu_count": 2,
                         "cpu_share": None}) == []


def test_the_probe_measures_this_process_over_its_interval() -> None:
    probe = LoadProbe.start()
    x = 0
    for i in range(200_000):  # some CPU work, so the share is a real ratio
        x += i * i
    rec = probe.finish()
    assert rec["wall_s"] > 0 and rec["process_cpu_s"] > 0
    assert math.isclose(rec["cpu_share"], rec["process_cpu_s"] / rec["wall_s"])
    assert rec["busy"] == busy_reasons(rec)
    assert rec["cpu_count"] and set(rec) >= {"loadavg_start", "loadavg_end"}
