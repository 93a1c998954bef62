"""Issue 27: a run whose results could not be written (a full disk) keeps its flushed rows,
the write error names the file, and `report` rebuilds the run from steps.partial/."""

from __future__ import annotations

import errno
import json
from pathlib import Path

import pandas as pd
import pytest

from benchmarks import hostile
from hftpc_bench.loop import closed_loop
from hftpc_bench.spec.scenario import load_scenario
from hftpc_bench.studies.recover import needs_recovery, recover_run
from hftpc_bench.studies.run import run_scenario


def test_a_full_disk_then_report_rebuilds_the_flushed_steps(tmp_path, monkeypatch):
    monkeypatch.setattr(closed_loop, "FLUSH_STEPS", 10)
    monkeypatch.setattr(closed_loop, "FLUSH_MIN_SECONDS", 0.0)
    real = pd.DataFrame.to_parquet

    def full(df, path, *args, **kwargs):
        if Path(path).name.startswith(".steps.parquet"):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(df, path, *args, **kwargs)

    monkeypatch.setattr(pd.DataFrame, "to_parquet", full)
    sc = load_scenario(tmp_path / hostile.w(tmp_path, "s.yaml", hostile.tiny(steps=45)))
    with pytest.raises(OSError) as info:
        run_scenario(sc, ["qp-mpc"], out=tmp_path / "o", plots=False)
    assert "steps.parquet" in str(info.value) and "No space left" in str(info.value)
    monkeypatch.setattr(pd.DataFrame, "to_parquet", real)
    d = tmp_path / "o"
    assert json.loads((d / "manifest.json").read_text())["status"] == "failed"
    assert needs_recovery(d)
    out = recover_run(d, plots=False)
    assert out["recovered"] == {"qp-mpc": 40}  # flushed every 10 steps: 5 of 45 lost
    summary = json.loads((d / "summary.json").read_text())
    assert summary["status"] == "incomplete"
    assert summary["controllers"]["qp-mpc"]["steps_run"] == 40
    assert json.loads((d / "manifest.json").read_text())["status"] == "incomplete"
    assert len(pd.read_parquet(d / "steps.parquet")) == 40
    assert not needs_recovery(d)
