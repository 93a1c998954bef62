"""The regression set's files are the shipped scenarios, found by name as `run` finds them,
so an installed wheel runs `regress` too (regress/benchmark_set.py)."""

from __future__ import annotations

from pathlib import Path

from hftpc_bench.spec.shipped import shipped_root
from hftpc_bench.studies.regress.benchmark_set import BENCHMARK_SET, scenario_file


def test_every_member_is_a_shipped_scenario() -> None:
    root = shipped_root("scenarios")
    for name in BENCHMARK_SET:
        path = scenario_file(name)
        assert path.is_file(), name
        assert path.resolve().is_relative_to(root.resolve())


def test_a_checkout_names_its_own_files(tmp_path: Path) -> None:
    assert scenario_file("kothare1996_angular", tmp_path) == (
        tmp_path / "scenarios" / "validation" / "kothare1996_angular.yaml")
