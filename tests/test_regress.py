"""The regression gate: it passes an unchanged tree and catches the regressions it exists for.

One small baseline (kothare1996_angular, 30 steps) is recorded once per module in a temporary
directory; every test compares a fresh in-process run against it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import InputError, NoBaselineError, RunFailedError
from hftpc_bench.studies.regress import gate as rg
from hftpc_bench.studies.regress import timing_gate as tg

SCEN = "kothare1996_angular"
STEPS = 30


@pytest.fixture(scope="module")
def baseline(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("regress") / "baseline.json"
    rep = rg.run_regress(path, scenarios=[SCEN], update=True, steps=STEPS, noise_passes=2,
                         reason="test fixture")
    assert rep.updated and rep.exit_code == 0
    return path


@pytest.fixture
def own_baseline(baseline: Path, tmp_path: Path) -> Path:
    """A private copy, for tests that edit the baseline."""
    dst = tmp_path / "baseline.json"
    shutil.copy(baseline, dst)
    return dst


def _failed(rep: rg.RegressReport) -> set[tuple[str, str]]:
    return {(c.controller, c.check) for c in rep.failures}


def _cli(*args: str):
    return CliRunner().invoke(app, ["regress", *args])


# --------------------------------------------------------------------------- the baseline


@pytest.mark.slow
def test_baseline_holds_manifest_tolerances_and_compact_trajectories(baseline: Path) -> None:
    doc = json.loads(baseline.read_text())
    assert doc["schema"] == rg.SCHEMA and doc["schema_version"] == rg.SCHEMA_VERSION
    manifest = doc["manifest"]
    assert {"versions", "cpu_model", "git_commit", "python"} <= set(manifest["environment"])
    tol = manifest["settings"]["tolerances"]
    assert tol["trajectory_rtol"] == rg.TRAJ_RTOL and tol["trajectory_atol"] == rg.TRAJ_ATOL
    assert manifest["settings"]["timing"]["threshold"] == rg.DEFAULT_TIMING_THRESHOLD
    assert manifest["settings"]["steps"] == {SCEN: STEPS}
    s = doc["scenarios"][SCEN]
    assert s["steps"] == STEPS and s["seed"] == rg.SEED
    for ctrl in rg.CONTROLLERS:
        e = s["controllers"][ctrl]
        assert len(e["trajectory"]["x_0"]) == STEPS and len(e["iterations"]) == STEPS
        for sig in ("step", "solve"):  # step 0 excluded
            t = e["timing"][sig]
            assert len(t["normalized_samples"]) == STEPS - 1
            assert len(t["pass_changes"]) == 2  # each of the 2 passes against the other
            assert t["threshold"] >= rg.DEFAULT_TIMING_THRESHOLD
    assert manifest["deterministic_sha256"] == rg.deterministic_digest(doc)
    assert [(h["kind"], h["reason"]) for h in manifest["history"]] == [("full", "test fixture")]
    assert baseline.stat().st_size < 100_000


# --------------------------------------------------------------------------- unchanged tree


@pytest.mark.slow
def test_two_identical_runs_are_not_flagged(baseline: Path) -> None:
    """Deterministic gates pass and timing never fails the gate unless asked. (Whether the
    timing verdict stays "same" depends on the neighbours of this run, so it is not
    asserted here; the verdict logic is, in the next test, on fixed samples.)"""
    for _ in range(2):
        rep = rg.run_regress(baseline, scenarios=[SCEN])
        assert rep.exit_code == 0, rep.render()
        assert not rep.failures
        assert {t.verdict for t in rep.timing} <= {"same", "busy", "slower", "faster",
                                                     "moved"}, rep.render()
        assert rep.settings["steps"] == {SCEN: STEPS}  # taken from the baseline


def _fixed_pass(base: dict, factor: float, share: float, seed: int) -> dict:
    """A timing pass made of the baseline's own samples, scaled (noise only adds)."""
    rng = np.random.default_rng(seed)
    out = {}
    for ctrl in rg.CONTROLLERS:
        t = base["controllers"][ctrl]["timing"]
        samples = {}
        for sig in ("step", "solve"):
            bs = np.array([np.nan if v is None else v for v in t[sig]["normalized_samples"]])
            samples[sig] = bs * factor * (1.0 + 0.02 * rng.random(bs.size))
        out[(SCEN, ctrl)] = {"samples": samples, "ms": samples, "cpu_share": share,
                             "calibration_ms": 1.0}
    return out


