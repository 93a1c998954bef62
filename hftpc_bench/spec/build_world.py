"""The simulated world and the controllers' settings from the YAML: plant, delays, faults,
references, the controller names and solver names. Errors name file, key path and line."""

from __future__ import annotations

from typing import Any

import numpy as np

from hftpc_bench.errors import DimensionError, InputError
from hftpc_bench.model.records import (
    ControllerModel,
    DelayBounds,
    DelaySequence,
    FaultEvent,
    Mode,
    ParameterDraw,
    PlantSpec,
    PolytopeDraw,
    ReferenceSpec,
    frozen_array,
)
from hftpc_bench.spec.build_model import build_modes, finite_matrix
from hftpc_bench.spec.schema import MAX_ENTRY, DelayIn, PlantIn, ScenarioIn
from hftpc_bench.spec.yaml_source import SourceDoc


def plant_of(doc, sc: ScenarioIn, model: ControllerModel) -> PlantSpec:
    from hftpc_bench.world.plants.registry import entries, named_plant_parameters

    pl = sc.plant
    base = ("plant",)
    n, m = model.n, model.m
    kinds = entries()
    if pl.kind not in kinds:
        raise doc.error(f"unknown plant kind '{pl.kind}'; known: {', '.join(kinds)}",
                        base + ("kind",))
    if kinds[pl.kind].takes_modes:
        if pl.parameters:
            raise doc.error("'parameters' is for named plants; a linear plant takes 'modes' and "
                            "'parameter'", base + ("parameters",))
        if pl.modes is not None:
            modes = build_modes(doc, pl.modes, base + ("modes",), sc.model.time, sc.Ts)
            if len(modes) != len(model.modes):
                raise doc.error(f"the plant has {len(modes)} modes but the model has "
                                f"{len(model.modes)}", base + ("modes",), DimensionError)
            if (modes[0].n, modes[0].m, modes[0].p) != (n, m, model.p):
                raise doc.error("plant dimensions differ from the model's", base + ("modes",),
                                DimensionError)
        else:
            modes = model.modes
        param = None
        if pl.parameter is not None:
            pp = pl.parameter
            pb = base + ("parameter",)
            if pp.range is not None and len(pp.range) != 2:
                raise doc.error("range must be [low, high]", pb + ("range",))
            lo, hi = (float(pp.value), float(pp.value)) if pp.range is None else map(float,
                                                                                   pp.range)
            if lo > hi:
                raise doc.error("range with low > high", pb + ("range",))
            if pp.draw == "per_step" and pp.range is None:
                raise doc.error("a per_step parameter needs a range", pb + ("range",))
            Ac = (np.zeros((n, n)) if pp.A_coeff is None
                  else finite_matrix(doc, pp.A_coeff, pb + ("A_coeff",), (n, n), "A_coeff"))
            Bc = (np.zeros((n, m)) if pp.B_coeff is None
                  else finite_matrix(doc, pp.B_coeff, pb + ("B_coeff",), (n, m), "B_coeff"))
            if sc.model.time == "continuous":
                raise doc.error("parameter draws are defined on discrete models only", pb)
            param = ParameterDraw(pp.name, pp.draw, float(pp.value), lo, hi, frozen_array(Ac),
                                  frozen_array(Bc))
        unc = uncertainty_of(doc, pl, model, modes, param)
        return PlantSpec(pl.kind, modes, param, {}, (), pl.x_max, unc)

    if pl.uncertainty is not None:
        raise doc.error("'uncertainty' (the plant drawn over the polytope) is for linear plants",
                        base + ("uncertainty",))
    try:
        params = named_plant_parameters(pl.kind, dict(pl.parameters), n, m)
    except InputError as exc:
        raise doc.error(exc.detail, base + ("parameters",)) from None
    return PlantSpec(pl.kind, (), None, params, tuple(md.Ad for md in model.modes), pl.x_max)


UNCERTAINTY_KEYS = {"fixed": {"weights"}, "random": {"concentration"},
                     "switching": {"dwell", "order"}, "adversarial": set()}


