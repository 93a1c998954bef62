"""Issue 27: a signal that arrives while the results are written, after every loop finished,
does not make a complete run read "stopped by signal"."""

from __future__ import annotations

import json
import os
import signal

from benchmarks import hostile
from hftpc_bench.reporting import rebuild
from hftpc_bench.spec.scenario import load_scenario
from hftpc_bench.studies.run import run_scenario


def test_sigterm_during_the_final_writes_keeps_the_run_complete(tmp_path, monkeypatch):
    real = rebuild.write_report

    def late_signal(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)  # the run's handler only records it
        return real(*args, **kwargs)

    monkeypatch.setattr(rebuild, "write_report", late_signal)
    sc = load_scenario(tmp_path / hostile.w(tmp_path, "s.yaml", hostile.tiny()))
    out = run_scenario(sc, ["qp-mpc"], out=tmp_path / "o", plots=False)
    m = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert out.status == "complete" and m["status"] == "complete"
    assert m["stop_reason"] is None and "SIGTERM" in m["signal_while_writing"]
