"""The deterministic gates catch a changed trajectory or status, and compare as strictly as
the environment allows (regress/deterministic.py)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hftpc_bench.studies.regress.command import run_regress
from hftpc_bench.studies.regress.deterministic import STRICT, trajectory_check
from hftpc_bench.studies.regress.render import RegressReport

from .support import SCEN, redigest, scale_qp_mpc_inputs


def _failed(rep: RegressReport) -> set[tuple[str, str]]:
    return {(c.controller, c.check) for c in rep.failures}


@pytest.mark.slow
def test_changed_trajectory_is_caught(baseline: Path, monkeypatch) -> None:
    scale_qp_mpc_inputs(monkeypatch, 1.01)
    rep = run_regress(baseline, scenarios=[SCEN])
    assert rep.exit_code == 1
    assert {("qp-mpc", "u trajectory"), ("qp-mpc", "x trajectory")} <= _failed(rep)
    assert not {c for c, _ in _failed(rep)} - {"qp-mpc"}  # hftpc is untouched
    assert "What moved" in rep.render()


@pytest.mark.slow
def test_status_change_is_caught(baseline: Path, crashing_qp) -> None:
    crashing_qp("solver forced to fail by the test")
    rep = run_regress(baseline, scenarios=[SCEN])
    assert rep.exit_code == 1
    assert {("qp-mpc", "status counts"), ("qp-mpc", "failed steps")} <= _failed(rep)
    counts = next(c for c in rep.checks
                  if c.controller == "qp-mpc" and c.check == "status counts")
    assert "failed=" in counts.current


@pytest.mark.slow
def test_iterations_only_warn_when_the_environment_differs(own_baseline: Path) -> None:
    doc = json.loads(own_baseline.read_text())
    doc["manifest"]["environment"]["versions"]["clarabel"] = "0.0.1"
    it = doc["scenarios"][SCEN]["controllers"]["hftpc"]["iterations"]
    it[3] += 1
    redigest(doc)
    own_baseline.write_text(json.dumps(doc))
    rep = run_regress(own_baseline, scenarios=[SCEN])
    assert rep.exit_code == 0, rep.render()
    it_check = next(c for c in rep.checks if c.controller == "hftpc" and c.check == "iterations")
    assert not it_check.passed and it_check.warn_only
    assert any("clarabel 0.0.1" in w for w in rep.warnings)


def test_trajectory_tolerance_is_relative_to_the_state_scale() -> None:
    base = {"x_0": [10.0, -5.0, 1.0]}
    ok = trajectory_check("s", "c", "x", base, {"x_0": np.array([10.0 + 5e-6, -5.0, 1.0])},
                          STRICT)
    assert ok.passed  # 5e-6 <= 1e-8 + 1e-6 * 10
    bad = trajectory_check("s", "c", "x", base, {"x_0": np.array([10.0, -5.0, 1.0 + 2e-5])},
                           STRICT)
    assert not bad.passed and "step 2" in bad.detail


@pytest.mark.slow
@pytest.mark.parametrize(("other_cpu", "moved", "passes"), [
    (True, 1e-4, True),  # floating point of another CPU: within the widened tolerance
    (True, 1e-2, False),  # a change of behaviour: caught on any CPU
    (False, 1e-4, False),  # the same environment: the strict tolerance
])
def test_tolerance_is_widened_only_when_the_environment_differs(own_baseline: Path, other_cpu,
                                                                moved, passes) -> None:
    doc = json.loads(own_baseline.read_text())
    if other_cpu:
        doc["manifest"]["environment"]["cpu_model"] = "Another CPU"
    hftpc = doc["scenarios"][SCEN]["controllers"]["hftpc"]
    for c in [c for c in hftpc["trajectory"] if c.startswith("x_")]:
        hftpc["trajectory"][c] = [None if v is None else v * (1 + moved)
                                  for v in hftpc["trajectory"][c]]
    hftpc["metrics"]["iae"] *= 1 + moved
    redigest(doc)
    own_baseline.write_text(json.dumps(doc))
    rep = run_regress(own_baseline, scenarios=[SCEN], max_passes=1)
    failed = _failed(rep)
    assert (not failed) == passes, rep.render()
    if not passes:
        assert {("hftpc", "x trajectory"), ("hftpc", "iae")} <= failed
    note = "tolerance widened: environment differs (cpu_model)"
    line = rep.verdict_line()
    assert (note in line) == other_cpu
    definitions = rep.render(verbose=True)
    if other_cpu:
        assert "(rtol 0.001, atol 1e-08)" in definitions
        assert f"{note}: rtol 0.001 / 0.001 instead of 1e-06 / 1e-06" in definitions
        assert passes == line.startswith("deterministic: ok (")
    else:
        assert "(rtol 1e-06, atol 1e-08)" in definitions and "tolerance widened" not in definitions


@pytest.mark.parametrize(("base", "cur", "same"),
                         [(1.0, None, False), (None, 1.0, False), (None, None, True),
                          (1.0, 1.0, True), (1.0, 2.0, False)])
def test_a_metric_that_becomes_none_is_a_difference(base, cur, same) -> None:
    """A headline metric that was a number and is now None (e.g. a run that stopped
    converging) fails the gate, and so does the reverse; None against None passes."""
    from hftpc_bench.studies.regress.deterministic import _metric_close, tolerances_for

    for env_same in (True, False):
        assert _metric_close(cur, base, tolerances_for(env_same)) is same