@pytest.mark.parametrize(("passes", "verdict", "exit_code"), [
    ([(2.5, 1.0), (2.5, 1.0)], "slower", 1),  # flagged, confirmed: fails
    ([(2.5, 1.0), (1.0, 1.0)], "same", 0),  # flagged once, not confirmed
    ([(2.5, 0.3), (2.5, 1.0), (2.5, 1.0)], "slower", 1),  # busy, then judged twice
    ([(2.5, 0.3), (2.5, 0.3), (2.5, 0.3)], "busy", 0),  # never judged: counted, not failing
    ([(2.5, 1.0), (2.5, 0.3), (2.5, 0.3)], "unconfirmed", 0),  # flagged, never re-judged
    ([(1.0, 1.0)], "same", 0),  # nothing flagged: no second pass
])
def test_confirmation_on_fixed_samples(baseline: Path, monkeypatch, passes, verdict,
                                       exit_code) -> None:
    """The gate's passes replaced by fixed samples: (factor, CPU share) per pass."""
    base = json.loads(baseline.read_text())["scenarios"][SCEN]
    fixed = [_fixed_pass(base, f, sh, i) for i, (f, sh) in enumerate(passes)]
    monkeypatch.setattr(rg, "_pass_timing", lambda *_a: fixed[0])
    asked: list[list] = []

    def fresh(_names, _steps, _seed, _repeats, pairs=None):
        asked.append(sorted(pairs))
        return {k: v for k, v in fixed[len(asked)].items() if k in set(pairs)}

    monkeypatch.setattr(rg, "fresh_pass", fresh)
    rep = rg.run_regress(baseline, scenarios=[SCEN], fail_on_timing=True)
    assert len(asked) == len(passes) - 1  # re-measured only while undecided
    assert all(a == [(SCEN, c) for c in sorted(rg.CONTROLLERS)] for a in asked)
    rows = {(t.subject, t.signal): t for t in rep.timing if t.subject in rg.CONTROLLERS}
    assert {t.verdict for t in rows.values()} == {verdict}, rep.render()
    assert rep.exit_code == exit_code, rep.render()
    line = rep.verdict_line()
    if verdict == "slower":
        assert "hftpc on kothare1996_angular (in the solver call)" in line
        assert "qp-mpc on kothare1996_angular (in the solver call)" in line
    if verdict in ("busy", "unconfirmed"):
        assert "2 pair(s) not judged" in line
    else:
        assert "not judged" not in line
    if passes[0][1] == 1.0 and passes[0][0] > 1 and verdict == "same":
        assert all("flagged once, not confirmed" in t.note for t in rows.values())


def test_slowdown_outside_the_solver_is_named_so(baseline: Path, monkeypatch) -> None:
    base = json.loads(baseline.read_text())["scenarios"][SCEN]
    fixed = _fixed_pass(base, 1.0, 1.0, 0)
    fixed[(SCEN, "qp-mpc")]["samples"]["step"] *= 2.5
    monkeypatch.setattr(rg, "_pass_timing", lambda *_a: fixed)
    monkeypatch.setattr(rg, "fresh_pass", lambda *a: {k: fixed[k] for k in a[4]})
    rep = rg.run_regress(baseline, scenarios=[SCEN], fail_on_timing=True)
    assert rep.exit_code == 1
    assert [(t.subject, t.signal) for t in rep.timing_slower] == [("qp-mpc", "step")]
    assert "qp-mpc on kothare1996_angular (outside the solver call)" in rep.verdict_line()
    # the solver's own time not judged (preempted solves): the step is blamed, nothing else
    fixed[(SCEN, "qp-mpc")]["coverage"] = {"step": 1.0, "solve": 0.3}
    rep = rg.run_regress(baseline, scenarios=[SCEN], fail_on_timing=True)
    assert rep.exit_code == 1
    assert ("qp-mpc on kothare1996_angular (whole step; the solver call not judged)"
            in rep.verdict_line())


