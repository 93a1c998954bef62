"""Design-time feasibility of the controllers, reported in plain words by `validate`."""

from __future__ import annotations

from hftpc_bench.errors import DesignError
from hftpc_bench.model.records import Scenario


def design_notes(sc: Scenario) -> list[str]:
    """Every controller the scenario runs (variants too), each by its registry entry's design
    check (controllers/registry.py: by default the controller built, its info's notes)."""
    from hftpc_bench.controllers.registry import design_notes as notes_of

    notes: list[str] = []
    for name in sc.controllers:
        try:
            own = notes_of(sc, name)
        except DesignError as exc:
            notes.append(f"{name}: design infeasible: {exc}")
            continue
        notes.extend(f"{name}: {msg}" for msg in own)
    return notes
