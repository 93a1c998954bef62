"""table.md: the Table 4.4 rows, the dissertation columns, the findings either way, and
determinism (what a run writes is what `rebuild` reads back from summary.json)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hftpc_bench.evaluation.metrics import json_safe
from hftpc_bench.reporting.table import (
    RATIO_ROW,
    TABLE_ROWS,
    TIMING_ROWS,
    table_markdown,
    table_rows,
)

from .synthetic_run import META, synthetic_run

DISSERTATION = {
    "Chattering interval of position (rad)": {"MPC approach": "−0.1 ~ 1.8", "HFTPC": "0 ~ 0.6"},
    "Convergence time (s)": {"MPC approach": "0.8", "HFTPC": "0.2"},
    "Chattering interval, faulty case (rad)": {"MPC approach": "−0.9 ~ 1.8", "HFTPC": "0 ~ 0.6"},
    "Convergence time, faulty case (s)": {"MPC approach": "0.7 ~ 1.0", "HFTPC": "0.2"},
    "Error dynamics (rad)": {"MPC approach": "−1.5 ~ 0.6", "HFTPC": "−0.2 ~ 0.35"},
}


def test_table_has_the_table_4_4_rows_and_timing_rows() -> None:
    _, summary = synthetic_run()
    md = table_markdown(summary, summary["meta"])
    for row in TABLE_ROWS + TIMING_ROWS + (RATIO_ROW,):
        assert f"| {row} |" in md
    header = next(line for line in md.splitlines() if line.startswith("| Comparison results"))
    assert header == "| Comparison results | hftpc | qp-mpc |"
    assert "Dissertation" not in md
    assert "qp-mpc is faster" in md and "hftpc converges faster" in md
    assert "ε = 0.02 rad" in md


def _reversed_keys(obj: Any) -> Any:
    """The same JSON value with every object's keys in the opposite order."""
    if isinstance(obj, dict):
        return {k: _reversed_keys(obj[k]) for k in reversed(list(obj))}
    if isinstance(obj, list):
        return [_reversed_keys(v) for v in obj]
    return obj


def _table_in_a_fresh_interpreter(summary_json: Path, hash_seed: str) -> str:
    """table.md as another Python process prints it from summary.json, under `hash_seed`."""
    code = ("import json, sys; from hftpc_bench.reporting.table import table_markdown; "
            "s = json.loads(open(sys.argv[1], encoding='utf-8').read()); "
            "sys.stdout.buffer.write(table_markdown(s, s['meta']).encode('utf-8'))")
    out = subprocess.run([sys.executable, "-c", code, str(summary_json)], capture_output=True,
                         env={**os.environ, "PYTHONHASHSEED": hash_seed}, timeout=600)
    assert out.returncode == 0, out.stderr.decode(errors="replace")
    return out.stdout.decode("utf-8")


@pytest.mark.slow
def test_table_is_deterministic_and_reads_nan_and_null_alike(tmp_path: Path) -> None:
    """The table a run writes (from its summary in memory: tuples, NaN) is the table rebuilt
    from summary.json (lists, null), whatever order the stored objects' keys are in, and in a
    fresh interpreter under other hash seeds (no set or hash order reaches the bytes)."""
    _, summary = synthetic_run()
    raw = dict(summary)
    raw["controllers"] = {k: dict(v) for k, v in summary["controllers"].items()}
    raw["controllers"]["hftpc"]["metrics"] = {
        **summary["controllers"]["hftpc"]["metrics"],
        "convergence_time_s": float("nan"),
    }
    written = table_markdown(raw, raw["meta"])
    stored = json.dumps(json_safe(raw), allow_nan=False)
    loaded = json.loads(stored)
    assert loaded["controllers"]["hftpc"]["metrics"]["convergence_time_s"] is None
    assert table_markdown(loaded, loaded["meta"]) == written
    reordered = _reversed_keys(loaded)
    reordered["controllers"] = {n: reordered["controllers"][n] for n in loaded["controllers"]}
    assert list(reordered["meta"]) == list(reversed(list(loaded["meta"])))
    assert table_markdown(reordered, reordered["meta"]) == written
    (tmp_path / "summary.json").write_text(stored, encoding="utf-8")
    for seed in ("0", "1"):
        assert _table_in_a_fresh_interpreter(tmp_path / "summary.json", seed) == written
    row = next(
        x for x in table_markdown(loaded, {}).splitlines() if "Convergence time (s)" in x
    )
    assert row.split("|")[2].strip() == "—"


