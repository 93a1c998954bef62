"""The observer's settings from the YAML: the scenario's `observer:` and a controller's own
`controllers.<name>.observer:` (the keys that differ from the scenario's), both checked
against the estimator registry (`design` names a registered estimator) and the model's
dimensions. Errors name file, key path and line."""

from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import ValidationError

from hftpc_bench.errors import DimensionError, ScenarioError
from hftpc_bench.estimation.registry import entries as estimation_entries
from hftpc_bench.estimation.registry import unknown_message
from hftpc_bench.model.records import ControllerModel, ObserverSettings
from hftpc_bench.spec.schema import MAX_ENTRY, ObserverIn
from hftpc_bench.spec.yaml_source import SourceDoc


def observer_settings(doc: SourceDoc, ob: ObserverIn, model: ControllerModel,
                      path: tuple = ("observer",)) -> ObserverSettings:
    """`ob` checked against the model: a registered design (estimation/registry.py), the
    measurement_cov entries, then the design's own checks (poles, measured_state, ...)."""
    designs = estimation_entries()
    if ob.design not in designs:
        raise doc.error(unknown_message(ob.design), path + ("design",))
    entry = designs[ob.design]
    p = model.p
    mcov = ob.measurement_cov
    if isinstance(mcov, list) and len(mcov) != p:
        raise doc.error(f"observer.measurement_cov has {len(mcov)} entries; the model has {p} "
                        "outputs (or give one number for all)", path + ("measurement_cov",),
                        DimensionError)
    if np.any(np.asarray(mcov, float) <= 0):
        raise doc.error("observer.measurement_cov must be > 0 (a variance per output)",
                        path + ("measurement_cov",))
    if np.any(np.asarray(mcov, float) > MAX_ENTRY):
        raise doc.error(f"observer.measurement_cov beyond {MAX_ENTRY:g} overflows the observer "
                        "design (rescale the units)", path + ("measurement_cov",))
    mcov = tuple(float(v) for v in mcov) if isinstance(mcov, list) else float(mcov)
    settings = ObserverSettings(ob.design, ob.estimate, tuple(float(v) for v in ob.poles),
                                ob.process_cov_state, ob.process_cov_fault, mcov,
                                ob.decay_rate, ob.detection_threshold, ob.detection_hold)
    for problem in entry.check(settings, model):  # the design's own checks (its file's)
        raise doc.error(problem.message, problem.key if problem.from_top else path + problem.key,
                        DimensionError if problem.dimension else ScenarioError)
    return settings


def controller_observers(doc: SourceDoc, ob: ObserverIn, model: ControllerModel,
                         settings: dict[str, Any], section_keys: dict[str, str]
                         ) -> dict[str, ObserverSettings]:
    """{name: its own ObserverSettings} of the controllers whose Settings have `observer:`
    (the scenario's observer with those keys changed); `section_keys`: name -> the key of
    its section in the file (for the error's path)."""
    out = {}
    for name, st in settings.items():
        own = getattr(st, "observer", None)
        if not own:
            continue
        path = ("controllers", section_keys.get(name, name), "observer")
        try:
            merged = ObserverIn.model_validate({**ob.model_dump(), **own})
        except ValidationError as exc:
            err = exc.errors()[0]
            loc = tuple(err["loc"])
            msg = str(err["msg"]).removeprefix("Value error, ")
            if err["type"] == "extra_forbidden":
                msg = (f"unknown observer key '{loc[-1]}'; a controller's observer takes the "
                       f"keys of observer: ({', '.join(ObserverIn.model_fields)})")
            raise doc.error(msg, path + loc) from None
        out[name] = observer_settings(doc, merged, model, path)
    return out
