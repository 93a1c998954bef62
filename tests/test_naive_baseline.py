"""benchmarks/naive.py is the same problem as hftpc's (same gamma), and bench compares the
two over the steps both solved only, with the failures apart."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from benchmarks.naive import NaiveHFTPC
from benchmarks.run import naive_comparison
from hftpc_bench.controllers.hftpc.online import HFTPC
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["validation/kothare1996_constrained", "hybrid_arm"])
def test_naive_baseline_solves_the_same_problem(name: str, monkeypatch) -> None:
    """Both stepped on the same recorded contexts: the same gamma to 1e-3 on every step
    both solve, and the naive one solves the steps hftpc solves."""
    from hftpc_bench.loop import closed_loop as simulate

    sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    contexts = []
    real = simulate.make_controller

    def recorder(ctrl_name, scenario):
        ctrl = real(ctrl_name, scenario)
        step = ctrl.step

        def rec(ctx):
            contexts.append(ctx)
            return step(ctx)

        ctrl.step = rec
        return ctrl

    monkeypatch.setattr(simulate, "make_controller", recorder)
    simulate_controller(sc, "hftpc", steps=12)
    fast, naive = HFTPC(sc), NaiveHFTPC(sc)
    both = 0
    for ctx in contexts:
        a, b = fast.step(ctx), naive.step(ctx)
        if np.isfinite(a.gamma):
            assert np.isfinite(b.gamma), ctx.k  # the naive baseline solves it too
            assert abs(a.gamma - b.gamma) <= 1e-3 * abs(a.gamma), ctx.k
            both += 1
    assert both >= 10


def _row(ms: float, gamma: float, failed: bool = False, status: str = "optimal") -> tuple:
    r = SimpleNamespace(failed=failed, solve_time_s=np.nan if failed else ms / 2e3,
                        gamma=np.nan if failed else gamma, status=status)
    return ms, r


def test_comparison_is_over_the_steps_both_solved() -> None:
    rows = [{"hftpc": _row(1.0, 10.0), "naive": _row(10.0, 10.0)},
            {"hftpc": _row(1.0, 10.0), "naive": _row(30.0, 10.0 * (1 + 2e-4))},
            {"hftpc": _row(1.0, 10.0), "naive": _row(0.5, 0.0, True, "failed_kept_previous")},
            {"hftpc": _row(0.2, 0.0, True, "failed_no_gain"), "naive": _row(20.0, 9.0)}]
    out = naive_comparison(rows)
    assert out["steps"] == 4 and out["common_steps"] == 2
    assert out["ratio_median"] == pytest.approx(20.0)  # median 20 ms / median 1 ms
    assert out["naive_failed"] == 1 and out["naive_failed_steps"] == [3]
    assert out["hftpc_failed"] == 1 and out["hftpc_failed_steps"] == [4]
    assert out["gamma_rel_diff_max"] == pytest.approx(2e-4)
    assert out["gamma_agree_1e-3"] is True
    assert out["naive_status_counts"] == {"failed_kept_previous": 1, "optimal": 3}
