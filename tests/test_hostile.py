"""Issue 18: every hostile input of benchmarks/hostile.py through the real command line (no
traceback, exit 0/2/3 as documented, nothing outside the output root), plus the pieces in
process: chunked flushing, the writer lock, guarded post-processing, the resource guard."""

from __future__ import annotations

import pandas as pd
import pytest

from benchmarks import hostile
from benchmarks import hostile_reliability as more
from hftpc_bench.errors import InputError
from hftpc_bench.loop import closed_loop as simulate
from hftpc_bench.spec.scenario import load_scenario_text
from hftpc_bench.storage.run_dir import DirLock, writer_state
from hftpc_bench.studies import run as runner
from hftpc_bench.studies.run import run_scenario


@pytest.mark.hostile
@pytest.mark.slow
@pytest.mark.parametrize("case", hostile.CASES, ids=[c.label for c in hostile.CASES])
def test_hostile_input_is_handled_cleanly(case, tmp_path):
    verdict, detail = hostile.try_case(case, tmp_path)
    assert verdict == "", detail


@pytest.mark.hostile
@pytest.mark.slow
@pytest.mark.parametrize("case", more.CASES, ids=[c.label for c in more.CASES])
def test_issue_27_case_is_handled_cleanly(case, tmp_path):
    verdict, detail = hostile.try_case(case, tmp_path)
    assert verdict == "", detail


@pytest.mark.hostile
@pytest.mark.slow
@pytest.mark.parametrize("label, fn", more.FUNCTIONS, ids=[lb for lb, _ in more.FUNCTIONS])
def test_issue_27_multi_process_case(label, fn, tmp_path):
    verdict, detail = fn(tmp_path)
    assert verdict == "", detail


@pytest.mark.hostile
@pytest.mark.slow
def test_two_writers_into_one_directory(tmp_path):
    verdict, detail = hostile.race_case(tmp_path)
    assert verdict == "", detail


@pytest.mark.hostile
@pytest.mark.slow
def test_sigkill_keeps_the_flushed_steps_and_says_so(tmp_path):
    verdict, detail = hostile.sigkill_case(tmp_path)
    assert verdict == "", detail


def test_flushed_chunks_are_the_final_rows(tmp_path, monkeypatch):
    """The chunks handed out while the loop runs equal the rows of the finished run."""
    monkeypatch.setattr(simulate, "FLUSH_STEPS", 7)
    monkeypatch.setattr(simulate, "FLUSH_MIN_SECONDS", 0.0)
    monkeypatch.setattr(simulate, "FLUSH_SECONDS", 3600.0)
    sc = load_scenario_text(hostile.tiny(steps=30))
    chunks = []
    run = simulate.simulate_controller(sc, "qp-mpc", flush=lambda a, b, cols: chunks.append(
        simulate.rows_frame("qp-mpc", cols, a, b)))
    assert [len(c) for c in chunks] == [7, 7, 7, 7]  # the last 2 rows come with the end
    got = pd.concat(chunks, ignore_index=True)
    pd.testing.assert_frame_equal(got, run.frame().iloc[:28].reset_index(drop=True))


def test_a_held_lock_names_its_holder_and_a_dead_one_is_crashed(tmp_path):
    lock = DirLock(tmp_path / "writer.lock", "the run directory")
    assert writer_state(tmp_path)[0] == "running"
    with pytest.raises(InputError, match="another process"):
        DirLock(tmp_path / "writer.lock", "the run directory")
    lock.release()
    assert writer_state(tmp_path) == ("none", None)
    (tmp_path / "writer.lock").write_text("4242 host time\n")  # left by a killed writer
    assert writer_state(tmp_path) == ("crashed", "4242")


@pytest.mark.slow
def test_a_failing_metric_keeps_the_steps(tmp_path, monkeypatch):
    def broken(*a, **k):
        raise ValueError("amplitude must be finite; got inf")

    monkeypatch.setattr(runner, "summarize_controller", broken)
    sc = load_scenario_text(hostile.tiny(steps=10))
    out = run_scenario(sc, ["qp-mpc"], out=tmp_path / "r", plots=False)
    assert out.status == "incomplete"
    assert len(pd.read_parquet(tmp_path / "r" / "steps.parquet")) == 10
    import json

    man = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert man["status"] == "incomplete" and "amplitude must be finite" in man["errors"][0]
    assert not (tmp_path / "r" / "writer.lock").exists()


