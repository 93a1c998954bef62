"""The registry of estimators: `observer.design` of a scenario names one entry.

Each estimator module registers its design names next to its class: a factory
`factory(model, settings, x0_hat) -> Estimator` (base.py), and optionally `check`, the
design's own checks of its settings against the model (spec/build_observer.py reports them
at the file's key and line), and `warnings`, what `validate` says of the model for it
(model/diagnostics.py). Discovery, on first use: every module under
`hftpc_bench.estimation`, the entry-point group `hftpc_bench.estimators`, then the plugin
files of HFTPC_BENCH_PLUGINS (plugins.py). docs/extending.md shows an estimator file.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hftpc_bench import plugins
from hftpc_bench.errors import InputError, UnknownNameError
from hftpc_bench.estimation.base import Estimator
from hftpc_bench.model.records import ControllerModel, ObserverSettings

ENTRY_POINT_GROUP = "hftpc_bench.estimators"

EstimatorFactory = Callable[[ControllerModel, ObserverSettings, np.ndarray], Estimator]


@dataclass(frozen=True)
class SettingsProblem:
    """What a design's `check` finds wrong with its settings on a model. `key`: the path
    below the observer's section (`("poles",)`), or with `from_top` a path from the top of
    the file (`("model", "modes", 0, "C")`); `dimension`: a dimension mismatch."""

    message: str
    key: tuple = ()
    from_top: bool = False
    dimension: bool = False


SettingsCheck = Callable[[ObserverSettings, ControllerModel], Iterable[SettingsProblem]]
ModelWarnings = Callable[[ControllerModel, ObserverSettings], list[str]]


def _no_problems(settings: ObserverSettings, model: ControllerModel) -> list[SettingsProblem]:
    return []


def _no_warnings(model: ControllerModel, settings: ObserverSettings) -> list[str]:
    return []


@dataclass(frozen=True)
class EstimatorEntry:
    """One registered estimator design."""

    name: str
    factory: EstimatorFactory
    check: SettingsCheck = _no_problems
    warnings: ModelWarnings = _no_warnings


_entries: dict[str, EstimatorEntry] = {}
_state = {"builtins": False, "discovering": False}


def register(name: str, *, check: SettingsCheck | None = None,
             warnings: ModelWarnings | None = None,
             replace: bool = False) -> Callable[[EstimatorFactory], EstimatorFactory]:
    """Decorator for an estimator's factory `factory(model, settings, x0_hat) -> estimator`
    under design name `name` (a name registered already is refused unless `replace=True`)."""

    def deco(factory: EstimatorFactory) -> EstimatorFactory:
        _ensure_builtins()
        if name in _entries and not replace:
            raise InputError(f"estimator '{name}' is registered already; pass replace=True "
                             "to substitute it")
        _entries[name] = EstimatorEntry(name, factory, check or _no_problems,
                                        warnings or _no_warnings)
        plugins.note_registration()
        return factory

    return deco


def _ensure_builtins() -> None:
    """Import the package's modules and the entry points once (each registers itself)."""
    plugins.discover_builtins(_state, Path(__file__).resolve().parent,
                              "hftpc_bench.estimation.", ENTRY_POINT_GROUP)


def entries() -> dict[str, EstimatorEntry]:
    """Every registered estimator design by name, sorted."""
    _ensure_builtins()
    plugins.load_plugins()  # every plugin file named since the last call (each runs once)
    return dict(sorted(_entries.items()))


def estimator_names() -> list[str]:
    return list(entries())


def unknown_message(name: str) -> str:
    names = estimator_names()
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return (f"unknown observer design '{name}'{hint}; known: {', '.join(names)} (an "
            "estimator of a plugin file needs --plugin FILE.py; docs/extending.md)")


def estimator_entry(name: str, key: str = "observer.design") -> EstimatorEntry:
    """The estimator design `name` (UnknownNameError naming `key`, with a did-you-mean)."""
    known = entries()
    if name not in known:
        raise UnknownNameError(unknown_message(name), key=key)
    return known[name]


def make_estimator(model: ControllerModel, settings: ObserverSettings,
                   x0_hat: np.ndarray) -> Estimator:
    """The estimator of `settings.design` for `model`, starting from `x0_hat`."""
    return estimator_entry(settings.design).factory(model, settings, x0_hat)