@pytest.mark.slow
def test_cli_unchanged_exits_0_and_prints_the_comparison(baseline: Path) -> None:
    res = _cli("--baseline", str(baseline), "--scenarios", SCEN)
    assert res.exit_code == 0, res.output
    assert "Deterministic gates" in res.output and "deterministic: ok" in res.output
    assert "detects >" in res.output and "paired" in res.output
    assert "rtol 1e-06" not in res.output and "repeat 1/" not in res.output  # compact
    verbose = _cli("--baseline", str(baseline), "--scenarios", SCEN, "--verbose")
    assert verbose.exit_code == 0, verbose.output
    assert "rtol 1e-06" in verbose.output and "max(25%" in verbose.output
    assert "p < 0.01" in verbose.output and "repeat 1/" in verbose.output
    quiet = _cli("--baseline", str(baseline), "--scenarios", SCEN, "--quiet")
    assert quiet.exit_code == 0 and quiet.output.strip().startswith("deterministic: ok")
    assert len(quiet.output.strip().splitlines()) == 1


def test_change_column_is_the_ratio_of_the_medians() -> None:
    """0.184 -> 0.195 reads +6.0 % (the ratio of the medians shown), whatever the paired
    median of per-step ratios (the gate's statistic, its own column) says."""
    rep = rg.RegressReport(Path("b.json"), False, {}, calibration_ms=1.0)
    rep.timing.append(rg.TimingCheck("s", "qp-mpc", "step", 0.184, 0.195, 0.005, 0.5, "same",
                                     threshold=0.25, passes=["same"], changes=[0.005]))
    lines = rg._render_tables(rep, [])
    row = next(line for line in lines.splitlines() if line.startswith("s "))
    assert "+6.0%" in row and "+0.5%" in row


# --------------------------------------------------------------------------- regressions


def _scale_qp_mpc_inputs(monkeypatch, factor: float) -> None:
    """A deterministic change: every qp-mpc input scaled by `factor`."""
    from hftpc_bench.controllers.qp_mpc import controller as qp_mpc

    original = qp_mpc.QPMPC.step

    def step(self, ctx):
        res = original(self, ctx)
        res.u = np.asarray(res.u, float) * factor
        return res

    monkeypatch.setattr(qp_mpc.QPMPC, "step", step)


@pytest.mark.slow
def test_changed_trajectory_is_caught(baseline: Path, monkeypatch) -> None:
    _scale_qp_mpc_inputs(monkeypatch, 1.01)
    rep = rg.run_regress(baseline, scenarios=[SCEN])
    assert rep.exit_code == 1
    assert {("qp-mpc", "u trajectory"), ("qp-mpc", "x trajectory")} <= _failed(rep)
    assert not {c for c, _ in _failed(rep)} - {"qp-mpc"}  # hftpc is untouched
    assert "What moved" in rep.render()


@pytest.mark.slow
def test_status_change_is_caught(baseline: Path, monkeypatch) -> None:
    import qpsolvers

    def broken(*_args, **_kwargs):
        raise RuntimeError("solver forced to fail by the test")

    monkeypatch.setattr(qpsolvers, "solve_problem", broken)
    rep = rg.run_regress(baseline, scenarios=[SCEN])
    assert rep.exit_code == 1
    assert {("qp-mpc", "status counts"), ("qp-mpc", "failed steps")} <= _failed(rep)
    counts = next(c for c in rep.checks
                  if c.controller == "qp-mpc" and c.check == "status counts")
    assert "failed=" in counts.current


