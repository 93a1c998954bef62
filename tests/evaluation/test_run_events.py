"""RunEvent (evaluation/run_events.py): typed inside, the same dicts in summary.json."""

from __future__ import annotations

import dataclasses

import pytest

from hftpc_bench.evaluation.run_events import RunEvent


def test_the_stored_form_keeps_the_key_order_and_leaves_absent_parts_out() -> None:
    assert list(RunEvent("fault_detected", 12, 1.2).to_dict().items()) == [
        ("k", 12), ("t", 1.2), ("event", "fault_detected")]
    assert list(RunEvent("invalid_solve_time", 3, detail="solve time -5.0 s").to_dict()) == [
        "k", "event", "detail"]


def test_an_event_is_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        RunEvent("diverged", 4, 0.4).k = 5  # type: ignore[misc]
