"""The terminal output of a run (hftpc_bench/reporting/console.py)."""

from __future__ import annotations

from hftpc_bench.reporting.console import LineProgress, StepProgress


def test_piped_progress_lines_name_what_they_count(capsys) -> None:
    tasks = StepProgress(True, unit="tasks")
    tasks.tty = False  # piped, as in CI
    bar = tasks("sweep demo", 4)
    bar.advance(4)
    bar.close()
    assert "sweep demo: 4/4 tasks" in capsys.readouterr().err
    steps = LineProgress("hftpc", 20, every=3600.0)
    steps.advance(7)
    steps.close()
    assert "hftpc: 7/20 steps" in capsys.readouterr().err
    assert StepProgress(False)("quiet", 3) is None
