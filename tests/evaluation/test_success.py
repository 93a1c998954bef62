"""One meaning of success (evaluation/success.py) for suite, sweep and the API."""

from __future__ import annotations

from hftpc_bench.evaluation.success import VIOLATION_TOL, failure_reasons

OK = {"status": "ok", "run_status": "ok", "metrics": {"convergence_time_s": 1.2,
                                                       "max_violation": 0.0},
      "failed_steps": 0, "uncertified_steps": 0}


def test_a_clean_run_is_a_success():
    assert failure_reasons(OK) == []


def test_failed_steps_are_not_a_success_even_when_the_run_completed():
    """The sweep's old reading (status ok and run status ok) called this 100 % successful:
    a completed run at fault magnitude 0.95 with 66 failed steps."""
    s = {**OK, "failed_steps": 66}
    assert failure_reasons(s) == ["66 failed step(s) (fallback applied)"]


def test_every_other_reason():
    assert failure_reasons({**OK, "uncertified_steps": 7, "status": "uncertified"}) == [
        "7 uncertified step(s)"]
    assert failure_reasons({**OK, "metrics": {"convergence_time_s": None}}) == [
        "not converged into the band"]
    assert failure_reasons({**OK, "run_status": "timeout", "message": "wall"}) == [
        "run timeout: wall"]
    assert failure_reasons({**OK, "status": "diverged"})[0].startswith("run diverged")
    v = {**OK, "metrics": {"convergence_time_s": 1.0, "max_violation": 3 * VIOLATION_TOL}}
    assert failure_reasons(v, scale=2.0)[0].startswith("constraint violation")
    assert failure_reasons(v, scale=5.0) == []  # within 1e-6 x max(1, |bound|)
