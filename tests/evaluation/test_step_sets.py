"""Issue 14: timing over declared step sets, closed-loop stability signals, status groups,
detection delay after a false alarm, `compare` across different scenarios, solvers_used."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import UnknownStatusError
from hftpc_bench.evaluation import metrics as M
from hftpc_bench.reporting.compare import compare_runs
from hftpc_bench.reporting.table import table_markdown

ROOT = Path(__file__).resolve().parents[2]
VALIDATION = ROOT / "scenarios" / "validation"


def test_step_set_timing_separates_solver_steps_from_skipped_ones() -> None:
    # 1 warm-up row, 3 solver steps (one failed), 5 steps at target, 1 failed without a solve
    solve = np.array([50.0, 1.0, 2.0, 3.0] + [np.nan] * 5 + [np.nan])
    step = np.array([60.0, 1.5, 2.5, 3.5] + [0.01] * 5 + [0.02])
    status = ["optimal", "optimal", "optimal", "failed_kept_previous"] + ["at_target"] * 5 \
        + ["uncertified_kept_previous"]
    failed = np.array([False, False, False, True] + [False] * 5 + [True])
    warm = np.zeros(10, dtype=bool)
    warm[0] = True
    t = M.step_set_timing(solve, step, statuses=status, failed=failed, warmup=warm, Ts=0.1)
    assert t["solve_ms"]["median"] == 2.0 and t["solve_ms"]["n"] == 3
    assert t["step_ms"]["median"] == 2.5 and t["step_ms"]["n"] == 3
    assert t["step_ms_all_steps"]["n"] == 9
    assert t["step_ms_all_steps"]["median"] == pytest.approx(0.01)
    assert t["counts"] == {"timed": 9, "solver_called": 3, "solved": 2, "at_target": 5,
                           "failed": 2, "warmup": 1}
    assert t["overhead_ratio"] == pytest.approx(1.25)


def test_overhead_ratio_is_at_least_one_when_each_step_contains_its_solve() -> None:
    rng = np.random.default_rng(3)
    solve = rng.lognormal(0.0, 1.0, 200)
    solve[rng.random(200) < 0.6] = np.nan  # skipped steps
    step = np.where(np.isfinite(solve), solve, 0.0) + rng.uniform(0.001, 0.1, 200)
    t = M.step_set_timing(solve, step, statuses=[""] * 200, failed=np.zeros(200, bool),
                          warmup=np.arange(200) == 0, Ts=1.0)
    assert t["overhead_ratio"] >= 1.0


def test_closed_loop_growth_of_a_known_linear_loop() -> None:
    # x+ = A x with rho(A) = 1.0053 (a rotation scaled by 1.0053): growing at that rate
    th = 0.3
    A = 1.0053 * np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    x = [np.array([0.05, 0.0])]
    for _ in range(400):
        x.append(A @ x[-1] + 0.01 * (1 - 1.0053) * np.array([1.0, 2.0]))  # a fixed point
    g = M.closed_loop_growth(np.array(x))
    assert g.verdict == "growing"
    assert g.growth_rate == pytest.approx(1.0053, abs=1e-6)
    g = M.closed_loop_growth(np.array(x) * 0.0 + np.array([[1.0, 2.0]]))
    assert g.verdict == "converging"  # at rest
    decay = [np.array([1.0, 0.0])]
    for _ in range(100):
        decay.append(0.9 * decay[-1])
    g = M.closed_loop_growth(np.array(decay))
    assert g.verdict == "converging" and g.growth_rate == pytest.approx(0.9)
    noise = np.random.default_rng(0).normal(size=(300, 2))
    assert M.closed_loop_growth(noise).verdict == "bounded"
    assert M.closed_loop_growth(np.zeros((10, 2))).verdict == "undefined"  # too short


def test_start_up_transient_is_not_growth() -> None:
    # a fast overshoot, then a slow growth that never reaches the early peak: not an instability
    d = np.concatenate([[10.0], np.geomspace(1e-3, 1e-1, 100)])
    x = np.cumsum(np.concatenate([[0.0], d]))[:, None]  # increments: d
    assert M.closed_loop_growth(x).verdict == "bounded"


def test_detection_delay_is_undefined_when_the_only_alarm_is_false() -> None:
    t = np.arange(40) * 0.1
    latched = t >= 0.5  # raised at 0.5 s, before the onset at 1.2 s, never lowered
    assert math.isnan(M.detection_delay(t, latched, 1.2))
    relatch = (t >= 0.5) & ~((t >= 0.9) & (t < 1.5))  # dropped, raised again at 1.5 s
    assert M.detection_delay(t, relatch, 1.2) == pytest.approx(0.3)


def test_status_groups_are_documented_and_unknown_words_raise() -> None:
    assert M.status_group("optimal") == "solution"
    assert M.status_group("inaccurate_certified") == "inaccurate"
    assert M.status_group("at_target") == "skipped"
    assert M.status_group("target_infeasible") == "infeasible"
    assert M.status_group("uncertified_kept_previous") == "failed"
    with pytest.raises(UnknownStatusError, match="no such word"):
        M.status_group("no such word")
    assert "certified" not in M.STATUS_GROUPS  # the old ambiguous word is gone
    assert "inaccurate_certified" in M.METRIC_DEFINITIONS["status_groups"]
    assert "at_target" in M.METRIC_DEFINITIONS["step_sets"]


@pytest.fixture(scope="module")
def nominal_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "nominal"
    scenario = VALIDATION / "kothare1996_nominal_on_true_plant.yaml"
    res = CliRunner().invoke(app, ["run", str(scenario), "--out", str(out), "--quiet",
                                   "--no-plots"])
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.slow
def test_nominal_only_model_on_the_true_plant_is_reported_growing(nominal_run: Path) -> None:
    """Kothare 1996 ex. 1, model alpha = 1 only, plant alpha = 9: rho(A(9) + B F) = 1.0053."""
    s = json.loads((nominal_run / "summary.json").read_text())
    A9 = np.array([[1.0, 0.1], [0.0, 1.0 - 0.9]])
    B = np.array([[0.0], [0.0787]])
    for name in ("hftpc", "qp-mpc"):
        c = s["controllers"][name]
        assert c["status"] == "growing", name
        assert c["stability"]["verdict"] == "growing"
        assert abs(c["stability"]["growth_rate"] - 1.0053) < 0.002
    st = s["controllers"]["hftpc"]["stability"]
    rows = pd.read_parquet(nominal_run / "steps.parquet")
    F = np.asarray(rows[rows.controller == "hftpc"]["gain"].iloc[-1], float).reshape(1, 2)
    assert st["spectral_radius"] == pytest.approx(
        max(abs(np.linalg.eigvals(A9 + B @ F))), rel=1e-12)
    assert abs(st["spectral_radius"] - 1.0053) < 0.002
    table = (nominal_run / "table.md").read_text()
    assert "growing (400 / 400)" in table
    findings = table.split("## Findings")[1].split("## Metric definitions")[0]
    assert "Unstable: the closed loop of hftpc is growing" in findings


@pytest.mark.slow
def test_solvers_used_names_the_solver_not_the_route(nominal_run: Path) -> None:
    man = json.loads((nominal_run / "manifest.json").read_text())
    assert man["solvers_used"] == {"hftpc": "clarabel", "qp-mpc": "daqp"}


@pytest.mark.slow
def test_timing_headline_is_over_solver_steps_with_counts(nominal_run: Path) -> None:
    s = json.loads((nominal_run / "summary.json").read_text())
    for c in s["controllers"].values():
        t = c["timing"]
        assert t["step_set"] == "solver_steps"
        assert t["step_ms"]["n"] == t["counts"]["solver_called"] == t["solve_ms"]["n"]
        assert t["overhead_ratio"] >= 1.0
    table = (nominal_run / "table.md").read_text()
    assert "(n=399)" in table  # every percentile with its n
    r = s["ratios"]
    assert r["step_set"] == "solver_steps" and r["solver_steps"] == {"hftpc": 399, "qp-mpc": 399}


@pytest.mark.slow
def test_compare_warns_and_marks_ratios_of_different_scenarios(nominal_run: Path,
                                                               tmp_path: Path) -> None:
    other = tmp_path / "other"
    other.mkdir()
    s = json.loads((nominal_run / "summary.json").read_text())
    same = compare_runs(nominal_run, nominal_run)
    assert "WARNING" not in same and " *" not in same
    s["scenario_hash"] = "0000"
    (other / "summary.json").write_text(json.dumps(s))
    out = compare_runs(nominal_run, other)
    assert "WARNING: the scenario files differ" in out
    assert "| 1 * |" in out
    s["scenario"] = "another"
    (other / "summary.json").write_text(json.dumps(s))
    assert "WARNING: the scenarios differ" in compare_runs(nominal_run, other)


def test_speed_sentence_uses_solver_steps_not_all_steps() -> None:
    """hftpc cheap on skipped steps but slow on solved ones: qp-mpc is the faster one."""
    def ctrl(step_all: float, step_solved: float, n_solved: int) -> dict:
        return {"status": "ok", "timing": {
            "step_ms": {"median": step_solved, "p99": step_solved, "n": n_solved},
            "solve_ms": {"median": step_solved / 2, "p99": step_solved / 2, "n": n_solved},
            "step_ms_all_steps": {"median": step_all, "n": 99},
            "counts": {"timed": 99, "solver_called": n_solved, "solved": n_solved,
                       "at_target": 99 - n_solved, "failed": 0}}}
    summary = {"controllers": {"hftpc": ctrl(0.036, 1.35, 26), "qp-mpc": ctrl(0.04, 0.04, 99)}}
    md = table_markdown(summary, {})
    assert "Per solved step, qp-mpc is faster" in md
    assert "hftpc: 26 of 99 timed steps" in md
    assert "26 / 26 / 73 / 0 (of 99)" in md


def test_every_step_gets_a_reference_preview_of_the_horizon_length(monkeypatch) -> None:
    """The QP-MPC preview is r(k..k+N), N+1 rows on every step (the terminal stage reads
    r(k+N)), the last steps included."""
    from dataclasses import replace

    from hftpc_bench.loop import closed_loop as simulate
    from hftpc_bench.model.records import with_settings
    from hftpc_bench.model.references import reference_table
    from hftpc_bench.spec.scenario import load_scenario

    sc = load_scenario(ROOT / "scenarios" / "switched_process.yaml")
    sc = with_settings(replace(sc, steps=30), "qp-mpc", horizon=7)
    seen: list[tuple[int, np.ndarray]] = []
    real = simulate.make_controller

    def spy(name, scenario):
        ctrl = real(name, scenario)
        step = ctrl.step

        def recording(ctx):
            seen.append((ctx.k, np.array(ctx.reference_preview)))
            return step(ctx)

        ctrl.step = recording
        return ctrl

    monkeypatch.setattr(simulate, "make_controller", spy)
    run = simulate.simulate_controller(sc, "qp-mpc")
    assert run.steps_run == 30 and len(seen) == 30
    refs = reference_table(sc.references, sc.model.switching, sc.Ts, 30 + 8)
    for k, preview in seen:
        assert preview.shape == (8, refs.shape[1]), k
        np.testing.assert_array_equal(preview, refs[k:k + 8])
    assert np.ptp(np.concatenate([p for _, p in seen])) > 0  # the reference does change


@pytest.mark.slow
def test_servo_network_times_are_over_the_solver_steps(tmp_path: Path) -> None:
    """hftpc skips the solve at its target on most servo steps: the headline and the ratio
    are over the 26 steps that called the solver, the counts say so, and the sentence in
    table.md names the controller that summary.json names (whichever it is)."""
    out = tmp_path / "servo"
    res = CliRunner().invoke(app, ["run", str(ROOT / "scenarios" / "servo_network.yaml"),
                                   "--out", str(out), "--quiet", "--no-plots"])
    assert res.exit_code == 0, res.output
    s = json.loads((out / "summary.json").read_text())
    h = s["controllers"]["hftpc"]["timing"]
    assert h["counts"] == {"timed": 99, "solver_called": 26, "solved": 26, "at_target": 65,
                           "failed": 8, "warmup": 1}
    assert h["step_ms"]["n"] == 26 and h["step_ms_all_steps"]["n"] == 99
    for c in s["controllers"].values():
        assert c["timing"]["overhead_ratio"] >= 1.0
    r = s["ratios"]
    assert r["solver_steps"] == {"hftpc": 26, "qp-mpc": 99}
    table = (out / "table.md").read_text()
    assert f"Per solved step, {r['faster_per_solved_step']} is faster" in table
    assert "hftpc: 26 of 99 timed steps; qp-mpc: 99 of 99 timed steps" in table
    assert "26 / 26 / 65 / 8 (of 99)" in table


@pytest.mark.parametrize(("factor_over_window", "verdict"),
                         [(1.6, "bounded"), (1.9, "bounded"), (2.2, "converging"),
                          (1 / 1.6, "bounded")])
def test_converging_needs_the_stated_factor_over_the_window(factor_over_window, verdict):
    """`converging` only when the fitted trend divides ||dx|| by GROWTH_FACTOR (2) over the
    window: a decay by 1.6 or 1.9 is `bounded` (a threshold halved to log(2)/2 would call it
    converging), by 2.2 `converging`; a growth by 1.6 is `bounded` too."""
    n_win = 100  # the fitted window: the last half of 200 increments
    r = factor_over_window ** (-1.0 / (n_win - 1))
    d = r ** np.arange(200)  # constant ratio over the whole run: no start-up transient
    x = np.cumsum(np.concatenate([[0.0], d]))[:, None]
    g = M.closed_loop_growth(x)
    assert g.window_steps == n_win
    assert g.verdict == verdict


@pytest.mark.slow
def test_compare_warns_on_different_steps_and_seeds(nominal_run: Path, tmp_path: Path) -> None:
    """A 400-step seed-0 run against a 100-step seed-1 run of the same scenario file: the
    warning names both differences and every ratio is marked."""
    other = tmp_path / "other"
    other.mkdir()
    s = json.loads((nominal_run / "summary.json").read_text())
    s["meta"]["steps"] = 100
    s["seed"] = int(s["seed"]) + 1
    (other / "summary.json").write_text(json.dumps(s))
    out = compare_runs(nominal_run, other)
    assert "WARNING" in out and "different lengths (400 vs 100 steps)" in out
    assert f"the seeds differ ({s['seed'] - 1} vs {s['seed']})" in out
    assert "| 1 * |" in out


def test_compare_calls_float_noise_noise() -> None:
    from hftpc_bench.reporting.compare import ratio_cell

    assert ratio_cell(4.4e-16, 0.3) == ("noise", False)
    assert ratio_cell(1e-16, 2e-16) == ("noise", False)
    assert ratio_cell(0.0, 0.0) == ("same (0)", False)
    assert ratio_cell(2.0, 1.0)[1] is True
    assert ratio_cell(None, 1.0)[1] is False
