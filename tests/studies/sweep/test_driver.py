"""`hftpc-bench sweep` end to end: executors agree, the sweep directory, force, resume.

The closed-loop tests use the small Kothare (1996) validation scenario with a few steps, so
the whole file stays well under a minute and a half.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.studies.sweep.driver import build_report
from hftpc_bench.studies.sweep.store import TIMING_PREFIXES

from ...conftest import ROOT, SLOW_QP_MPC_PLUGIN, scenario_path

KOTHARE = scenario_path("kothare1996_constrained")


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _tiny(tmp_path: Path, name: str = "tiny", extra: str = "") -> Path:
    """2 x 1 grid on the parameter range, both controllers, 45 steps: 4 short tasks (4.5 s:
    settled into the band, so a success in docs/benchmark-sets.md's meaning)."""
    return _write(tmp_path / f"{name}.yaml", f"""\
name: {name}
base: {KOTHARE}
controllers: [hftpc, qp-mpc]
steps: 45
seed: 11
{extra}axes:
  - key: plant.parameter.range
    values: [[0.1, 10.0], [0.5, 5.0]]
  - key: initial.x0
    values: [[1.0, 0.0]]
""")


def _results(out: Path) -> pd.DataFrame:
    """tasks.parquet without the columns that measure time."""
    df = pd.read_parquet(out / "tasks.parquet")
    keep = [c for c in df.columns if not c.startswith(TIMING_PREFIXES)]
    return df[keep].sort_values("task_id").reset_index(drop=True)



def test_scheduler_without_distributed_exits_2(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["sweep", str(_tiny(tmp_path)), "--scheduler", "local",
                                   "--out", str(out)])
    assert res.exit_code == 2
    assert "install the extra: pip install -e .[distributed]" in res.stderr
    assert not out.exists()


# ----------------------------------------------------------------------------- running


@pytest.fixture(scope="module")
def local_run(tmp_path_factory) -> Path:
    """The tiny sweep on 2 local worker processes (shared by the tests below)."""
    tmp = tmp_path_factory.mktemp("local")
    out = tmp / "out"
    res = CliRunner().invoke(app, ["sweep", str(_tiny(tmp)), "--workers", "2", "--out",
                                   str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.slow
def test_local_run_writes_the_sweep_directory(local_run):
    out = local_run
    parts = sorted(p.name for p in (out / "parts").glob("*.parquet"))
    assert len(parts) == 4
    df = pd.read_parquet(out / "tasks.parquet")
    assert len(df) == 4 and set(df["controller"]) == {"hftpc", "qp-mpc"}
    assert df["success"].all(), df[["task_id", "status", "message"]]
    for col in ("task_id", "point", "seed", "axis.plant.parameter.range", "status",
                "metrics.iae", "timing.step_ms.median", "failed_steps", "uncertified_steps",
                "task_wall_s"):
        assert col in df.columns, col
    # same point -> same seed for both controllers
    seeds = df.groupby("point")["seed"].nunique()
    assert (seeds == 1).all()
    agg = json.loads((out / "aggregate.json").read_text())
    assert agg["complete"] and agg["tasks_done"] == 4
    for c in ("hftpc", "qp-mpc"):
        e = agg["controllers"][c]
        assert e["success_rate"] == 1.0
        assert set(e["metrics"]["metrics.iae"]) == {"median", "p10", "p90", "n"}
        assert e["step_ms_median_sgm"] > 0
    assert agg["figures"] and all((out / f).is_file() for f in agg["figures"])
    md = (out / "aggregate.md").read_text()
    assert "success rate" in md and "| IAE |" in md and "metrics.iae" not in md
    assert md.count("### Point ") == 2 and "### Point 0: `plant.parameter.range` = " in md
    man = json.loads((out / "manifest.json").read_text())
    assert man["status"] == "complete" and man["n_tasks"] == 4 and man["sweep_hash"]
    assert man["sessions"][-1]["workers"] == 2 and "processes" in man["sessions"][-1]["executor"]
    assert "versions" in man and "cpu_model" in man
    # consolidating again from the parts alone gives the same table
    again = build_report(out, figures=False)
    assert again["tasks_done"] == 4


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_results(local_run, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "dask"
    res = CliRunner().invoke(app, ["sweep", str(_tiny(tmp_path)), "--scheduler", "local",
                                   "--workers", "2", "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    a, b = _results(local_run), _results(out)
    assert list(a["task_id"]) == list(b["task_id"])
    assert set(a.columns) == set(b.columns), set(a.columns) ^ set(b.columns)
    pd.testing.assert_frame_equal(a, b, check_exact=False, rtol=1e-9, atol=1e-12)
    man = json.loads((out / "manifest.json").read_text())
    assert "dask LocalCluster" in man["sessions"][-1]["executor"]


@pytest.mark.slow
def test_existing_directory_needs_resume(local_run):
    res = CliRunner().invoke(app, ["sweep", str(local_run.parent / "tiny.yaml"), "--out",
                                   str(local_run)])
    assert res.exit_code == 2 and "--resume" in res.stderr


@pytest.mark.slow
def test_force_starts_the_sweep_anew(local_run, tmp_path):
    import shutil

    out = tmp_path / "again"
    shutil.copytree(local_run, out)
    stray = out / "parts" / "stale-task.parquet"
    shutil.copy(next((out / "parts").glob("*.parquet")), stray)
    res = CliRunner().invoke(app, ["sweep", str(local_run.parent / "tiny.yaml"), "--out",
                                   str(out), "--force", "--workers", "1", "--quiet"])
    assert res.exit_code == 0, res.output
    assert not stray.exists() and len(list((out / "parts").glob("*.parquet"))) == 4
    assert json.loads((out / "manifest.json").read_text())["status"] == "complete"
    res = CliRunner().invoke(app, ["sweep", str(local_run.parent / "tiny.yaml"), "--out",
                                   str(out), "--force", "--resume"])
    assert res.exit_code == 2 and "pass one" in res.stderr


@pytest.mark.slow
def test_sigterm_then_resume_keeps_finished_parts(tmp_path):
    """Kill the sweep after its first part appears; --resume runs only the rest."""
    f = _write(tmp_path / "slow.yaml", f"""\
name: slow
base: {KOTHARE}
controllers: [qp-mpc]
steps: 20
seed: 3
axes:
  - key: seed
    values: [1, 2, 3, 4, 5]
""")
    out = tmp_path / "out"
    # a plugin qp-mpc that busy-waits 40 ms per step (tests/plugins/slow_qp_mpc.py)
    env = dict(os.environ, HFTPC_BENCH_PLUGINS=str(SLOW_QP_MPC_PLUGIN), SLOW_QP_MPC_S="0.04",
               MPLBACKEND="Agg")
    cmd = [sys.executable, "-m", "hftpc_bench.cli", "sweep", str(f), "--workers", "1",
           "--out", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    parts = out / "parts"
    # a guard against a hang, not a speed check: on a loaded 2-core machine the first part
    # has taken over 60 s (a CPU-bound sweep worker among a dozen runnable processes)
    deadline = time.monotonic() + 600
    while not list(parts.glob("*.parquet")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no part file within 600 s"
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 3, err
    assert "interrupted" in err and "of 5 tasks done" in err and "--resume" in err
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in parts.glob("*.parquet")}
    assert 1 <= len(before) < 5
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"

    done = subprocess.run(cmd + ["--resume"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    after = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in parts.glob("*.parquet")}
    assert len(after) == 5
    for name, stamp in before.items():
        assert after[name] == stamp, f"{name} was rewritten"
    df = pd.read_parquet(out / "tasks.parquet")
    # every task ran to its end (20 steps are too short to settle: not a "success")
    assert len(df) == 5 and (df["run_status"] == "ok").all()
    sessions = json.loads((out / "manifest.json").read_text())["sessions"]
    assert [s["status"] for s in sessions] == ["interrupted", "complete"]
    assert sessions[1]["tasks_skipped"] == len(before)
    assert sessions[1]["tasks_run"] == 5 - len(before)


@pytest.mark.slow
def test_resume_reruns_failed_tasks_only(tmp_path):
    """A task whose worker raised is stored as <id>.error.parquet and run again on resume."""
    f = _write(tmp_path / "two.yaml", f"""\
name: two
base: {KOTHARE}
controllers: [qp-mpc]
steps: 45
axes:
  - key: seed
    values: [1, 2]
""")
    out = tmp_path / "out"
    args = ["sweep", str(f), "--workers", "1", "--out", str(out), "--quiet"]
    assert CliRunner().invoke(app, args).exit_code == 0
    good, bad = sorted((out / "parts").glob("*.parquet"))
    row = pd.read_parquet(bad).assign(status="error", success=False, message="RuntimeError: x")
    row.to_parquet(bad.with_name(bad.name.replace(".parquet", ".error.parquet")), index=False)
    bad.unlink()
    agg = build_report(out, figures=False)  # consolidates the parts, error parts included
    assert agg["tasks_done"] == 2 and agg["controllers"]["qp-mpc"]["success"] == 1
    assert sorted(pd.read_parquet(out / "tasks.parquet")["status"]) == ["error", "ok"]
    stamp = good.stat().st_mtime_ns
    res = CliRunner().invoke(app, args + ["--resume"])
    assert res.exit_code == 0, res.output
    assert bad.exists() and not list((out / "parts").glob("*.error.parquet"))
    assert good.stat().st_mtime_ns == stamp
    assert pd.read_parquet(out / "tasks.parquet")["success"].all()
    # resuming a complete sweep runs nothing and only rebuilds the report
    res = CliRunner().invoke(app, args + ["--resume"])
    assert res.exit_code == 0
    assert json.loads((out / "manifest.json").read_text())["sessions"][-1]["tasks_run"] == 0
