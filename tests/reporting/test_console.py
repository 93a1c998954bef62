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


def test_piped_lines_keep_coming_while_nothing_advances(capsys) -> None:
    import threading

    now = [0.0]
    bar = LineProgress("sweep demo", 8, every=5.0, unit="tasks", ticker=False)
    bar._clock = lambda: now[0]
    bar.t0, bar.next = 0.0, 5.0
    for t in (1.0, 4.9):  # quiet seconds: no line yet
        now[0] = t
        bar._maybe_line()
    assert capsys.readouterr().err == ""
    now[0] = 5.2  # 5 s without a task ending: the ticker's call prints anyway
    bar._maybe_line()
    assert "sweep demo: 0/8 tasks, 5 s" in capsys.readouterr().err
    ticking = LineProgress("run", 3, every=5.0)
    thread = next(t for t in threading.enumerate() if t.name == "progress-lines")
    ticking.close()
    thread.join(timeout=30)
    assert not thread.is_alive()  # close() stops it


def test_note_announces_a_silent_phase_unless_quiet(capsys) -> None:
    StepProgress(True).note("writing figures ...")
    StepProgress(False).note("hidden")
    assert capsys.readouterr().err == "writing figures ...\n"


def test_json_rows_give_numbers_beside_the_text() -> None:
    from types import SimpleNamespace

    from hftpc_bench.reporting.console import json_document

    from .synthetic_run import synthetic_run

    _, summary = synthetic_run()
    doc = json_document(SimpleNamespace(summary=summary, run_dir="d", status="complete"))
    rows = {r["row"]: r for r in doc["table"]}
    conv = rows["Convergence time (s)"]
    h = summary["controllers"]["hftpc"]["metrics"]["convergence_time_s"]
    assert conv["numbers"]["hftpc"] == h and conv["values"]["hftpc"] == f"{h:.3f}"
    pos = rows["Error dynamics (rad)"]["numbers"]["qp-mpc"]
    assert isinstance(pos, list) and len(pos) == 2 and pos[0] <= pos[1]
    assert rows["Run status (steps run / total)"]["numbers"]["hftpc"] is None  # text only
