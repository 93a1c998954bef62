"""The arguments of a run, checked once for every entry point (the CLI's `run`, `api.run`):
the same schema limits as the file, and a Python caller's wrong types named as the argument
(`InputError`, exit 2), never a raw TypeError or a silently truncated 2.5 steps."""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Iterable
from dataclasses import replace
from typing import Any

from hftpc_bench.errors import InputError
from hftpc_bench.model.records import Scenario


def whole_number(value: Any, key: str) -> int:
    """An int argument: True, 2.5, nan, '5' are refused (not rounded or parsed)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise InputError(f"{key} must be an integer (got {_shown(value)})", key=key)
    return int(value)


def _shown(value: Any) -> str:
    text = repr(value)
    return (text if len(text) <= 80 else text[:60] + "...") + f" of type {type(value).__name__}"


def controller_list(controllers: Any, key: str = "controllers") -> list[str] | None:
    """None (the scenario's), or a non-empty list of names (text); whether each is registered
    or one of the scenario's variant labels is prepare_run's check (it has the scenario)."""
    if controllers is None:
        return None
    if isinstance(controllers, (str, bytes)):
        raise InputError(f"{key} must be a list of controller names, not one string (write "
                         f"[{controllers!r}])", key=key)
    if not isinstance(controllers, Iterable) or isinstance(controllers, dict):
        raise InputError(f"{key} must be a list of controller names (got {_shown(controllers)})",
                         key=key)
    names = list(controllers)
    if not names:
        raise InputError(f"{key} is empty; pass None for the scenario's controllers", key=key)
    for i, name in enumerate(names):
        if not isinstance(name, str):
            raise InputError(f"a controller name must be text (got {_shown(name)})",
                             key=f"{key}[{i}]")
    return names


def checked_scenario(sc: Any, key: str = "scenario") -> Scenario:
    """A Scenario record, a shipped name or a YAML path; a record changed after loading
    (dataclasses.replace) is checked again on the fields a replace can break."""
    from hftpc_bench.spec.scenario import ScenarioIn, load_scenario, schema_check
    from hftpc_bench.spec.schema import check_run_name, check_ts

    if isinstance(sc, (str, os.PathLike)) and not isinstance(sc, bytes):
        if str(sc).strip() == "":
            raise InputError("the scenario name or path is empty", key=key)
        return load_scenario(sc)
    if not isinstance(sc, Scenario):
        raise InputError(f"{key} must be a Scenario (api.load), a shipped scenario's name or "
                         f"a YAML path (got {_shown(sc)})", key=key)
    for field in ("steps", "seed"):
        schema_check(ScenarioIn, field, whole_number(getattr(sc, field), f"{key}.{field}"),
                     f"{key}.{field}")
    try:
        check_ts(float(sc.Ts))
        check_run_name(str(sc.name))
    except (TypeError, ValueError) as exc:
        raise InputError(str(exc), key=f"{key}.Ts" if "Ts" in str(exc) else f"{key}.name") \
            from None
    if not math.isfinite(sc.Ts * sc.steps):
        raise InputError(f"steps x Ts = {sc.steps} x {sc.Ts:g} s is not a finite duration",
                         key=f"{key}.Ts")
    n = sc.model.n
    for field in ("x0", "x0_hat"):
        v = getattr(sc, field)
        if getattr(v, "shape", None) != (n,):
            raise InputError(f"{field} must have {n} entries (got shape "
                             f"{getattr(v, 'shape', type(v).__name__)})", key=f"{key}.{field}")
    return sc


def prepare_run(sc: Scenario, controllers: list[str] | None, steps: Any, seed: Any,
                max_wall_s: Any, *, keys: dict[str, str] | None = None
                ) -> tuple[Scenario, list[str]]:
    """The scenario with `steps`/`seed` applied and the controllers to run, every argument
    checked by the same limits as the file's keys, and the memory guard (loop/guards.py)
    applied: nothing has been written yet when this raises."""
    from hftpc_bench.controllers.registry import check_name
    from hftpc_bench.loop.guards import message, too_large
    from hftpc_bench.spec.scenario import ScenarioIn, schema_check

    k = {"steps": "--steps", "seed": "--seed", "max_wall": "--max-wall",
         "controllers": "--controller", **(keys or {})}
    names = list(controllers or sc.controllers)
    if seed is not None:
        seed = whole_number(seed, k["seed"])
        if not 0 <= seed < 2**63:
            raise InputError(f"{k['seed']} must be an integer >= 0; got {seed}", key=k["seed"])
    if max_wall_s is not None:
        if isinstance(max_wall_s, bool) or not isinstance(max_wall_s, numbers.Real) \
                or not max_wall_s > 0 or not math.isfinite(max_wall_s):
            raise InputError(f"{k['max_wall']} must be > 0 seconds; got {max_wall_s}",
                             key=k["max_wall"])
    if steps is not None:
        steps = whole_number(steps, k["steps"])
        if steps < 1:
            raise InputError(f"{k['steps']} must be >= 1; got {steps}", key=k["steps"])
    for i, name in enumerate(names):  # before anything is written: registered, or a label
        check_name(sc, name, key=f"{k['controllers']}[{i}]" if keys else k["controllers"])
    if len(set(names)) != len(names):
        twice = next(n for i, n in enumerate(names) if n in names[:i])
        raise InputError(f"controller '{twice}' is given twice", key=k["controllers"])
    if steps is not None:
        schema_check(ScenarioIn, "steps", steps, k["steps"])
        sc = replace(sc, steps=steps)
    if seed is not None:
        sc = replace(sc, seed=seed)
    big = too_large(sc, names, sc.steps)
    if big is not None:
        raise InputError(message(*big), file=sc.source_file, key=".".join(
            str(x) for x in big[0].key))
    return sc, names
