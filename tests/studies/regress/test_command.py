"""`run_regress` refuses unusable options (exit 2) and reports a closed loop that cannot run
(exit 3) (regress/command.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from hftpc_bench.errors import InputError, RunFailedError
from hftpc_bench.studies.regress.command import run_regress

from .support import SCEN, cli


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
