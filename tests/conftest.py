from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SCENARIOS = ROOT / "scenarios"
SEED_SCENARIOS = ["servo_network", "switched_process", "fuzzy_pendulum", "hybrid_arm"]


@pytest.fixture(autouse=True)
def _isolated_cache(tmp_path, monkeypatch):
    """Offline tables are cached on disk; keep each test's cache private."""
    monkeypatch.setenv("HFTPC_BENCH_CACHE", str(tmp_path / "cache"))


def scenario_path(name: str) -> Path:
    p = SCENARIOS / f"{name}.yaml"
    return p if p.exists() else SCENARIOS / "validation" / f"{name}.yaml"