@pytest.mark.slow
def test_memory_limit_is_overridable(monkeypatch):
    text = hostile.big_model(60)
    with pytest.raises(InputError, match="HFTPC_BENCH_MAX_MEMORY_GB"):
        load_scenario_text(text)
    monkeypatch.setenv("HFTPC_BENCH_MAX_MEMORY_GB", "20")
    assert load_scenario_text(text).model.n == 60


@pytest.mark.slow
def test_a_full_disk_while_drawing_leaves_no_half_figure(tmp_path, monkeypatch):
    """ENOSPC while a figure is written: no 0-byte PNG, the steps stay, the run is marked."""
    import errno
    import json

    from hftpc_bench.storage import run_dir as results

    real = results.write_atomic

    def full(path, data):
        if str(path).endswith(".png"):
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data)

    monkeypatch.setattr(results, "write_atomic", full)
    sc = load_scenario_text(hostile.tiny(steps=10))
    out = run_scenario(sc, ["qp-mpc"], out=tmp_path / "r", plots=True)
    assert out.status == "incomplete" and "No space left" in out.errors[0]
    assert not list((tmp_path / "r").rglob("*.png"))
    assert len(pd.read_parquet(tmp_path / "r" / "steps.parquet")) == 10
    assert json.loads((tmp_path / "r" / "manifest.json").read_text())["status"] == "incomplete"


@pytest.mark.slow
def test_a_failed_sweep_session_is_not_left_running(tmp_path, monkeypatch):
    import json

    from hftpc_bench.studies.sweep import driver as sweep_mod
    from hftpc_bench.studies.sweep.spec import load_sweep

    (tmp_path / "base.yaml").write_text(hostile.tiny(steps=6))
    (tmp_path / "sw.yaml").write_text("name: sw\nbase: base.yaml\ncontrollers: [qp-mpc]\n"
                                      "axes:\n  - key: seed\n    values: [1]\n")
    sw = load_sweep(tmp_path / "sw.yaml")

    def broken(*a, **k):
        raise InputError("corrupt part", file="x.parquet")

    monkeypatch.setattr(sweep_mod, "consolidate", broken)
    with pytest.raises(InputError):
        sweep_mod.run_sweep(sw, workers=1, out=tmp_path / "s")
    man = json.loads((tmp_path / "s" / "manifest.json").read_text())
    assert man["status"] == "failed" and man["sessions"][-1]["status"] == "failed"
    assert not (tmp_path / "s" / "writer.lock").exists()


def test_an_unforeseen_error_is_one_line_and_exit_3(monkeypatch, capsys):
    """The CLI's last net: an exception nobody foresaw prints no traceback."""
    import sys

    from hftpc_bench import cli

    def boom(*a, **k):
        raise RuntimeError("unforeseen")

    monkeypatch.setattr("hftpc_bench.spec.scenario.load_scenario", boom)
    monkeypatch.setattr(sys, "argv", ["hftpc-bench", "validate", "x.yaml"])
    with pytest.raises(SystemExit) as exc:
        cli.main()
    assert exc.value.code == 3
    err = capsys.readouterr().err
    assert "internal error" in err and "RuntimeError: unforeseen" in err
    assert "Traceback" not in err


@pytest.mark.slow
def test_flushing_is_timed_apart_and_rate_limited(tmp_path, monkeypatch):
    """Flushes are their own part of the wall time, and never closer than FLUSH_MIN_SECONDS."""
    import time

    monkeypatch.setattr(simulate, "FLUSH_STEPS", 1)
    monkeypatch.setattr(simulate, "FLUSH_MIN_SECONDS", 3600.0)
    sc = load_scenario_text(hostile.tiny(steps=30))
    calls = []

    def slow(a, b, cols):
        calls.append((a, b))
        time.sleep(0.05)

    monkeypatch.setattr(simulate, "FLUSH_SECONDS", 0.0)  # the time rule alone: every step
    run = simulate.simulate_controller(sc, "qp-mpc", flush=slow)
    assert len(calls) == 30 and run.flush_s >= 30 * 0.05
    assert run.harness_s < run.flush_s  # the sleeps are not counted as harness
    calls.clear()
    monkeypatch.setattr(simulate, "FLUSH_SECONDS", 3600.0)
    simulate.simulate_controller(sc, "qp-mpc", flush=slow)
    assert calls == []  # FLUSH_STEPS is due every step, but the minimum interval holds it
