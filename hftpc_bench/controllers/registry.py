"""The registry of controllers: the one list of them.

Each controller module registers itself next to its class: its name, the spellings its
YAML section may also use (aliases), its Settings model (controllers/settings.py; the
Settings' `preview_steps()` is its reference preview length) and a factory. Discovery, on
first use: every module under the `hftpc_bench.controllers` package, the entry-point group
`hftpc_bench.controllers`, then the plugin files of HFTPC_BENCH_PLUGINS (plugins.py).
docs/extending.md shows a complete controller in one file.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from hftpc_bench import plugins
from hftpc_bench.controllers.base import Controller
from hftpc_bench.controllers.settings import ControllerSettings
from hftpc_bench.errors import InputError, UnknownNameError
from hftpc_bench.model.records import Scenario

ENTRY_POINT_GROUP = "hftpc_bench.controllers"

ControllerFactory = Callable[[Scenario], Controller]
#: `validate`'s design check of one controller: its design notes on a scenario (the
#: scenario holds the controller's Settings under its registered name)
DesignCheck = Callable[[Scenario], Sequence[str]]


@dataclass(frozen=True)
class ControllerEntry:
    """One registered controller."""

    name: str
    settings: type[ControllerSettings]
    factory: ControllerFactory
    aliases: tuple[str, ...] = ()
    design_check: DesignCheck | None = None  # None: build it, read info().design_notes

    def design_notes(self, scenario: Scenario) -> tuple[str, ...]:
        """What `validate` says of its design on `scenario` (DesignError: infeasible)."""
        if self.design_check is not None:
            return tuple(self.design_check(scenario))
        return tuple(self.factory(scenario).info().design_notes)

    @property
    def section_keys(self) -> tuple[str, ...]:
        """The keys its YAML section may have under `controllers:` (name first)."""
        ident = self.name.replace("-", "_")
        return tuple(dict.fromkeys((self.name, *self.aliases, ident)))


_entries: dict[str, ControllerEntry] = {}
_state = {"builtins": False, "discovering": False}


def register(name: str, *, settings: type[ControllerSettings], aliases: tuple[str, ...] = (),
             replace: bool = False, design_check: DesignCheck | None = None,
             ) -> Callable[[ControllerFactory], ControllerFactory]:
    """Decorator for a controller's factory `factory(scenario) -> controller`.

    A name that is registered already is refused unless `replace=True` (a plugin that wraps
    or substitutes a shipped controller says so). `design_check(scenario) -> notes` is
    what `validate` runs (default: build the controller, read `info().design_notes`); a
    controller whose construction is too costly for a check passes a cheaper one."""
    if not (isinstance(settings, type) and issubclass(settings, ControllerSettings)):
        raise InputError(f"controller '{name}': settings must be a ControllerSettings "
                         "subclass (hftpc_bench.controllers.settings)")

    def deco(factory: ControllerFactory) -> ControllerFactory:
        _ensure_builtins()
        if name in _entries and not replace:
            raise InputError(f"controller '{name}' is registered already; pass replace=True "
                             "to substitute it")
        _entries[name] = ControllerEntry(name, settings, factory, tuple(aliases), design_check)
        plugins.note_registration()
        return factory

    return deco


def _ensure_builtins() -> None:
    """Import the package's modules and the entry points once (each registers itself)."""
    plugins.discover_builtins(_state, Path(__file__).resolve().parent,
                              "hftpc_bench.controllers.", ENTRY_POINT_GROUP)


def _ensure_loaded() -> None:
    """The built-ins, then every plugin file named since the last call (each runs once)."""
    _ensure_builtins()
    plugins.load_plugins()


def entries() -> dict[str, ControllerEntry]:
    """Every registered controller by name, sorted."""
    _ensure_loaded()
    return dict(sorted(_entries.items()))


def controller_names() -> list[str]:
    return list(entries())


def entry(name: str, key: str = "controller") -> ControllerEntry:
    """The controller `name` (UnknownNameError naming `key` and the known names)."""
    known = entries()
    if name not in known:
        raise UnknownNameError(unknown_message(name), key=key)
    return known[name]


def unknown_message(name: str, labels: tuple[str, ...] | list[str] = ()) -> str:
    """`labels`: the scenario's variant labels, known beside the registered names."""
    import difflib

    names = controller_names() + [lb for lb in labels if lb not in _entries]
    close = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
    hint = f" (did you mean '{close[0]}'?)" if close else ""
    return (f"unknown controller '{name}'{hint}; known: {', '.join(names)} (a controller of "
            "a plugin file needs --plugin FILE.py; docs/extending.md)")


def default_settings() -> dict[str, ControllerSettings]:
    """Every controller's Settings with its defaults (a scenario that does not mention it)."""
    return {name: e.settings() for name, e in entries().items()}


def preview_steps(sc: Scenario, name: str) -> int:
    """How many reference samples beyond step k controller `name` reads (0 for a name the
    scenario has no settings of: an injected controller outside the registry)."""
    if name not in sc.controller_settings:
        return 0
    return int(sc.settings_of(name).preview_steps())


def scenario_names(sc: Scenario) -> list[str]:
    """What `--controller` may name on scenario `sc`: the registered controllers and the
    scenario's labelled variants (spec/variants.py)."""
    return controller_names() + [label for label, _ in sc.variants]


def check_name(sc: Scenario, name: str, key: str = "controller") -> None:
    """UnknownNameError (naming `key`, with a did-you-mean) unless `name` is registered or
    one of the scenario's variant labels."""
    if name not in scenario_names(sc):
        raise UnknownNameError(unknown_message(name, [lb for lb, _ in sc.variants]), key=key)


def _as_base(name: str, scenario: Scenario) -> tuple[ControllerEntry, Scenario]:
    """The registry entry behind `name` and the scenario its factory reads: a labelled
    variant's Settings in its base's place (so a variant with its base's settings is that
    base)."""
    base = scenario.base_of(name)
    if base != name:
        from dataclasses import replace

        own = scenario.controller_settings.with_item(base, scenario.settings_of(name))
        scenario = replace(scenario, controller_settings=own)
    return entry(base), scenario


def make_controller(name: str, scenario: Scenario) -> Controller:
    """Controller `name` (a labelled variant: its base's factory on its own Settings)."""
    found, scenario = _as_base(name, scenario)
    return found.factory(scenario)


def design_notes(scenario: Scenario, name: str) -> tuple[str, ...]:
    """Controller `name`'s design notes for `validate` (a variant: its base's check on its
    own Settings); DesignError when the design is infeasible."""
    found, scenario = _as_base(name, scenario)
    return found.design_notes(scenario)


def controller_designs(sc: Scenario, names: list[str]) -> dict[str, dict[str, str]]:
    """{name: {base, fault_accommodation, settings}} of the run's controllers: `settings` is
    a fingerprint of every other setting, so two variants with the same base and the same
    fingerprint differ only in their fault accommodation (reporting/ablation.py)."""
    import hashlib
    import json

    out = {}
    for name in names:
        if name not in sc.controller_settings:
            continue
        st = sc.settings_of(name)
        rest = json.dumps(st.model_dump(exclude={"fault_accommodation"}), sort_keys=True,
                          default=str)
        out[name] = {"base": sc.base_of(name),
                     "fault_accommodation": str(getattr(st, "fault_accommodation", "estimate")),
                     "settings": hashlib.sha256(rest.encode()).hexdigest()[:12]}
    return out
