"""`hftpc-bench sweep`: sweep-file validation, points and seeds, executors agree, resume.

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

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import InputError
from hftpc_bench.studies.sweep.driver import (
    TIMING_PREFIXES,
    Axis,
    apply_override,
    build_report,
    load_sweep,
    parse_key_path,
)

from .conftest import ROOT, SLOW_QP_MPC_PLUGIN, scenario_path

KOTHARE = scenario_path("kothare1996_constrained")
ARM = scenario_path("hybrid_arm")


def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _tiny(tmp_path: Path, name: str = "tiny", extra: str = "") -> Path:
    """2 x 1 grid on the parameter range, both controllers, 15 steps: 4 short tasks."""
    return _write(tmp_path / f"{name}.yaml", f"""\
name: {name}
base: {KOTHARE}
controllers: [hftpc, qp-mpc]
steps: 15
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


# ----------------------------------------------------------------------------- pure parts


def test_key_paths_parse_and_apply():
    assert parse_key_path("faults[2].magnitude") == ("faults", 2, "magnitude")
    assert parse_key_path("model.modes[0].A[1][0]") == ("model", "modes", 0, "A", 1, 0)
    assert parse_key_path("controllers.qp-mpc.horizon") == ("controllers", "qp-mpc", "horizon")
    for bad in ("", "faults[x].onset", "a..b", "faults[-1]"):
        with pytest.raises(ValueError):
            parse_key_path(bad)
    doc = {"faults": [{"onset": 1.0}], "plant": {"parameters": {}}}
    apply_override(doc, ("faults", 0, "onset"), 2.5)
    apply_override(doc, ("plant", "parameters", "mass_scale"), 1.1)  # a new leaf is allowed
    assert doc == {"faults": [{"onset": 2.5}], "plant": {"parameters": {"mass_scale": 1.1}}}
    with pytest.raises(ValueError, match=r"'faults\[3\]' does not exist: 'faults' has 1"):
        apply_override(doc, ("faults", 3, "onset"), 1.0)
    with pytest.raises(ValueError, match="'plantz' is not in the base scenario"):
        apply_override(doc, ("plantz", "x"), 1.0)


def test_axis_cells_have_one_type_per_column():
    assert [Axis("k", ("k",), "grid", (1, 2.5), 0).cell(v) for v in (1, 2.5)] == [1.0, 2.5]
    assert Axis("k", ("k",), "grid", (1, 2), 0).cell(2) == 2
    assert Axis("k", ("k",), "grid", ("a", "b"), 0).cell("a") == "a"
    mixed = Axis("k", ("k",), "random", ("a", 1, [1, 2]), 0)
    assert [mixed.cell(v) for v in mixed.values] == ['"a"', "1", "[1, 2]"]


@pytest.mark.slow
def test_points_seeds_and_task_ids(tmp_path):
    f = _write(tmp_path / "mc.yaml", f"""\
name: mc
base: {ARM}
controllers: [hftpc, qp-mpc]
seed: 5
set: {{controllers.hftpc.delay_method: lk}}
axes:
  - key: faults[2].magnitude
    values: [0.35, 0.55]
  - key: plant.parameters.mass_scale
    random: {{low: 0.9, high: 1.1, count: 3}}
  - key: faults[1].onset
    random: {{choices: [1.2, 1.6], count: 3}}
""")
    sw = load_sweep(f)
    assert len(sw.points) == 2 * 3 and len(sw.tasks) == 12
    assert sw.fixed == ((("controllers", "hftpc", "delay_method"), "lk"),)
    masses = sw.axes[1].values
    assert len(masses) == 3 and all(0.9 <= m <= 1.1 for m in masses)
    assert set(sw.axes[2].values) <= {1.2, 1.6}
    # every grid value meets the same Monte Carlo samples (common random numbers)
    assert [p.values[1] for p in sw.points[:3]] == [p.values[1] for p in sw.points[3:]]
    # per-point seeds: SeedSequence(master).spawn(n_points); shared by both controllers
    by_ctrl = {c: [t.point.seed for t in sw.tasks if t.controller == c]
               for c in sw.controllers}
    assert by_ctrl["hftpc"] == by_ctrl["qp-mpc"]
    assert len(set(by_ctrl["hftpc"])) == 6
    expect = np.random.SeedSequence(5).spawn(6)[4].generate_state(1, dtype=np.uint64)[0] >> 1
    assert sw.points[4].seed == int(expect)
    # stable ids: same file -> same ids and draws; other steps -> other ids
    again = load_sweep(f)
    assert [t.task_id for t in again.tasks] == [t.task_id for t in sw.tasks]
    assert again.axes[1].values == masses
    assert len({t.task_id for t in sw.tasks}) == 12
    assert not {t.task_id for t in load_sweep(f, steps=50).tasks} & {t.task_id for t in sw.tasks}


