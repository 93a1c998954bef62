"""The regression gate: it passes an unchanged tree and catches the regressions it exists for.

One small baseline (kothare1996_angular, 30 steps) is recorded once per module in a temporary
directory; every test compares a fresh in-process run against it.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.studies.regress import command as rg

SCEN = "kothare1996_angular"
STEPS = 30


@pytest.fixture(scope="module")
def baseline(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("regress") / "baseline.json"
    rep = rg.run_regress(path, scenarios=[SCEN], update=True, steps=STEPS, noise_passes=2,
                         reason="test fixture")
    assert rep.updated and rep.exit_code == 0
    return path


@pytest.fixture(autouse=True)
def no_reference(monkeypatch) -> None:
    """These tests judge against the baseline's timings (the fallback); the A/B gate's own
    tests are in tests/studies/regress/test_ab.py. (A plugin reaches both A/B sides alike,
    so a slowed plugin controller is no A/B slowdown.)"""
    import contextlib

    from hftpc_bench.studies.regress.reference import Reference

    @contextlib.contextmanager
    def none(_doc, directory=None):
        yield Reference(None, None, "tests: no reference")

    monkeypatch.setattr(rg, "reference_code", none)


def _cli(*args: str):
    return CliRunner().invoke(app, ["regress", *args])


# --------------------------------------------------------------------------- regressions


@pytest.mark.slow
def test_slowdown_fails_only_with_fail_on_timing(baseline: Path, slow_qp_mpc) -> None:
    doc = json.loads(baseline.read_text())
    median_ms = doc["scenarios"][SCEN]["controllers"]["qp-mpc"]["timing"]["step_ms"]["median"]
    # a plugin qp-mpc that busy-waits four steps more (5x), in the fresh processes too: a
    # 2x slowdown of a sub-0.1 ms step was once left unconfirmed under load in CI
    plugin = slow_qp_mpc(4 * median_ms / 1000)
    # judged whatever the neighbours do: qp-mpc's sub-millisecond steps are rarely preempted
    args = ("--baseline", str(baseline), "--scenarios", SCEN, "--min-cpu-share", "0",
            "--plugin", str(plugin))
    res = _cli(*args, "--fail-on-timing")
    assert res.exit_code == 1, res.output
    assert "confirmed slower (failing: --fail-on-timing)" in res.output
    assert "deterministic: ok" in res.output
    res = _cli(*args)
    assert res.exit_code == 0, res.output
    assert "confirmed slower (not failing: pass --fail-on-timing)" in res.output
    assert "qp-mpc on kothare1996_angular" in res.output