def test_table_shows_dissertation_columns_and_unit() -> None:
    _, summary = synthetic_run()
    meta = {**summary["meta"], "dissertation_table": DISSERTATION, "output_unit": "m"}
    md = table_markdown(summary, meta)
    header = next(line for line in md.splitlines() if line.startswith("| Comparison results"))
    assert "Dissertation: MPC (QP)" in header and "Dissertation: HFTPC" in header
    assert "| Chattering interval of position (m) |" in md
    assert "(rad)" not in md.split("## Findings")[0].split("¹ The dissertation")[0]
    conv = next(line for line in md.splitlines() if line.startswith("| Convergence time (s)"))
    assert conv.rstrip().endswith("| 0.8 | 0.2 |")
    assert "parameters are lost" in md


def test_findings_follow_the_numbers_either_way() -> None:
    _, slow_hftpc = synthetic_run(hftpc_ms=4.0, qp_ms=1.0)
    _, fast_hftpc = synthetic_run(hftpc_ms=0.5, qp_ms=2.0)
    assert "Per solved step, qp-mpc is faster" in table_markdown(slow_hftpc, META)
    md = table_markdown(fast_hftpc, META)
    assert "Per solved step, hftpc is faster" in md
    ratio = next(line for line in md.splitlines() if line.startswith(f"| {RATIO_ROW}"))
    assert "| 0.254 |" in ratio  # median step 0.51 / 2.01 (warm-up excluded)


def test_a_failed_design_reads_as_failed_not_as_zero_counts() -> None:
    summary = {"scenario": "s", "controllers": {
        "hftpc-offline": {"status": "failed", "run_status": "design_failed", "steps_run": 0,
                          "steps_total": 10, "failed_steps": 0, "uncertified_steps": 0,
                          "metrics": {}, "timing": {}},
        "qp-mpc": {"status": "ok", "run_status": "ok", "steps_run": 10, "steps_total": 10,
                   "failed_steps": 0, "uncertified_steps": 0, "metrics": {},
                   "timing": {"step_ms": {"median": 0.1, "n": 9}, "deadline_misses": 0}}}}
    rows = dict(table_rows(summary, {}))
    assert rows["Failed steps"] == ["—", "0"] and rows["Uncertified steps"] == ["—", "0"]
    assert rows["Deadline misses (step > Ts)"] == ["—", "0"]
    assert rows["Run status (steps run / total)"][0] == "failed, design_failed (0 / 10)"


def test_table_intervals_read_low_then_high() -> None:
    """Every interval row reads 'lo ~ hi' whatever order the numbers are stored in: the
    chattering intervals from summary.json's [lo, hi], and the faulty-case convergence
    time from the per-phase times (stored in phase order, here the slower phase first)."""
    import copy

    _, summary = synthetic_run()
    s = copy.deepcopy(summary)
    for c in s["controllers"].values():
        c["metrics"]["convergence_time_faulty_per_phase_s"] = [1.0, 0.3]
        c["metrics"]["chattering_interval"] = [-0.1, 1.8]
        c["metrics"]["error_range"] = [-1.5, 0.6]
    rows = dict(table_rows(s, s["meta"]))
    assert rows["Convergence time, faulty case (s)"] == ["0.300 ~ 1.000"] * len(
        s["controllers"])
    err = next(v for k, v in rows.items() if k.startswith("Error dynamics"))
    assert err == ["-1.500 ~ 0.600"] * len(s["controllers"])
    for name, cells in rows.items():  # no interval anywhere reads high ~ low
        for cell in cells:
            if " ~ " in cell:
                lo, hi = (float(v.replace("−", "-").split()[0]) for v in cell.split(" ~ "))
                assert lo <= hi, (name, cell)
