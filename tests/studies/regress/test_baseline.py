"""The baseline file: what it records, what reading it refuses (exit 2), its digest and
update history, timing-only updates and the version-1 format (regress/baseline.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hftpc_bench.errors import InputError, NoBaselineError
from hftpc_bench.studies.regress import command
from hftpc_bench.studies.regress.baseline import (
    SCHEMA,
    SCHEMA_VERSION,
    compact_json,
    deterministic_digest,
    deterministic_part,
    integrity_problems,
    load_baseline,
)
from hftpc_bench.studies.regress.benchmark_set import CONTROLLERS, SEED
from hftpc_bench.studies.regress.command import run_regress
from hftpc_bench.studies.regress.deterministic import TRAJ_ATOL, TRAJ_RTOL
from hftpc_bench.studies.regress.timing import DEFAULT_TIMING_THRESHOLD

from .support import SCEN, STEPS, cli, redigest, scale_qp_mpc_inputs


@pytest.mark.slow
def test_baseline_holds_manifest_tolerances_and_compact_trajectories(baseline: Path) -> None:
    doc = json.loads(baseline.read_text())
    assert doc["schema"] == SCHEMA and doc["schema_version"] == SCHEMA_VERSION
    manifest = doc["manifest"]
    assert {"versions", "cpu_model", "git_commit", "python"} <= set(manifest["environment"])
    tol = manifest["settings"]["tolerances"]
    assert tol["trajectory_rtol"] == TRAJ_RTOL and tol["trajectory_atol"] == TRAJ_ATOL
    assert manifest["settings"]["timing"]["threshold"] == DEFAULT_TIMING_THRESHOLD
    assert manifest["settings"]["steps"] == {SCEN: STEPS}
    s = doc["scenarios"][SCEN]
    assert s["steps"] == STEPS and s["seed"] == SEED
    for ctrl in CONTROLLERS:
        e = s["controllers"][ctrl]
        assert len(e["trajectory"]["x_0"]) == STEPS and len(e["iterations"]) == STEPS
        for sig in ("step", "solve"):  # step 0 excluded
            t = e["timing"][sig]
            assert len(t["normalized_samples"]) == STEPS - 1
            assert len(t["pass_changes"]) == 2  # each of the 2 passes against the other
            assert t["threshold"] >= DEFAULT_TIMING_THRESHOLD
    assert manifest["deterministic_sha256"] == deterministic_digest(doc)
    assert [(h["kind"], h["reason"]) for h in manifest["history"]] == [("full", "test fixture")]
    assert baseline.stat().st_size < 100_000


def test_missing_unreadable_or_foreign_baseline_exits_2(tmp_path: Path) -> None:
    missing = tmp_path / "none.json"
    with pytest.raises(NoBaselineError, match="--update"):
        run_regress(missing, scenarios=[SCEN])
    assert cli("--baseline", str(missing)).exit_code == 2
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    res = cli("--baseline", str(bad))
    assert res.exit_code == 2 and "not valid JSON" in res.output
    foreign = tmp_path / "foreign.json"
    foreign.write_text(json.dumps({"schema": "something-else", "scenarios": {}}))
    res = cli("--baseline", str(foreign))
    assert res.exit_code == 2 and "not a regress baseline" in res.output


@pytest.mark.slow
def test_schema_version_and_malformed_entries_exit_2(own_baseline: Path) -> None:
    doc = json.loads(own_baseline.read_text())
    doc["schema_version"] = 999
    own_baseline.write_text(json.dumps(doc))
    with pytest.raises(NoBaselineError, match="schema version"):
        load_baseline(own_baseline)
    doc["schema_version"] = SCHEMA_VERSION
    del doc["scenarios"][SCEN]["controllers"]["hftpc"]["trajectory"]
    own_baseline.write_text(json.dumps(doc))
    with pytest.raises(NoBaselineError, match="trajectory"):
        load_baseline(own_baseline)


@pytest.mark.slow
def test_a_hand_edited_deterministic_part_fails(own_baseline: Path) -> None:
    doc = json.loads(own_baseline.read_text())
    doc["scenarios"][SCEN]["controllers"]["qp-mpc"]["metrics"]["iae"] = 1.0
    own_baseline.write_text(json.dumps(doc))
    rep = run_regress(own_baseline, scenarios=[SCEN])
    assert rep.exit_code == 1 and any("edited outside" in p for p in rep.integrity)
    assert "baseline integrity" in rep.render()


@pytest.mark.slow
def test_timing_only_update_keeps_the_deterministic_part(own_baseline: Path) -> None:
    before = json.loads(own_baseline.read_text())
    with pytest.raises(InputError, match="reason"):
        run_regress(own_baseline, scenarios=[SCEN], update=True, timing_only=True)
    rep = run_regress(own_baseline, scenarios=[SCEN], update=True, timing_only=True,
                         noise_passes=2, reason="accept the slower solver of PR 1")
    assert rep.updated and rep.exit_code == 0, rep.render()
    after = json.loads(own_baseline.read_text())
    assert deterministic_part(after) == deterministic_part(before)
    assert after["manifest"]["deterministic_sha256"] == before["manifest"][
        "deterministic_sha256"]
    assert [(h["kind"], h["reason"]) for h in after["manifest"]["history"]] == [
        ("full", "test fixture"), ("timing", "accept the slower solver of PR 1")]
    assert integrity_problems(after) == []
    # a timing-only update that changed the deterministic part is caught afterwards
    after["scenarios"][SCEN]["controllers"]["hftpc"]["steps_run"] = 1
    redigest(after)
    assert any("timing-only update" in p for p in integrity_problems(after))


@pytest.mark.slow
def test_timing_only_update_refuses_changed_results(own_baseline: Path, monkeypatch) -> None:
    scale_qp_mpc_inputs(monkeypatch, 1.01)
    before = own_baseline.read_text()
    monkeypatch.setattr(command, "fresh_pass", lambda *_a, **_k: pytest.fail("not re-measured"))
    rep = run_regress(own_baseline, scenarios=[SCEN], update=True, timing_only=True,
                         noise_passes=2, reason="r")
    assert rep.exit_code == 1 and not rep.updated
    assert own_baseline.read_text() == before  # nothing written
    assert any("refused" in w for w in rep.warnings)


@pytest.mark.slow
def test_version_1_baseline_is_still_read(own_baseline: Path) -> None:
    doc = json.loads(own_baseline.read_text())
    doc["schema_version"] = 1
    for k in ("deterministic_sha256", "history"):
        del doc["manifest"][k]
    for e in doc["scenarios"][SCEN]["controllers"].values():
        step = e["timing"]["step"]
        e["timing"] = {"step_ms": e["timing"]["step_ms"],
                       "normalized_samples": step["normalized_samples"],
                       "normalized_median": step["normalized_median"], "cpu_share": 1.0}
    own_baseline.write_text(json.dumps(doc))
    rep = run_regress(own_baseline, scenarios=[SCEN])
    assert not rep.failures and not rep.integrity, rep.render()
    assert any("schema version 1" in w for w in rep.warnings)
    solve = [t for t in rep.timing if t.signal == "solve"]
    assert solve and {t.verdict for t in solve} == {"n/a"}


def test_compact_json_round_trips() -> None:
    doc = {"a": [1.0, None, 2.5], "b": {"c": [[1, 2], [3]], "d": "x"}, "e": []}
    assert json.loads(compact_json(doc)) == doc
    assert '"a": [1.0, null, 2.5]' in compact_json(doc)