@pytest.mark.slow
def test_slowdown_fails_only_with_fail_on_timing(baseline: Path, slow_qp_mpc) -> None:
    doc = json.loads(baseline.read_text())
    median_ms = doc["scenarios"][SCEN]["controllers"]["qp-mpc"]["timing"]["step_ms"]["median"]
    # a plugin qp-mpc that busy-waits about one step more (2x), in the fresh processes too
    plugin = slow_qp_mpc(median_ms / 1000)
    # judged whatever the neighbours do: qp-mpc's sub-millisecond steps are rarely preempted
    args = ("--baseline", str(baseline), "--scenarios", SCEN, "--min-cpu-share", "0",
            "--plugin", str(plugin))
    res = _cli(*args, "--fail-on-timing")
    assert res.exit_code == 1, res.output
    assert "confirmed slower (failing: --fail-on-timing)" in res.output
    assert "deterministic: ok" in res.output
    res = _cli(*args)
    assert res.exit_code == 0, res.output
    assert "confirmed slower (not failing: pass --fail-on-timing)" in res.output
    assert "qp-mpc on kothare1996_angular" in res.output


# --------------------------------------------------------------------------- bad input: 2


def test_missing_unreadable_or_foreign_baseline_exits_2(tmp_path: Path) -> None:
    missing = tmp_path / "none.json"
    with pytest.raises(NoBaselineError, match="--update"):
        rg.run_regress(missing, scenarios=[SCEN])
    assert _cli("--baseline", str(missing)).exit_code == 2
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    res = _cli("--baseline", str(bad))
    assert res.exit_code == 2 and "not valid JSON" in res.output
    foreign = tmp_path / "foreign.json"
    foreign.write_text(json.dumps({"schema": "something-else", "scenarios": {}}))
    res = _cli("--baseline", str(foreign))
    assert res.exit_code == 2 and "not a regress baseline" in res.output


def test_schema_version_and_malformed_entries_exit_2(own_baseline: Path) -> None:
    doc = json.loads(own_baseline.read_text())
    doc["schema_version"] = 999
    own_baseline.write_text(json.dumps(doc))
    with pytest.raises(NoBaselineError, match="schema version"):
        rg.load_baseline(own_baseline)
    doc["schema_version"] = rg.SCHEMA_VERSION
    del doc["scenarios"][SCEN]["controllers"]["hftpc"]["trajectory"]
    own_baseline.write_text(json.dumps(doc))
    with pytest.raises(NoBaselineError, match="trajectory"):
        rg.load_baseline(own_baseline)


def test_scenario_not_in_baseline_or_other_steps_exit_2(baseline: Path) -> None:
    res = _cli("--baseline", str(baseline), "--scenarios", "servo_network")
    assert res.exit_code == 2 and "not in the baseline" in res.output
    res = _cli("--baseline", str(baseline), "--scenarios", SCEN, "--steps", "20")
    assert res.exit_code == 2 and "step counts" in res.output


def test_bad_options_exit_2(baseline: Path) -> None:
    with pytest.raises(InputError, match="not in the regression set"):
        rg.run_regress(baseline, scenarios=["no_such_scenario"])
    for args in (("--timing-threshold", "0"), ("--alpha", "1.5"), ("--steps", "1"),
                 ("--repeats", "0")):
        assert _cli("--baseline", str(baseline), *args).exit_code == 2, args


# --------------------------------------------------------------------------- the run failed: 3


def test_a_crashing_closed_loop_exits_3(baseline: Path, monkeypatch) -> None:
    import hftpc_bench.loop.closed_loop as sim

    def crash(*_args, **_kwargs):
        raise ValueError("bug inside a controller")

    monkeypatch.setattr(sim, "simulate_controller", crash)
    with pytest.raises(RunFailedError, match="bug inside a controller"):
        rg.run_regress(baseline, scenarios=[SCEN])
    assert _cli("--baseline", str(baseline), "--scenarios", SCEN).exit_code == 3