def test_seed_axis_is_the_point_seed(tmp_path):
    f = _write(tmp_path / "s.yaml", f"""\
name: s
base: {KOTHARE}
controllers: [qp-mpc]
axes:
  - key: seed
    values: [3, 4]
""")
    sw = load_sweep(f)
    assert sw.seed_from_axis and [p.seed for p in sw.points] == [3, 4]


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("body, where, what", [
    ("controllers: [qp-mpc]\naxes:\n  - key: seed\n    valuez: [1]\n",
     ":6, key 'axes[0].valuez'", "unknown key 'valuez' (did you mean 'values'?)"),
    ("controllers: [qp-mpc]\nworkers: 2\naxes:\n  - key: seed\n    values: [1]\n",
     ":4, key 'workers'", "unknown key 'workers'"),
    ("controllers: [qp-mpc]\naxes:\n  - key: faults[7].magnitude\n    values: [0.3]\n",
     ":5, key 'axes[0].key'", "'faults[7]' does not exist: 'faults' has 3 entries"),
    ("controllers: [qp-mpc]\naxes:\n  - key: plant.parameterz.m\n    values: [1.0]\n",
     ":5, key 'axes[0].key'", "'plant.parameterz' is not in the base scenario"),
    ("controllers: [qp-mpc]\naxes:\n  - key: faults[2].magnitude\n    values: [0.3, 1.5]\n",
     ":6, key 'axes[0].values[1]'",
     "axis 'faults[2].magnitude' = 1.5 makes the scenario invalid: "),
    ("controllers: [qp-mpc]\naxes:\n  - key: plant.parameters.mass_scal\n    values: [1.0]\n",
     ":6, key 'axes[0].values[0]'", "unknown parameter(s) mass_scal"),
    ("controllers: [qp-mpc, lqr]\naxes:\n  - key: seed\n    values: [1]\n",
     ":3, key 'controllers[1]'", "unknown controller 'lqr'"),
    ("controllers: [qp-mpc]\naxes:\n  - key: seed\n"
     "    random: {low: 0, high: 9, integer: true, count: 2}\n"
     "  - key: faults[0].magnitude\n    random: {low: 0, high: 0.5, count: 3}\n",
     ":8, key 'axes[1].random.count'", "need the same count"),
])
@pytest.mark.slow
def test_bad_sweep_file_exits_2_and_runs_nothing(tmp_path, body, where, what):
    f = _write(tmp_path / "bad.yaml", f"name: bad\nbase: {ARM}\n{body}")
    out = tmp_path / "out"
    res = CliRunner().invoke(app, ["sweep", str(f), "--out", str(out), "--workers", "1"])
    assert res.exit_code == 2, res.output
    assert f"{f}{where}" in res.stderr, res.stderr
    assert what in res.stderr, res.stderr
    assert "Traceback" not in res.output
    assert not out.exists()


def test_invalid_value_names_sweep_and_scenario(tmp_path):
    f = _write(tmp_path / "bad.yaml", f"""\
name: bad
base: {ARM}
controllers: [qp-mpc]
axes:
  - key: model.delay.max
    values: [2, 1]
""")
    with pytest.raises(InputError) as info:
        load_sweep(f)
    msg = str(info.value)
    assert msg.startswith(f"{f}:6, key 'axes[0].values[1]': axis 'model.delay.max' = 1")
    assert f"{ARM}:" in msg and "outside the model's bounds" in msg


@pytest.mark.slow
def test_axes_are_validated_together(tmp_path):
    """Only the combination decides: onset 4.0 is fine with end 5.0, though not with 3.8."""
    def sweep(onsets: str, ends: str) -> Path:
        return _write(tmp_path / "pair.yaml", f"""\
name: pair
base: {ARM}
controllers: [qp-mpc]
axes:
  - key: faults[1].onset
    values: {onsets}
  - key: faults[1].end
    values: {ends}
""")

    assert len(load_sweep(sweep("[4.0]", "[5.0]")).points) == 1
    with pytest.raises(InputError) as info:  # (2.0, 1.8): each alone is valid, not both
        load_sweep(sweep("[1.0, 2.0]", "[1.8, 3.0]"))
    msg = str(info.value)
    assert ":4, key 'axes'" in msg
    assert "the point faults[1].onset = 2.0, faults[1].end = 1.8 makes" in msg
    assert "fault end must be after its onset" in msg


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
    deadline = time.monotonic() + 60
    while not list(parts.glob("*.parquet")):
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "no part file within 60 s"
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 3, err
    assert "interrupted" in err and "of 5 tasks done" in err and "--resume" in err
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in parts.glob("*.parquet")}
    assert 1 <= len(before) < 5
    assert json.loads((out / "manifest.json").read_text())["status"] == "interrupted"

    done = subprocess.run(cmd + ["--resume"], cwd=ROOT, env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    after = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in parts.glob("*.parquet")}
    assert len(after) == 5
    for name, stamp in before.items():
        assert after[name] == stamp, f"{name} was rewritten"
    df = pd.read_parquet(out / "tasks.parquet")
    assert len(df) == 5 and df["success"].all()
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
steps: 10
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


@pytest.mark.slow
@pytest.mark.parametrize("path", sorted((ROOT / "sweeps").glob("*.yaml")), ids=lambda p: p.name)
def test_shipped_sweeps_load(path: Path):
    sweep = load_sweep(path)
    assert sweep.points and sweep.controllers
    if path.name == "pendulum_reblend.yaml":  # the tolerance study: one seed for all points
        assert {pt.seed for pt in sweep.points} == {0} and len(sweep.points) == 4