def uncertainty_of(doc, pl: PlantIn, model: ControllerModel, modes: tuple[Mode, ...],
                 param: ParameterDraw | None) -> PolytopeDraw | None:
    """plant.uncertainty checked against the vertices it draws over; plant.modes[].vertices
    are refused unless it uses them (they would be silently ignored otherwise)."""
    base = ("plant", "uncertainty")
    own = [i for i, md in enumerate(pl.modes or []) if md.vertices]
    u = pl.uncertainty
    if u is None:
        if own:
            raise doc.error("plant vertices are used only by 'plant.uncertainty' (the true plant "
                            "drawn over them); add it or remove the vertices",
                            ("plant", "modes", own[0], "vertices"))
        return None
    if param is not None:
        raise doc.error("give either 'parameter' (A + p A_coeff) or 'uncertainty' (the "
                        "polytope), not both", base)
    for key in ("weights", "concentration", "dwell", "order"):
        if getattr(u, key) is not None and key not in UNCERTAINTY_KEYS[u.kind]:
            raise doc.error(f"'{key}' is not used by uncertainty kind '{u.kind}' (it takes "
                            f"{', '.join(sorted(UNCERTAINTY_KEYS[u.kind])) or 'no options'})",
                            base + (key,))
    source = u.source or ("plant" if own else "model")
    if source == "plant":
        if pl.modes is None or len(own) != len(pl.modes):
            raise doc.error("source 'plant' needs 'vertices' in every plant mode", base
                            + ("source",) if u.source else base)
        verts = tuple(md.vertices for md in modes)
    else:
        if own:
            raise doc.error("source 'model' draws over the model's vertices; the plant's own "
                            "vertices would be ignored", ("plant", "modes", own[0], "vertices"))
        verts = tuple(md.vertices for md in model.modes)
    counts = {len(v) for v in verts}
    if len(counts) != 1:
        raise doc.error(f"every mode needs the same number of vertices to draw one weight "
                        f"vector (found {sorted(counts)})", base)
    L = counts.pop()
    weights: tuple[float, ...] = ()
    if u.kind == "fixed":
        if u.weights is None or len(u.weights) != L:
            raise doc.error(f"kind 'fixed' needs 'weights' with one entry per vertex ({L})",
                            base + ("weights",))
        w = np.array(u.weights, float)
        if np.any(w < 0) or abs(w.sum() - 1.0) > 1e-9:
            raise doc.error("weights must be >= 0 and sum to one (a convex combination)",
                            base + ("weights",))
        weights = tuple(float(v) for v in w)
    return PolytopeDraw(u.kind, source, weights,
                        1.0 if u.concentration is None else float(u.concentration),
                        1 if u.dwell is None else int(u.dwell),
                        u.order or "random", verts)


def delay_of(doc, d: DelayIn, bounds: DelayBounds) -> DelaySequence:
    base = ("delay",)
    if d.kind == "constant":
        values = [d.value]
        seq = DelaySequence("constant", d.value)
    elif d.kind == "periodic":
        if not d.sequence:
            raise doc.error("a periodic delay needs a non-empty 'sequence'", base + ("sequence",))
        if min(d.sequence) < 0:
            raise doc.error("delays must be >= 0", base + ("sequence",))
        values = d.sequence
        seq = DelaySequence("periodic", 0, tuple(d.sequence))
    else:
        if d.range is None or len(d.range) != 2:
            raise doc.error("a random delay needs 'range: [low, high]'", base + ("range",))
        lo, hi = d.range
        if lo > hi or lo < 0:
            raise doc.error(f"delay range [{lo}, {hi}] must have 0 <= low <= high",
                            base + ("range",))
        values = [lo, hi]
        seq = DelaySequence("random", 0, (), lo, hi)
    if bounds.d_max == 0 and max(values) > 0:
        raise doc.error("the plant is delayed but the model's delay bounds are [0, 0]; set "
                        "model.delay.max", base)
    if min(values) < bounds.d_min or max(values) > bounds.d_max:
        raise doc.error(f"applied delays {min(values)}..{max(values)} lie outside the model's "
                        f"bounds [{bounds.d_min}, {bounds.d_max}]", base)
    return seq


def faults_of(doc, sc: ScenarioIn, m: int, p: int) -> tuple[FaultEvent, ...]:
    out = []
    t_end = sc.steps * sc.Ts
    for i, f in enumerate(sc.faults):
        fp = ("faults", i)
        size = m if f.target == "actuator" else p
        if f.index >= size:
            what = "actuators" if f.target == "actuator" else "sensors"
            raise doc.error(f"{f.target} {f.index} does not exist: the system has {size} "
                            f"{what} (numbered from 0)", fp + ("index",))
        if f.target == "actuator" and f.kind in ("loss_of_accuracy", "freeze"):
            raise doc.error(f"fault kind '{f.kind}' applies to sensors", fp + ("kind",))
        if f.target == "sensor" and f.kind == "stuck":
            raise doc.error("fault kind 'stuck' applies to actuators; a sensor that holds its "
                            "value is 'freeze'", fp + ("kind",))
        if f.target == "sensor" and f.kind == "loe":
            raise doc.error("a sensor's loss is 'loss_of_accuracy'; 'loe' is for actuators",
                            fp + ("kind",))
        if f.onset >= t_end:
            raise doc.error(f"onset {f.onset} s is past the end of the run ({t_end:g} s)",
                            fp + ("onset",))
        if f.end is not None and f.end <= f.onset:
            raise doc.error("fault end must be after its onset", fp + ("end",))
        if f.kind in ("loe", "loss_of_accuracy") and not 0 <= f.magnitude <= 1:
            raise doc.error(f"a loss of effectiveness/accuracy is a fraction in [0, 1]; got "
                            f"{f.magnitude}", fp + ("magnitude",))
        out.append(FaultEvent(f.target, f.index, f.kind, float(f.onset), float(f.magnitude),
                              float("inf") if f.end is None else float(f.end), float(f.period),
                              float(f.duty), float(f.overshoot)))
    return tuple(out)