# --------------------------------------------------------------------------- environment


@pytest.mark.slow
def test_iterations_only_warn_when_the_environment_differs(own_baseline: Path) -> None:
    doc = json.loads(own_baseline.read_text())
    doc["manifest"]["environment"]["versions"]["clarabel"] = "0.0.1"
    it = doc["scenarios"][SCEN]["controllers"]["hftpc"]["iterations"]
    it[3] += 1
    _redigest(doc)
    own_baseline.write_text(json.dumps(doc))
    rep = rg.run_regress(own_baseline, scenarios=[SCEN])
    assert rep.exit_code == 0, rep.render()
    it_check = next(c for c in rep.checks if c.controller == "hftpc" and c.check == "iterations")
    assert not it_check.passed and it_check.warn_only
    assert any("clarabel 0.0.1" in w for w in rep.warnings)


# --------------------------------------------------------------------------- pure parts


def test_timing_judgement_needs_both_threshold_and_significance() -> None:
    rng = np.random.default_rng(0)
    base = 1.0 + 0.05 * rng.random(60)
    assert tg.judge(base, base * 1.02, 0.25, 0.01).verdict == "same"
    slow = tg.judge(base, base * 2.0, 0.25, 0.01)
    assert slow.verdict == "slower" and slow.change == pytest.approx(1.0)
    assert tg.judge(base, base * 0.5, 0.25, 0.01).verdict == "faster"
    # the pair's own threshold: a 40 % move is flagged at 25 % but not at 60 %
    assert tg.judge(base, base * 1.4, 0.25, 0.01).verdict == "slower"
    assert tg.judge(base, base * 1.4, 0.60, 0.01).verdict == "same"
    # a big move on too few samples is not significant
    assert tg.judge(base[:3], base[:3] * 1.5, 0.25, 0.01).verdict == "same"
    assert tg.judge(base, base * 2.0, 0.25, 0.01, starved=True).verdict == "busy"
    assert tg.judge(base, np.full(60, np.nan), 0.25, 0.01).verdict == "n/a"
    # every sample dropped as preempted: busy (re-measured), not "nothing to judge"
    assert tg.judge(base, np.full(60, np.nan), 0.25, 0.01, starved=True).verdict == "busy"
    assert tg.judge(np.full(60, np.nan), base, 0.25, 0.01, starved=True).verdict == "n/a"


def test_confirmation_rule() -> None:
    c = tg.confirm
    assert c(["same"]) == "same" and c(["faster"]) == "faster"
    assert c(["slower", "slower"]) == "slower"
    assert c(["slower", "same"]) == "same"
    assert c(["busy", "slower", "slower"]) == "slower"
    assert c(["slower", "busy", "slower"]) == "slower"
    assert c(["slower", "busy", "busy"]) == "unconfirmed"
    assert c(["busy", "busy", "busy"]) == "busy"
    assert c(["n/a"]) == "n/a"
    assert tg.needs_another_pass(["slower"]) and tg.needs_another_pass(["busy"])
    assert not tg.needs_another_pass(["same"]) and not tg.needs_another_pass(
        ["slower", "slower"])


def test_threshold_follows_the_spread_of_unchanged_passes() -> None:
    rng = np.random.default_rng(1)
    base = 1.0 + rng.random(50)
    quiet = [base * (1 + 0.01 * rng.random(50)) for _ in range(4)]
    noisy = [base * (1 + 0.01 * rng.random(50)) * f for f in (1.0, 1.2, 0.9, 1.1)]
    assert tg.noise_threshold(tg.pass_changes(quiet)) == tg.DEFAULT_FLOOR
    ch = tg.pass_changes(noisy)
    assert len(ch) == 4 and max(abs(v) for v in ch) > 0.1
    assert tg.noise_threshold(ch) == pytest.approx(3 * max(abs(v) for v in ch))
    assert np.allclose(tg.pooled([base, base * 3, base * 2]), base * 2)


