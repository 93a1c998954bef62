"""The comparison run end to end: the run directory, its keys, the table, the report."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.spec.scenario import load_scenario
from hftpc_bench.studies.run import run_scenario
from tests.conftest import SCENARIOS, SEED_SCENARIOS

pytestmark = pytest.mark.slow  # closed loops of every seed scenario
TABLE_ROWS = ["Chattering interval of position", "Convergence time (s)",
              "Chattering interval, faulty case", "Convergence time, faulty case (s)",
              "Error dynamics"]
METRIC_KEYS = {"convergence_time_s", "convergence_time_faulty_s", "chattering_interval",
               "chattering_interval_faulty", "error_range", "iae", "ise", "max_violation"}


@pytest.fixture(scope="module")
def arm_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "arm"
    res = CliRunner().invoke(app, ["run", str(SCENARIOS / "hybrid_arm.yaml"), "--steps", "25",
                                   "--out", str(out), "--quiet"])
    assert res.exit_code == 0, res.output
    return out


def test_run_directory_has_every_output(arm_run):
    for name in ("manifest.json", "steps.parquet", "summary.json", "table.md", "report.html"):
        assert (arm_run / name).is_file(), name
    figs = {p.name for p in (arm_run / "figures").glob("*.png")}
    # the arm has one mode: no (flat) mode figure
    assert figs == {"outputs.png", "inputs.png", "errors.png", "faults.png", "timing.png",
                    "states.png", "detection.png", "certificate.png"}


def test_summary_has_both_controllers_with_contract_keys(arm_run):
    s = json.loads((arm_run / "summary.json").read_text())
    assert set(s["controllers"]) == {"hftpc", "qp-mpc"}
    for c in s["controllers"].values():
        assert c["status"] in ("ok", "diverged", "failed")
        assert METRIC_KEYS <= set(c["metrics"])
        for key in ("solve_ms", "step_ms"):
            assert {"median", "p95", "p99", "max"} <= set(c["timing"][key])
        assert isinstance(c["timing"]["deadline_misses"], int)
        assert isinstance(c["failed_steps"], int) and isinstance(c["uncertified_steps"], int)
        assert c["steps_run"] == 25


def test_table_has_table44_rows_and_timing_rows(arm_run):
    table = (arm_run / "table.md").read_text()
    for row in TABLE_ROWS:
        assert row in table
    assert "Step time median (ms)" in table and "Per-step time ratio hftpc / qp-mpc" in table
    assert "Dissertation" in table  # the arm shows the dissertation's column beside ours


def test_report_html_is_self_contained(arm_run):
    html = (arm_run / "report.html").read_text()
    assert "data:image/png;base64," in html
    for bad in ('src="http', "src='http", 'href="http', "href='http", "<script src"):
        assert bad not in html


def test_steps_parquet_rows_and_columns(arm_run):
    df = pd.read_parquet(arm_run / "steps.parquet")
    assert len(df) == 50 and set(df.controller) == {"hftpc", "qp-mpc"}
    for col in ("t", "mode", "r_0", "y_0", "x_0", "xhat_0", "u_0", "u_1", "fa_true_0",
                "fa_hat_0", "status", "certified", "solve_ms", "step_ms", "iterations"):
        assert col in df.columns
    assert df.loc[df.controller == "hftpc", "warmup"].sum() == 1


def test_report_rebuild_on_a_copy_is_byte_identical(arm_run, tmp_path):
    copy = tmp_path / "copy"
    shutil.copytree(arm_run, copy)
    (copy / "table.md").unlink()
    res = CliRunner().invoke(app, ["report", str(copy), "--no-plots"])
    assert res.exit_code == 0, res.output
    assert (copy / "table.md").read_bytes() == (arm_run / "table.md").read_bytes()


def test_same_seed_gives_identical_trajectories(tmp_path):
    sc = load_scenario(SCENARIOS / "fuzzy_pendulum.yaml")
    a = run_scenario(sc, ["qp-mpc"], out=tmp_path / "a", steps=40, plots=False)
    b = run_scenario(sc, ["qp-mpc"], out=tmp_path / "b", steps=40, plots=False)
    da, db = (pd.read_parquet(r.run_dir / "steps.parquet") for r in (a, b))
    cols = [c for c in da.columns if c.startswith(("x_", "u_", "y_", "xhat_", "fa_hat_"))]
    np.testing.assert_array_equal(da[cols].to_numpy(), db[cols].to_numpy())
    c = run_scenario(sc, ["qp-mpc"], out=tmp_path / "c", steps=40, seed=1, plots=False)
    dc = pd.read_parquet(c.run_dir / "steps.parquet")
    assert not np.array_equal(da["y_0"].to_numpy(), dc["y_0"].to_numpy())


def test_controllers_see_the_same_plant_delays_and_noise(tmp_path):
    sc = load_scenario(SCENARIOS / "fuzzy_pendulum.yaml")
    out = run_scenario(sc, ["qp-mpc", "hftpc-offline"], out=tmp_path / "r", steps=30,
                       plots=False)
    df = pd.read_parquet(out.run_dir / "steps.parquet")
    a, b = (df[df.controller == n] for n in ("qp-mpc", "hftpc-offline"))
    np.testing.assert_array_equal(a["delay"].to_numpy(), b["delay"].to_numpy())
    # the first measurement (same x0, same noise draw) is identical
    assert a["y_0"].iloc[0] == b["y_0"].iloc[0]


@pytest.mark.parametrize("name", SEED_SCENARIOS)
def test_every_seed_scenario_runs_both_controllers(name, tmp_path):
    sc = load_scenario(SCENARIOS / f"{name}.yaml")
    out = run_scenario(sc, None, out=tmp_path / name, steps=12, plots=False)
    assert out.status == "complete"
    df = pd.read_parquet(out.run_dir / "steps.parquet")
    for name, c in out.summary["controllers"].items():
        assert c["steps_run"] == 12 and sum(c["status_counts"].values()) == 12
        rows = df[df.controller == name]
        if name == "hftpc":  # every step is certified or counted as uncertified
            assert rows["certified"].isin([0.0, 1.0]).all()
            assert c["uncertified_steps"] == int((rows["certified"] == 0.0).sum())
        assert c["failed_steps"] == int(rows["failed"].sum())


def test_compare_two_runs(arm_run, tmp_path):
    res = CliRunner().invoke(app, ["compare", str(arm_run), str(arm_run)])
    assert res.exit_code == 0 and "B/A" in res.output and "| 1 |" in res.output


def test_run_hftpc_reproduces_kothare_1996_example_1(tmp_path):
    """Through the command line: gamma(0) and F(0) of the robust unconstrained case."""
    out = tmp_path / "angular"
    path = SCENARIOS / "validation" / "kothare1996_angular.yaml"
    res = CliRunner().invoke(app, ["run", str(path),
                                   "--controller", "hftpc", "--out", str(out), "--quiet",
                                   "--no-plots"])
    assert res.exit_code == 0, res.output
    df = pd.read_parquet(out / "steps.parquet")
    first = df.iloc[0]
    assert first["gamma"] == pytest.approx(0.006456, rel=1e-3)
    np.testing.assert_allclose(np.asarray(first["gain"], float), [-86.34, -14.92], rtol=1e-3)
    assert first["certified"] == 1.0 and first["vertex_set"]


def test_run_hftpc_constrained_kothare_case_settles_within_bounds(tmp_path):
    out = tmp_path / "constrained"
    res = CliRunner().invoke(app, ["run", str(SCENARIOS / "validation" /
                                              "kothare1996_constrained.yaml"),
                                   "--controller", "hftpc", "--out", str(out), "--quiet",
                                   "--no-plots"])
    assert res.exit_code == 0, res.output
    df = pd.read_parquet(out / "steps.parquet")
    assert df["u_0"].abs().max() <= 2.0 + 1e-9
    assert df["gamma"].iloc[0] == pytest.approx(33.887, rel=1e-3)
    outside = df.loc[df["x_0"].abs() >= 0.05, "t"]
    assert outside.max() == pytest.approx(3.7, abs=0.1 + 1e-9)  # |theta| < 0.05 from 3.8 s


def test_a_run_flushes_its_rows_through_its_own_flusher(tmp_path, monkeypatch):
    """run_scenario's own flusher (studies/run.py `_flusher`) writes each chunk the loop
    hands over to steps.partial/; read back as the run wrote them, the chunks are the first
    rows of the final steps.parquet, column for column."""
    from benchmarks import hostile
    from hftpc_bench.loop import closed_loop as simulate
    from hftpc_bench.spec.scenario import load_scenario_text
    from hftpc_bench.studies import run as runner

    monkeypatch.setattr(simulate, "FLUSH_STEPS", 7)
    monkeypatch.setattr(simulate, "FLUSH_MIN_SECONDS", 0.0)
    monkeypatch.setattr(simulate, "FLUSH_SECONDS", 3600.0)
    written: list[pd.DataFrame] = []
    own = runner._flusher

    def spy(run_dir, name):
        flush = own(run_dir, name)

        def recorded(start, stop, log):
            flush(start, stop, log)  # the run's own write ...
            path = run_dir / runner.PARTIAL_DIR / f"{name}-{start:09d}.parquet"
            written.append(pd.read_parquet(path))  # ... read back before it is cleaned up

        return recorded

    monkeypatch.setattr(runner, "_flusher", spy)
    sc = load_scenario_text(hostile.tiny(steps=30))
    out = run_scenario(sc, ["qp-mpc"], out=tmp_path / "r", plots=False)
    assert out.status == "complete"
    assert [len(c) for c in written] == [7, 7, 7, 7]  # the last 2 rows come with the end
    final = pd.read_parquet(tmp_path / "r" / "steps.parquet")
    got = pd.concat(written, ignore_index=True)
    pd.testing.assert_frame_equal(got, final.iloc[:28][got.columns].reset_index(drop=True),
                                  check_dtype=False)
    assert not (tmp_path / "r" / runner.PARTIAL_DIR).exists()  # removed once complete


def test_a_second_writer_is_refused_in_process(tmp_path):
    """The writer lock without a subprocess race: while a lock is held on the directory a
    run into it is refused (InputError naming the other process) and writes nothing; once
    released the run goes ahead."""
    from benchmarks import hostile
    from hftpc_bench.errors import InputError
    from hftpc_bench.spec.scenario import load_scenario_text
    from hftpc_bench.storage.run_dir import LOCK_NAME, DirLock

    out = tmp_path / "r"
    out.mkdir()
    lock = DirLock(out / LOCK_NAME, "the run directory")
    sc = load_scenario_text(hostile.tiny(steps=5))
    with pytest.raises(InputError, match="another process"):
        run_scenario(sc, ["qp-mpc"], out=out, plots=False)
    assert sorted(p.name for p in out.iterdir()) == [LOCK_NAME]  # nothing written
    lock.release()
    assert run_scenario(sc, ["qp-mpc"], out=out, plots=False).status == "complete"
    assert not (out / LOCK_NAME).exists()