def references_of(doc, sc: ScenarioIn, tracked: tuple[int, ...], n_phases: int):
    refs = sc.reference if isinstance(sc.reference, list) else [sc.reference]
    if len(refs) != len(tracked):
        raise doc.error(f"{len(tracked)} tracked output(s) need {len(tracked)} reference(s), found "
                        f"{len(refs)}", ("reference",), DimensionError)
    out = []
    for i, r in enumerate(refs):
        if r.kind == "phases" and len(r.phase_values) != n_phases:
            path = ("reference", i, "phase_values") if isinstance(sc.reference, list) else (
                "reference", "phase_values")
            raise doc.error(f"phase_values needs one value per schedule phase ({n_phases})", path)
        rp = ("reference", i) if isinstance(sc.reference, list) else ("reference",)
        for key in ("value", "final", "amplitude", "offset"):
            if abs(getattr(r, key)) > MAX_ENTRY:
                raise doc.error(f"a reference {key} of magnitude {abs(getattr(r, key)):.3g} is "
                                f"beyond {MAX_ENTRY:g} (the tracking errors and metrics "
                                "overflow; rescale the units)", rp + (key,))
        if any(abs(v) > MAX_ENTRY for v in r.phase_values):
            raise doc.error(f"a phase value beyond {MAX_ENTRY:g} (rescale the units)",
                            rp + ("phase_values",))
        if r.time < 0:
            raise doc.error(f"a reference time of {r.time:g} s is before the run starts "
                            "(t = 0); use time: 0 for a value from the start", rp + ("time",))
        if r.kind == "sine" and r.frequency == 0.5 / sc.Ts:  # sin(pi k) = 0 at every sample
            raise doc.error(f"frequency {r.frequency:g} Hz is the Nyquist frequency 1/(2 Ts) of "
                            "the sampled reference: every sample of the sine is 0",
                            rp + ("frequency",))
        if r.kind in ("sine", "raised_cosine") and r.frequency > 0.5 / sc.Ts:
            raise doc.error(f"frequency {r.frequency:g} Hz is above the Nyquist frequency "
                            f"1/(2 Ts) = {0.5 / sc.Ts:g} Hz of the sampled reference",
                            rp + ("frequency",))
        out.append(ReferenceSpec(r.kind, float(r.value), float(r.final), float(r.time),
                                 float(r.amplitude), float(r.frequency), float(r.offset),
                                 tuple(float(v) for v in r.phase_values)))
    return tuple(out)


SOLVER_FIELDS = ("qp_solver", "sdp_solver", "fallback_solver")  # checked where a Settings has one


def check_controller_names(doc: SourceDoc, sc: ScenarioIn, settings: dict[str, Any],
                           labels: tuple[str, ...] = ()) -> None:
    """`controllers.run` names registered controllers or variant `labels`, once each; every
    solver named in a controller's settings (`qp_solver`, `sdp_solver`, `fallback_solver`)
    is installed."""
    from hftpc_bench.backends.qp import check_qp_solver
    from hftpc_bench.backends.sdp import check_sdp_solver
    from hftpc_bench.controllers.registry import controller_names, unknown_message
    from hftpc_bench.spec.messages import section_key

    known = controller_names() + list(labels)
    for i, name in enumerate(sc.controllers.run):
        if name not in known:
            raise doc.error(unknown_message(name, labels), ("controllers", "run", i))
        if name in sc.controllers.run[:i]:
            raise doc.error(f"controller '{name}' is listed twice", ("controllers", "run", i))
    check_compare(doc, sc, known, labels)
    section = doc.data.get("controllers") if isinstance(doc.data, dict) else None
    section = section if isinstance(section, dict) else {}
    checks = {"qp_solver": check_qp_solver, "sdp_solver": check_sdp_solver,
              "fallback_solver": check_sdp_solver}
    for name, st in settings.items():
        for key in SOLVER_FIELDS:
            value = getattr(st, key, None)
            if value is None:
                continue
            try:
                checks[key](value)
            except InputError as exc:
                path = ("controllers", name if name in labels else section_key(section, name),
                        key)
                raise doc.error(exc.detail, path) from None


def check_compare(doc: SourceDoc, sc: ScenarioIn, known: list[str],
                  labels: tuple[str, ...]) -> None:
    """`controllers.compare` names two different controllers of `controllers.run`."""
    from hftpc_bench.controllers.registry import unknown_message

    pair = sc.controllers.compare
    if pair is None:
        return
    run = sc.controllers.run
    for side in ("subject", "reference"):
        name = getattr(pair, side)
        if name not in known:
            raise doc.error(unknown_message(name, labels), ("controllers", "compare", side))
        if name not in run:
            raise doc.error(f"the {side} '{name}' of the comparison is not run (controllers."
                            f"run: {', '.join(run)}); compare two controllers the scenario "
                            "runs", ("controllers", "compare", side))
    if pair.subject == pair.reference:
        raise doc.error(f"the subject and the reference are both '{pair.subject}'; a "
                        "comparison needs two controllers", ("controllers", "compare"))