# --------------------------------------------------------------------------- updates


def _redigest(doc: dict) -> None:
    """What `regress --update` would record for an edited deterministic part."""
    digest = rg.deterministic_digest(doc)
    doc["manifest"]["deterministic_sha256"] = digest
    doc["manifest"]["history"][-1]["deterministic_sha256"] = digest


def test_a_hand_edited_deterministic_part_fails(own_baseline: Path) -> None:
    doc = json.loads(own_baseline.read_text())
    doc["scenarios"][SCEN]["controllers"]["qp-mpc"]["metrics"]["iae"] = 1.0
    own_baseline.write_text(json.dumps(doc))
    rep = rg.run_regress(own_baseline, scenarios=[SCEN])
    assert rep.exit_code == 1 and any("edited outside" in p for p in rep.integrity)
    assert "baseline integrity" in rep.render()


def test_timing_only_update_keeps_the_deterministic_part(own_baseline: Path) -> None:
    before = json.loads(own_baseline.read_text())
    with pytest.raises(InputError, match="reason"):
        rg.run_regress(own_baseline, scenarios=[SCEN], update=True, timing_only=True)
    rep = rg.run_regress(own_baseline, scenarios=[SCEN], update=True, timing_only=True,
                         noise_passes=2, reason="accept the slower solver of PR 1")
    assert rep.updated and rep.exit_code == 0, rep.render()
    after = json.loads(own_baseline.read_text())
    assert rg.deterministic_part(after) == rg.deterministic_part(before)
    assert after["manifest"]["deterministic_sha256"] == before["manifest"][
        "deterministic_sha256"]
    assert [(h["kind"], h["reason"]) for h in after["manifest"]["history"]] == [
        ("full", "test fixture"), ("timing", "accept the slower solver of PR 1")]
    assert rg.integrity_problems(after) == []
    # a timing-only update that changed the deterministic part is caught afterwards
    after["scenarios"][SCEN]["controllers"]["hftpc"]["steps_run"] = 1
    _redigest(after)
    assert any("timing-only update" in p for p in rg.integrity_problems(after))


def test_timing_only_update_refuses_changed_results(own_baseline: Path, monkeypatch) -> None:
    _scale_qp_mpc_inputs(monkeypatch, 1.01)
    before = own_baseline.read_text()
    monkeypatch.setattr(rg, "fresh_pass", lambda *_a, **_k: pytest.fail("not re-measured"))
    rep = rg.run_regress(own_baseline, scenarios=[SCEN], update=True, timing_only=True,
                         noise_passes=2, reason="r")
    assert rep.exit_code == 1 and not rep.updated
    assert own_baseline.read_text() == before  # nothing written
    assert any("refused" in w for w in rep.warnings)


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
    rep = rg.run_regress(own_baseline, scenarios=[SCEN])
    assert not rep.failures and not rep.integrity, rep.render()
    assert any("schema version 1" in w for w in rep.warnings)
    solve = [t for t in rep.timing if t.signal == "solve"]
    assert solve and {t.verdict for t in solve} == {"n/a"}


def test_trajectory_tolerance_is_relative_to_the_state_scale() -> None:
    base = {"x_0": [10.0, -5.0, 1.0]}
    ok = rg._traj_check("s", "c", "x", base, {"x_0": np.array([10.0 + 5e-6, -5.0, 1.0])})
    assert ok.passed  # 5e-6 <= 1e-8 + 1e-6 * 10
    bad = rg._traj_check("s", "c", "x", base, {"x_0": np.array([10.0, -5.0, 1.0 + 2e-5])})
    assert not bad.passed and "step 2" in bad.detail


def test_compact_json_round_trips() -> None:
    doc = {"a": [1.0, None, 2.5], "b": {"c": [[1, 2], [3]], "d": "x"}, "e": []}
    assert json.loads(rg._dumps(doc)) == doc
    assert '"a": [1.0, null, 2.5]' in rg._dumps(doc)
