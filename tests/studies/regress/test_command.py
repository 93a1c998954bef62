"""`run_regress` refuses unusable options (exit 2) and reports a closed loop that cannot run
(exit 3) (regress/command.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from hftpc_bench.errors import InputError, RunFailedError
from hftpc_bench.studies.regress.command import run_regress

from .support import SCEN, cli, fixed_pass


@pytest.mark.slow
def test_scenario_not_in_baseline_or_other_steps_exit_2(baseline: Path) -> None:
    res = cli("--baseline", str(baseline), "--scenarios", "servo_network")
    assert res.exit_code == 2 and "not in the baseline" in res.output
    res = cli("--baseline", str(baseline), "--scenarios", SCEN, "--steps", "20")
    assert res.exit_code == 2 and "step counts" in res.output


@pytest.mark.slow
def test_bad_options_exit_2(baseline: Path) -> None:
    with pytest.raises(InputError, match="not in the regression set"):
        run_regress(baseline, scenarios=["no_such_scenario"])
    for args in (("--timing-threshold", "0"), ("--alpha", "1.5"), ("--steps", "1"),
                 ("--repeats", "0")):
        assert cli("--baseline", str(baseline), *args).exit_code == 2, args


@pytest.mark.slow
def test_a_crashing_closed_loop_exits_3(baseline: Path, monkeypatch) -> None:
    import hftpc_bench.loop.closed_loop as sim

    def crash(*_args, **_kwargs):
        raise ValueError("bug inside a controller")

    monkeypatch.setattr(sim, "simulate_controller", crash)
    with pytest.raises(RunFailedError, match="bug inside a controller"):
        run_regress(baseline, scenarios=[SCEN])
    assert cli("--baseline", str(baseline), "--scenarios", SCEN).exit_code == 3


@pytest.mark.slow
def test_a_confirmed_slowdown_fails_only_with_fail_on_timing(baseline: Path,
                                                             monkeypatch) -> None:
    """Through the CLI: qp-mpc's steps 5x slower outside its solver call, in the first pass
    and in the fresh confirmation pass alike (fixed samples: no verdict here depends on the
    load of the machine running the test; the real busy-wait is the A/B gate's own check,
    docs/regress.md "Detection")."""
    import json

    from hftpc_bench.studies.regress import command

    base = json.loads(baseline.read_text())["scenarios"][SCEN]
    passes = [fixed_pass(base, 1.0, 1.0, seed) for seed in (0, 1)]
    for p in passes:
        p[(SCEN, "qp-mpc")]["samples"]["step"] *= 5.0
    monkeypatch.setattr(command, "pass_timing", lambda *_a: passes[0])
    monkeypatch.setattr(command, "fresh_pass",
                        lambda *a: {k: passes[1][k] for k in a[4]})
    args = ("--baseline", str(baseline), "--scenarios", SCEN)
    res = cli(*args, "--fail-on-timing")
    assert res.exit_code == 1, res.output
    assert "confirmed slower (failing: --fail-on-timing)" in res.output
    assert "qp-mpc on kothare1996_angular (outside the solver call)" in res.output
    assert "deterministic: ok" in res.output
    res = cli(*args)
    assert res.exit_code == 0, res.output
    assert "confirmed slower (not failing: pass --fail-on-timing)" in res.output
