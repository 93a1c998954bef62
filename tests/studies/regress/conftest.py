"""One small baseline (kothare1996_angular, 30 steps), recorded once per test session in a
temporary directory; every test compares a fresh in-process run against it.

Its deterministic part is recorded live (deterministic whatever the load); its timing part
is replaced by the fixed, committed samples of data/fixed_timing.json with fixed thresholds,
so that no timing verdict of these tests depends on how busy the machine running them is.
No reference code is timed (`no_reference` is autouse): the tests of the A/B gate replace
its measurements with fixed samples, or time a reference themselves (marked slow)."""

from __future__ import annotations

import contextlib
import json
import shutil
from pathlib import Path

import pytest

from hftpc_bench.studies.regress import command
from hftpc_bench.studies.regress.baseline import write_baseline
from hftpc_bench.studies.regress.command import run_regress
from hftpc_bench.studies.regress.reference import Reference

from .support import SCEN, STEPS

FIXED_TIMING = Path(__file__).with_name("data") / "fixed_timing.json"
NO_REFERENCE_NOTE = "the tests' gate times no reference"


def with_fixed_timing(path: Path) -> None:
    """The baseline at `path` with the committed samples and thresholds as its timings (the
    timings are outside the deterministic digest, so its integrity holds)."""
    fixed = json.loads(FIXED_TIMING.read_text())
    doc = json.loads(path.read_text())
    for ctrl, e in doc["scenarios"][SCEN]["controllers"].items():
        e["timing"].update(fixed["controllers"][ctrl])
    write_baseline(path, doc)


@pytest.fixture(scope="session")
def baseline(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("regress") / "baseline.json"
    rep = run_regress(path, scenarios=[SCEN], update=True, steps=STEPS, noise_passes=2,
                      reason="test fixture")
    assert rep.updated and rep.exit_code == 0
    with_fixed_timing(path)
    return path


@pytest.fixture
def own_baseline(baseline: Path, tmp_path: Path) -> Path:
    """A private copy, for tests that edit the baseline."""
    dst = tmp_path / "baseline.json"
    shutil.copy(baseline, dst)
    return dst


@pytest.fixture(autouse=True)
def no_reference(monkeypatch) -> None:
    """The gate without a reference to time: it judges against the baseline's timings."""

    @contextlib.contextmanager
    def none(_doc, directory=None):
        yield Reference(None, None, NO_REFERENCE_NOTE)

    monkeypatch.setattr(command, "reference_code", none)
