"""Plugin files: extra controllers, plants, estimators, metrics and SDP solvers in .py files
named in HFTPC_BENCH_PLUGINS.

The CLI's `--plugin FILE.py` puts the files into the environment variable (os.pathsep
between them), so fresh processes and pool workers load the same plugins as their parent.
Each file is executed once per process; it registers through the public registries
(`hftpc_bench.controllers.registry.register`, `hftpc_bench.world.plants.registry.register`,
`hftpc_bench.estimation.registry.register`,
`hftpc_bench.evaluation.metric_catalog.register_metric`,
`hftpc_bench.backends.sdp.register_sdp_backend`).
See docs/extending.md.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import pkgutil
import sys
from pathlib import Path

from hftpc_bench.errors import InputError

PLUGINS_ENV = "HFTPC_BENCH_PLUGINS"

_loaded: set[str] = set()
_registrations = {"count": 0}


def discover_builtins(state: dict, folder: Path, prefix: str, entry_point_group: str) -> None:
    """Import every module below a registry's package folder (named `prefix` + module) and
    load the installed entry points of `entry_point_group`, once: each registers itself.

    `state` holds the registry's "builtins" (done) and "discovering" (in progress: a module
    that registers while being imported must not start the discovery again) flags. The
    folder is walked without importing its package, so no import cycle arises."""
    if state["builtins"] or state["discovering"]:
        return
    state["discovering"] = True
    try:
        for info in pkgutil.walk_packages([str(folder)], prefix):
            importlib.import_module(info.name)
        from importlib.metadata import entry_points

        for ep in entry_points(group=entry_point_group):
            ep.load()
    finally:
        state["discovering"] = False
    state["builtins"] = True


def note_registration() -> None:
    """Called by the registries for every name registered (a plugin must register one)."""
    _registrations["count"] += 1


def plugin_files() -> list[str]:
    return [p for p in os.environ.get(PLUGINS_ENV, "").split(os.pathsep) if p.strip()]


def add_plugin_files(paths: list[str]) -> None:
    """Append `paths` (made absolute) to the environment variable, for this process and every
    process it starts."""
    given = plugin_files()
    for p in paths:
        path = str(Path(p).resolve())
        problem = not_a_plugin_file(Path(path))
        if problem:
            raise InputError(problem, file=str(p), key="--plugin")
        if path not in given:
            given.append(path)
    os.environ[PLUGINS_ENV] = os.pathsep.join(given)


def not_a_plugin_file(path: Path) -> str:
    """Why `path` cannot be a plugin file ("" if it can be): missing, a directory, a device."""
    if not path.exists():
        return "plugin file not found"
    if path.is_dir():
        return "is a directory; --plugin takes a .py file"
    if not path.is_file():
        return "is not a regular file (a device or a pipe); --plugin takes a .py file"
    if path.suffix != ".py":
        return "is not a .py file; --plugin takes a Python file"
    return ""


def module_name(path: str) -> str:
    """A stable module name per file, so pickled objects of a plugin resolve in workers."""
    digest = hashlib.sha256(path.encode()).hexdigest()[:12]
    return f"hftpc_bench_plugin_{Path(path).stem}_{digest}"


def load_plugins() -> None:
    """Execute every plugin file not executed yet in this process (InputError, exit 2, for
    a file that is missing, fails to import or registers nothing)."""
    for raw in plugin_files():
        path = str(Path(raw).resolve())
        if path in _loaded:
            continue
        _loaded.add(path)
        problem = not_a_plugin_file(Path(path))
        if problem:
            raise InputError(f"{problem} (from {PLUGINS_ENV})", file=raw)
        name = module_name(path)
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise InputError("not a Python file that can be imported as a plugin", file=raw)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        before = _registrations["count"]
        try:
            spec.loader.exec_module(module)
        except InputError as exc:  # e.g. a name registered twice: say which file did it
            sys.modules.pop(name, None)
            if exc.file:
                raise
            raise InputError(exc.detail, file=raw, key=exc.key, line=exc.line) from None
        except (Exception, SystemExit) as exc:  # noqa: BLE001 - the user's file: input
            sys.modules.pop(name, None)
            what = (f"called sys.exit({exc.code!r})" if isinstance(exc, SystemExit)
                    else f"{type(exc).__name__}: {str(exc)[:300]}")
            raise InputError(f"the plugin failed to import: {what}", file=raw) from None
        if _registrations["count"] == before:
            raise InputError("the plugin registers no controller, plant, estimator, metric or "
                             "SDP solver (call hftpc_bench.controllers.registry.register, "
                             "hftpc_bench.world.plants.registry.register, "
                             "hftpc_bench.estimation.registry.register, "
                             "hftpc_bench.evaluation.metric_catalog.register_metric or "
                             "hftpc_bench.backends.sdp.register_sdp_backend; "
                             "docs/extending.md)", file=raw)
