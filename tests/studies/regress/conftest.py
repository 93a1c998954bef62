"""One small baseline (kothare1996_angular, 30 steps), recorded once per test session in a
temporary directory; every test compares a fresh in-process run against it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from hftpc_bench.studies.regress.command import run_regress

from .support import SCEN, STEPS


@pytest.fixture(scope="session")
def baseline(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("regress") / "baseline.json"
    rep = run_regress(path, scenarios=[SCEN], update=True, steps=STEPS, noise_passes=2,
                      reason="test fixture")
    assert rep.updated and rep.exit_code == 0
    return path


@pytest.fixture
def own_baseline(baseline: Path, tmp_path: Path) -> Path:
    """A private copy, for tests that edit the baseline."""
    dst = tmp_path / "baseline.json"
    shutil.copy(baseline, dst)
    return dst
