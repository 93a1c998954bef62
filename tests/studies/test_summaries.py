"""The typed run summary: summary.json's keys, in order, from the records."""

from __future__ import annotations

import math

from hftpc_bench.evaluation.summary import ControllerSummary
from hftpc_bench.evaluation.timing import StepCounts, StepSetTiming, timing_summary
from hftpc_bench.studies.summaries import RunSummary, StepTimeRatios, SummaryFailure


def _timed(ms: list[float], cpu: list[float] | None = None) -> ControllerSummary:
    stats = timing_summary(ms)
    timing = StepSetTiming("solver_steps", stats, stats, stats, StepCounts(len(ms), len(ms),
                           len(ms), 0, 0, 1), 0, math.nan,
                           None if cpu is None else timing_summary(cpu), None if cpu is None
                           else 0)
    return ControllerSummary("ok", None, timing, 0, 0, len(ms) + 1, len(ms) + 1)


def test_ratio_over_the_solver_steps_with_their_n() -> None:
    r = StepTimeRatios.of({"hftpc": _timed([2.0, 4.0]), "qp-mpc": _timed([1.0, 1.0, 1.0])})
    assert r.to_dict() == {"step_time_hftpc_over_qp_mpc": 3.0, "step_set": "solver_steps",
                           "faster_per_solved_step": "qp-mpc",
                           "solver_steps": {"hftpc": 2, "qp-mpc": 3},
                           "step_cpu_time_hftpc_over_qp_mpc": None}  # no CPU times recorded
    by_cpu = StepTimeRatios.of({"hftpc": _timed([2.0, 4.0], [1.0, 2.0]),
                                "qp-mpc": _timed([1.0, 1.0, 1.0], [0.5, 0.5, 0.5])})
    assert by_cpu.step_cpu_time == 3.0  # 1.5 / 0.5, the wall ratio beside
    assert by_cpu.step_time == 3.0
    assert StepTimeRatios.of({"hftpc": _timed([1.0])}) is None
    failed = SummaryFailure("failed", "boom", "summary of qp-mpc: boom", 3, 3)
    r = StepTimeRatios.of({"hftpc": _timed([1.0]), "qp-mpc": failed})
    assert r.step_time is None and r.solver_steps["qp-mpc"] is None


def test_a_named_pair_is_the_ratio_with_keys_that_name_it() -> None:
    ctrls = {"hftpc": _timed([9.0]), "qp-mpc": _timed([1.0, 1.0]), "tube-mpc": _timed([4.0])}
    r = StepTimeRatios.of(ctrls, ["qp-mpc", "tube-mpc"])  # the reference may be any of them
    assert r.to_dict() == {"step_time_qp_mpc_over_tube_mpc": 0.25, "step_set": "solver_steps",
                           "faster_per_solved_step": "qp-mpc",
                           "solver_steps": {"qp-mpc": 2, "tube-mpc": 1},
                           "step_cpu_time_qp_mpc_over_tube_mpc": None}
    assert StepTimeRatios.of(ctrls).step_time == 9.0  # none named: hftpc / qp-mpc
    # a named pair that did not both run falls back to the default pair
    assert StepTimeRatios.of({"hftpc": _timed([2.0]), "qp-mpc": _timed([1.0])},
                             ["tube-mpc", "qp-mpc"]).step_time == 2.0


def test_run_summary_keys_in_summary_json_order() -> None:
    c = _timed([1.0]).with_run(run_status="ok", message="", events=[], design={}, wall={})
    d = RunSummary("s", "h", 1, "complete", None, {"hftpc": c}).to_dict()
    assert list(d) == ["scenario", "scenario_hash", "seed", "status", "meta", "controllers"]
    assert list(d["controllers"]["hftpc"]) == [
        "status", "metrics", "timing", "failed_steps", "uncertified_steps", "steps_run",
        "steps_total", "run_status", "message", "events", "design", "wall"]
    assert d["controllers"]["hftpc"]["timing"]["overhead_ratio"] is None  # NaN -> null
    d = RunSummary("s", "h", 1, "complete", None, {}, errors=["x"]).to_dict()
    assert d["errors"] == ["x"] and "ratios" not in d
