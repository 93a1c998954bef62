"""What happened during one controller's closed loop, as typed records (summary.json's
`events` of a controller: `to_dict` is the stored form, keys k, t, event, detail)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True, slots=True)
class RunEvent:
    """One event of a run: its kind, the step k (and time t) it happened at, and a detail
    text where there is one (`invalid_solve_time`'s value). The closed loop's own kinds
    (loop/closed_loop.py) are fault_detected, controller_error, step_over_budget, diverged
    and invalid_solve_time; a controller's `ControlResult.event` text (e.g.
    "switched_to_faulty_set") is recorded as an event of that kind."""

    kind: str
    k: int
    t: float | None = None  # None: not recorded (the stored dict has no "t")
    detail: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """The stored form: {"k", "t", "event", "detail"}, absent parts left out."""
        d: dict[str, Any] = {"k": self.k}
        if self.t is not None:
            d["t"] = self.t
        d["event"] = self.kind
        if self.detail is not None:
            d["detail"] = self.detail
        return d
