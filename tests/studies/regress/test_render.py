"""The report's text: the compact and verbose forms and the timing table's columns
(regress/render.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from hftpc_bench.studies.regress.render import RegressReport, render_tables
from hftpc_bench.studies.regress.timing import TimingCheck

from .support import SCEN, cli


@pytest.mark.slow
def test_cli_unchanged_exits_0_and_prints_the_comparison(baseline: Path) -> None:
    res = cli("--baseline", str(baseline), "--scenarios", SCEN)
    assert res.exit_code == 0, res.output
    assert "Deterministic gates" in res.output and "deterministic: ok" in res.output
    assert "detects >" in res.output and "paired" in res.output
    assert "timing not judged against a reference" in res.output  # said, never silent
    # compact: no definitions; progress lines go to stderr only (res.stdout is the report)
    assert "rtol 1e-06" not in res.output and "repeat 1/" not in res.stdout
    verbose = cli("--baseline", str(baseline), "--scenarios", SCEN, "--verbose")
    assert verbose.exit_code == 0, verbose.output
    assert "rtol 1e-06" in verbose.output and "max(25%" in verbose.output
    assert "p < 0.01" in verbose.output and "repeat 1/" in verbose.output
    quiet = cli("--baseline", str(baseline), "--scenarios", SCEN, "--quiet")
    assert quiet.exit_code == 0 and quiet.output.strip().startswith("deterministic: ok")
    assert len(quiet.output.strip().splitlines()) == 1


def test_change_column_is_the_ratio_of_the_medians() -> None:
    """0.184 -> 0.195 reads +6.0 % (the ratio of the medians shown), whatever the paired
    median of per-step ratios (the gate's statistic, its own column) says."""
    rep = RegressReport(Path("b.json"), False, {}, calibration_ms=1.0)
    rep.timing.append(TimingCheck("s", "qp-mpc", "step", 0.184, 0.195, 0.005, 0.5, "same",
                                     threshold=0.25, passes=["same"], changes=[0.005]))
    lines = render_tables(rep, [])
    row = next(line for line in lines.splitlines() if line.startswith("s "))
    assert "+6.0%" in row and "+0.5%" in row


def _slow_report(other_cpu: str | None) -> RegressReport:
    rep = RegressReport(Path("b.json"), False, {"fail_on_timing": True}, calibration_ms=1.0)
    rep.timing = [TimingCheck("servo_network", "qp-mpc", "step", 1.0, 1.5, 0.5, 1e-9,
                              "slower", 0.25, ["slower", "slower"], [0.5, 0.5])]
    rep.timing_other_cpu = other_cpu
    return rep


def test_a_confirmed_slowdown_fails_only_against_timings_of_this_cpu() -> None:
    same = _slow_report(None)
    assert same.exit_code == 1 and "failing: --fail-on-timing" in same.verdict_line()
    other = _slow_report("Intel(R) Xeon(R) Processor")
    assert other.exit_code == 0
    line = other.verdict_line()
    assert "timing NOT judged" in line and "from another CPU, Intel(R) Xeon(R)" in line
    assert "not failing: baseline timings from another CPU" in line
    other.timing = []  # nothing slower: still never a plain "ok" on another CPU's timings
    line = other.verdict_line()
    assert "timing NOT judged" in line and "timing: ok" not in line


def test_a_confirmed_slowdown_against_the_reference_fails_on_any_cpu() -> None:
    """A/B in this job: the baseline's CPU model does not matter to the timing verdict."""
    rep = _slow_report("Intel(R) Xeon(R) Processor")
    rep.reference = "0123456789ab"
    assert rep.exit_code == 1
    line = rep.verdict_line()
    assert "timing (A/B in this job against reference 0123456789ab)" in line
    assert "failing: --fail-on-timing" in line
    rep.dependency_changes = ["dependencies: numpy>=1.24 -> numpy>=2"]
    assert "the reference's dependencies differ" in rep.verdict_line()
