"""One certified solve: the attempts share the step's one time budget."""

from __future__ import annotations

import pytest

from hftpc_bench.controllers.hftpc import solve_attempts
from hftpc_bench.controllers.hftpc.lmi_records import SolveOutcome


def test_time_limit_is_one_budget_for_the_step(monkeypatch) -> None:
    """The fallback attempt gets what the first left of the budget, none once it is spent."""
    clock = [0.0]
    monkeypatch.setattr(solve_attempts.time, "perf_counter", lambda: clock[0])
    limits: list[float] = []

    class Slow:
        struct = None

        def solve(self, data, name, limit, opts, warm_start=True, backend="auto"):
            limits.append(limit)
            clock[0] += 0.3  # every attempt spends 0.3 s and fails
            return SolveOutcome(name, "user_limit", None, 0.3, 5, float("nan"), 0.0, 0.3)

    attempts = [("clarabel", {}, True, False), ("scs", {}, True, True)]
    res = solve_attempts.certified_solve(Slow(), None, attempts, 1e-6, time_limit_s=0.5)
    assert limits == pytest.approx([0.5, 0.2]) and not res.accepted
    assert res.outcome.solve_time_s == pytest.approx(0.6)
    limits.clear()
    res = solve_attempts.certified_solve(Slow(), None, attempts, 1e-6, time_limit_s=0.25)
    assert limits == pytest.approx([0.25])
    assert res.tried == ["clarabel:user_limit", "scs:skipped_no_time_left"]
    limits.clear()
    solve_attempts.certified_solve(Slow(), None, attempts, 1e-6, time_limit_s=None)
    assert limits == [None, None]  # no limit: every attempt runs
