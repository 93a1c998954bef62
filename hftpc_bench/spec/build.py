"""YAML scenario -> validated, frozen `Scenario` (schema.py validates, build_model.py and
build_world.py build the records).

Every error names the file, the key path and the YAML line, and is an `InputError` (exit 2).
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
from pydantic import ValidationError

from hftpc_bench.errors import InputError, ScenarioError
from hftpc_bench.model.records import (
    ControllerModel,
    DelayBounds,
    MetricSettings,
    NoiseSpec,
    Scenario,
    SettingsMap,
    frozen_array,
)
from hftpc_bench.spec.build_model import (
    bounds_of,
    build_modes,
    build_switching,
    labels_of,
    norm,
    square_weight,
    vector,
    without_labels,
)
from hftpc_bench.spec.build_observer import controller_observers, observer_settings
from hftpc_bench.spec.build_world import (
    check_controller_names,
    delay_of,
    faults_of,
    plant_of,
    references_of,
)
from hftpc_bench.spec.messages import pydantic_error, section_key
from hftpc_bench.spec.schema import MAX_ENTRY, controller_sections, scenario_schema
from hftpc_bench.spec.shipped import resolve_shipped
from hftpc_bench.spec.variants import build_variants, split_variants
from hftpc_bench.spec.yaml_source import SourceDoc


def scenario_from_doc(doc: SourceDoc) -> Scenario:
    """Validate a parsed document and build the frozen `Scenario`."""
    if not isinstance(doc.data, dict):
        raise ScenarioError("a scenario must be a mapping of keys (name, Ts, model, ...)",
                            file=doc.file, line=1)
    data, raw_variants = split_variants(doc)
    try:
        sc = scenario_schema().model_validate(data)
    except ValidationError as exc:
        raise pydantic_error(doc, exc) from None
    mi = sc.model
    if not np.isfinite(sc.steps * sc.Ts):
        raise doc.error(f"steps x Ts = {sc.steps} x {sc.Ts:g} s is not a finite duration",
                        ("Ts",))
    modes = build_modes(doc, mi.modes, ("model", "modes"), mi.time, sc.Ts)
    n, m, p = modes[0].n, modes[0].m, modes[0].p
    if mi.delay.min > mi.delay.max:
        raise doc.error(f"delay bounds with min {mi.delay.min} > max {mi.delay.max}",
                        ("model", "delay", "min"))
    delay_bounds = DelayBounds(mi.delay.min, mi.delay.max)
    loe = vector(doc, mi.faults.loe_max, ("model", "faults", "loe_max"), m, "loe_max")
    if np.any(loe < 0) or np.any(loe >= 1):
        raise doc.error("loe_max entries must lie in [0, 1)", ("model", "faults", "loe_max"))
    Q0 = square_weight(doc, mi.weights.Q0, ("model", "weights", "Q0"), n, "Q0", definite=False)
    R0 = square_weight(doc, mi.weights.R0, ("model", "weights", "R0"), m, "R0", definite=True)
    bounds = bounds_of(doc, mi.bounds, m, p)
    for i, idx in enumerate(mi.tracked):
        if not 0 <= idx < p:
            raise doc.error(f"tracked output {idx} does not exist (the system has {p} outputs)",
                            ("model", "tracked", i))
    if len(set(mi.tracked)) != len(mi.tracked):
        raise doc.error("tracked outputs repeat", ("model", "tracked"))
    if len(mi.tracked) > m:
        raise doc.error(f"{len(mi.tracked)} tracked outputs but only {m} inputs",
                        ("model", "tracked"))
    switching = build_switching(doc, mi.switching, len(modes), n, p)
    model = ControllerModel(sc.Ts, modes, delay_bounds, frozen_array(loe), frozen_array(Q0),
                            frozen_array(R0), bounds, tuple(mi.tracked), switching)
    plant = plant_of(doc, sc, model)
    delay = delay_of(doc, sc.delay, delay_bounds)
    faults = faults_of(doc, sc, m, p)
    n_phases = len(switching.schedule)
    references = references_of(doc, sc, model.tracked, n_phases)
    x0 = np.zeros(n) if sc.initial.x0 is None else vector(doc, sc.initial.x0,
                                                           ("initial", "x0"), n, "x0")
    if plant.modes and len(x0) != plant.modes[0].n:
        raise doc.error("x0 dimension differs from the plant's", ("initial", "x0"))
    if norm(x0) > plant.x_max:
        raise doc.error(f"the initial state has norm {norm(x0):.3g}, beyond the "
                        f"divergence bound plant.x_max = {plant.x_max:g}", ("initial", "x0"))
    x0_hat = np.zeros(n) if sc.initial.x0_hat is None else vector(
        doc, sc.initial.x0_hat, ("initial", "x0_hat"), n, "x0_hat")
    if norm(x0_hat) > plant.x_max:
        raise doc.error(f"the initial estimate has norm {norm(x0_hat):.3g}, "
                        f"beyond the divergence bound plant.x_max = {plant.x_max:g}",
                        ("initial", "x0_hat"))
    noise = NoiseSpec(
        frozen_array(vector(doc, sc.noise.measurement_std, ("noise", "measurement_std"), p,
                             "measurement_std")),
        frozen_array(vector(doc, sc.noise.process_std, ("noise", "process_std"), n,
                             "process_std")))
    for key in ("measurement_std", "process_std"):
        if np.any(getattr(noise, key) < 0):
            raise doc.error(f"noise standard deviations must be >= 0 (got "
                            f"{getattr(noise, key).tolist()})"[:200], ("noise", key))
    for key in ("measurement_std", "process_std"):
        if np.any(getattr(noise, key) > MAX_ENTRY):
            raise doc.error(f"a noise standard deviation beyond {MAX_ENTRY:g} (rescale the "
                            "units)", ("noise", key))
    observer = observer_settings(doc, sc.observer, model)
    if not 0 <= sc.metrics.tracked_output < len(model.tracked):
        raise doc.error(f"metrics.tracked_output indexes the tracked outputs (0..."
                        f"{len(model.tracked) - 1})", ("metrics", "tracked_output"))
    settings = controller_sections(sc.controllers)
    variants = build_variants(doc, raw_variants, settings)
    settings.update({label: st for label, (_, st) in variants.items()})
    check_controller_names(doc, sc, settings, tuple(variants))
    section = doc.data["controllers"] if isinstance(doc.data.get("controllers"), dict) else {}
    observers = controller_observers(doc, sc.observer, model, settings, {
        name: name if name in variants else section_key(section, name) for name in settings})
    labels = labels_of(doc, sc.model, model)
    canonical = json.dumps(without_labels(doc.data), sort_keys=True, default=str).encode()
    h = hashlib.sha256(canonical).hexdigest()[:16]
    scenario = Scenario(
        name=sc.name,
        description=sc.description,
        source_file=doc.file,
        content_hash=h,
        Ts=float(sc.Ts),
        steps=int(sc.steps),
        seed=int(sc.seed),
        model=model,
        plant=plant,
        delay=delay,
        faults=faults,
        references=references,
        x0=frozen_array(x0),
        x0_hat=frozen_array(x0_hat),
        noise=noise,
        observer=observer,
        metrics=MetricSettings(**sc.metrics.model_dump()),
        controllers=tuple(sc.controllers.run),
        annotations={"sources": dict(sc.sources),
                     "dissertation_table": sc.dissertation_table},
        labels=labels,
        controller_settings=SettingsMap(settings),
        variants=tuple((label, base) for label, (base, _) in variants.items()),
        compare=(None if sc.controllers.compare is None else
                 (sc.controllers.compare.subject, sc.controllers.compare.reference)),
        controller_observers=SettingsMap(observers),
    )
    from hftpc_bench.loop.guards import message, too_large

    try:
        big = too_large(scenario, scenario.controllers, scenario.steps)
    except InputError as exc:
        raise InputError(exc.detail, file=doc.file, key=exc.key) from None
    if big is not None:
        raise doc.error(message(*big), big[0].key)
    return scenario




def load_scenario(path: str | Path) -> Scenario:
    """Read, validate and build a scenario file (raises `InputError` with file/key/line).

    `path` is a file, or the name of a shipped scenario (``hybrid_arm``,
    ``validation/kothare1996_angular``) when no such file exists."""
    return scenario_from_doc(SourceDoc.from_path(resolve_shipped(path, "scenarios")))


def load_scenario_text(text: str, file: str = "<string>") -> Scenario:
    return scenario_from_doc(SourceDoc(text, file))

