"""The registry of plants: `plant.kind` of a scenario names one entry.

Each plant module registers its kind next to its class: the factory, and for a plant given
by named physical parameters (an ODE), their defaults and the (n, m) it needs; a plant
without defaults takes `plant.modes` (the linear family). Discovery, on first use: every
module under `hftpc_bench.world.plants`, the entry-point group `hftpc_bench.plants`, then
the plugin files of HFTPC_BENCH_PLUGINS (plugins.py). docs/extending.md shows a plant file.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hftpc_bench import plugins
from hftpc_bench.errors import InputError, UnknownNameError
from hftpc_bench.model.records import Scenario

ENTRY_POINT_GROUP = "hftpc_bench.plants"

PlantFactory = Callable[[Scenario, np.random.Generator], object]


@dataclass(frozen=True)
class PlantEntry:
    """One registered plant kind."""

    kind: str
    factory: PlantFactory
    # named physical parameters and their defaults; None: the plant takes plant.modes
    defaults: Mapping[str, float] | None = None
    dims: tuple[int, int] | None = None  # the (n, m) a named plant needs
    output_unit: str = "output units"  # the tracked output's unit in the report

    @property
    def takes_modes(self) -> bool:
        return self.defaults is None


_entries: dict[str, PlantEntry] = {}
_state = {"builtins": False, "discovering": False}


def register(kind: str, *, factory: PlantFactory, defaults: Mapping[str, float] | None = None,
             dims: tuple[int, int] | None = None, output_unit: str = "output units",
             replace: bool = False) -> PlantFactory:
    """Register plant `kind` (a kind registered already needs `replace=True`)."""
    _ensure_builtins()
    if kind in _entries and not replace:
        raise InputError(f"plant kind '{kind}' is registered already; pass replace=True to "
                         "substitute it")
    if (defaults is None) != (dims is None):
        raise InputError(f"plant kind '{kind}': give both `defaults` and `dims` (a plant of "
                         "named parameters) or neither (a plant of plant.modes)")
    _entries[kind] = PlantEntry(kind, factory, None if defaults is None else dict(defaults),
                                dims, output_unit)
    plugins.note_registration()
    return factory


def _ensure_builtins() -> None:
    """Import the package's modules and the entry points once (each registers itself)."""
    plugins.discover_builtins(_state, Path(__file__).resolve().parent,
                              "hftpc_bench.world.plants.", ENTRY_POINT_GROUP)


def entries() -> dict[str, PlantEntry]:
    """Every registered plant kind, sorted."""
    _ensure_builtins()
    plugins.load_plugins()  # every plugin file named since the last call (each runs once)
    return dict(sorted(_entries.items()))


def plant_entry(kind: str) -> PlantEntry:
    known = entries()
    if kind not in known:
        raise UnknownNameError(f"unknown plant kind '{kind}'; known: {', '.join(known)}")
    return known[kind]


def named_plant_parameters(kind: str, given: dict, n: int, m: int) -> dict:
    """Defaults merged with the given parameters; unknown names and wrong sizes rejected."""
    e = plant_entry(kind)
    defaults, (n_need, m_need) = e.defaults or {}, e.dims or (n, m)
    unknown = sorted(set(given) - set(defaults))
    if unknown:
        raise InputError(f"unknown parameter(s) {', '.join(unknown)} for plant '{kind}'; known: "
                         f"{', '.join(sorted(defaults))}")
    if (n, m) != (n_need, m_need):
        raise InputError(f"plant '{kind}' has {n_need} states and {m_need} inputs but the model "
                         f"has {n} and {m}")
    params = dict(defaults)
    params.update({k: float(v) for k, v in given.items()})
    for k, v in params.items():
        if not np.isfinite(v):
            raise InputError(f"parameter '{k}' must be finite")
    return params


def make_plant(scenario: Scenario, rng: np.random.Generator):
    """The plant of a scenario, with its own random stream for delays and parameter draws."""
    return plant_entry(scenario.plant.kind).factory(scenario, rng)
