"""Design-time feasibility of the controllers, reported in plain words by `validate`."""

from __future__ import annotations

from hftpc_bench.errors import DesignError
from hftpc_bench.model.records import Scenario


def design_notes(sc: Scenario) -> list[str]:
    from hftpc_bench.controllers import make_controller

    notes: list[str] = []
    for name in sc.controllers:
        if name != "hftpc":
            continue
        try:
            ctrl = make_controller(name, sc)
        except DesignError as exc:
            notes.append(f"{name}: design infeasible: {exc}")
            continue
        notes.extend(f"{name}: {msg}" for msg in ctrl.info().design_notes)
    return notes
