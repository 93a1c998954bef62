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


SLOW_QP_MPC_PLUGIN = Path(__file__).resolve().parent / "plugins" / "slow_qp_mpc.py"


@pytest.fixture
def slow_qp_mpc(tmp_path, monkeypatch):
    """A plugin file (a fresh copy per test, so this process executes it again) that
    replaces qp-mpc by one with a busy-wait of `seconds` per step; returns
    `use(seconds) -> path`, which also names the file in HFTPC_BENCH_PLUGINS for fresh
    processes. The shipped qp-mpc is registered back afterwards."""
    from hftpc_bench.controllers.registry import entry, register
    from hftpc_bench.plugins import PLUGINS_ENV, load_plugins

    original = entry("qp-mpc")
    path = tmp_path / "slow_qp_mpc.py"
    path.write_text(SLOW_QP_MPC_PLUGIN.read_text(encoding="utf-8"), encoding="utf-8")

    def use(seconds: float) -> Path:
        monkeypatch.setenv("SLOW_QP_MPC_S", f"{seconds:.6f}")
        monkeypatch.setenv(PLUGINS_ENV, str(path))
        load_plugins()
        return path

    yield use
    register(original.name, settings=original.settings, aliases=original.aliases,
             replace=True)(original.factory)


@pytest.fixture
def crashing_qp(monkeypatch):
    """Every QP solve raises RuntimeError(message): qpsolvers' route and the direct DAQP
    workspace of backends/qp_direct.py (the default route of qp-mpc with daqp)."""
    import daqp  # backends/qp_direct.py imports it when it prepares a workspace
    import qpsolvers

    def crash(message: str = "solver crashed") -> None:
        def boom(*_args, **_kwargs):
            raise RuntimeError(message)

        class CrashingDAQP:
            settings: dict = {}

            def setup(self, *args, **kwargs):
                return None

            def update(self, **kwargs):
                return None

            def solve(self):
                raise RuntimeError(message)

        monkeypatch.setattr(qpsolvers, "solve_problem", boom)
        monkeypatch.setattr(daqp, "Model", CrashingDAQP)

    return crash
