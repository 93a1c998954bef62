"""The timing gate's passes and confirmation, on real runs and on fixed samples
(regress/timing.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hftpc_bench.studies.regress import command
from hftpc_bench.studies.regress.benchmark_set import CONTROLLERS
from hftpc_bench.studies.regress.command import run_regress

from .support import SCEN, STEPS, fixed_pass


@pytest.mark.slow
def test_two_identical_runs_are_not_flagged(baseline: Path) -> None:
    """Deterministic gates pass and timing never fails the gate unless asked. (Whether the
    timing verdict stays "same" depends on the neighbours of this run, so it is not
    asserted here; the verdict logic is, in the next test, on fixed samples.)"""
    for _ in range(2):
        rep = run_regress(baseline, scenarios=[SCEN])
        assert rep.exit_code == 0, rep.render()
        assert not rep.failures
        # any verdict of the gate's vocabulary (which one depends on the load: a flag left
        # unconfirmed by busy confirmation passes is "unconfirmed"), never a failure
        assert {t.verdict for t in rep.timing} <= {"same", "busy", "slower", "faster",
                                                     "moved", "unconfirmed"}, rep.render()
        assert rep.settings["steps"] == {SCEN: STEPS}  # taken from the baseline


@pytest.mark.slow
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
    fixed = [fixed_pass(base, f, sh, i) for i, (f, sh) in enumerate(passes)]
    monkeypatch.setattr(command, "pass_timing", lambda *_a: fixed[0])
    asked: list[list] = []

    def fresh(_names, _steps, _seed, _repeats, pairs=None):
        asked.append(sorted(pairs))
        return {k: v for k, v in fixed[len(asked)].items() if k in set(pairs)}

    monkeypatch.setattr(command, "fresh_pass", fresh)
    rep = run_regress(baseline, scenarios=[SCEN], fail_on_timing=True)
    assert len(asked) == len(passes) - 1  # re-measured only while undecided
    assert all(a == [(SCEN, c) for c in sorted(CONTROLLERS)] for a in asked)
    rows = {(t.subject, t.signal): t for t in rep.timing if t.subject in CONTROLLERS}
    assert {t.verdict for t in rows.values()} == {verdict}, rep.render()
    assert rep.exit_code == exit_code, rep.render()
    line = rep.verdict_line()
    if verdict == "slower":
        assert "hftpc on kothare1996_angular (in the solver call)" in line
        assert "qp-mpc on kothare1996_angular (in the solver call)" in line
    if verdict in ("busy", "unconfirmed"):
        assert "2 pair(s) not judged" in line
    else:
        assert "pair(s) not judged" not in line
    if passes[0][1] == 1.0 and passes[0][0] > 1 and verdict == "same":
        assert all("flagged once, not confirmed" in t.note for t in rows.values())


@pytest.mark.slow
def test_slowdown_outside_the_solver_is_named_so(baseline: Path, monkeypatch) -> None:
    base = json.loads(baseline.read_text())["scenarios"][SCEN]
    fixed = fixed_pass(base, 1.0, 1.0, 0)
    fixed[(SCEN, "qp-mpc")]["samples"]["step"] *= 2.5
    monkeypatch.setattr(command, "pass_timing", lambda *_a: fixed)
    monkeypatch.setattr(command, "fresh_pass", lambda *a: {k: fixed[k] for k in a[4]})
    rep = run_regress(baseline, scenarios=[SCEN], fail_on_timing=True)
    assert rep.exit_code == 1
    assert [(t.subject, t.signal) for t in rep.timing_slower] == [("qp-mpc", "step")]
    assert "qp-mpc on kothare1996_angular (outside the solver call)" in rep.verdict_line()
    # the solver's own time not judged (preempted solves): the step is blamed, nothing else
    fixed[(SCEN, "qp-mpc")]["coverage"] = {"step": 1.0, "solve": 0.3}
    rep = run_regress(baseline, scenarios=[SCEN], fail_on_timing=True)
    assert rep.exit_code == 1
    assert ("qp-mpc on kothare1996_angular (whole step; the solver call not judged)"
            in rep.verdict_line())
