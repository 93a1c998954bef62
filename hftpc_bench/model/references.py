"""Reference signals of the tracked outputs, sampled for a whole run up front."""

from __future__ import annotations

import numpy as np

from hftpc_bench.model.records import ReferenceSpec, Switching
from hftpc_bench.model.switching import schedule_phase, schedule_phases


def reference_value(spec: ReferenceSpec, t: float, switching: Switching) -> float:
    if spec.kind == "constant":
        return spec.value
    if spec.kind == "step":
        return spec.value if t < spec.time else spec.final
    if spec.kind == "sine":
        return spec.offset + spec.amplitude * np.sin(2 * np.pi * spec.frequency * t)
    if spec.kind == "raised_cosine":
        return spec.offset + spec.amplitude * (1 - np.cos(2 * np.pi * spec.frequency * t))
    return spec.phase_values[schedule_phase(switching, t)]


def reference_table(refs: tuple[ReferenceSpec, ...], switching: Switching, Ts: float,
                    steps: int) -> np.ndarray:
    """(steps, n_tracked) array of r(k Ts); the closed-form kinds evaluated as arrays."""
    t = np.arange(steps) * Ts  # the same products k * Ts as a scalar loop
    out = np.zeros((steps, len(refs)))
    for i, spec in enumerate(refs):
        if spec.kind == "constant":
            out[:, i] = spec.value
        elif spec.kind == "step":
            out[:, i] = np.where(t < spec.time, spec.value, spec.final)
        elif spec.kind in ("sine", "raised_cosine"):
            out[:, i] = reference_value(spec, t, switching)  # numpy: elementwise in t
        else:  # per phase of the batch schedule
            out[:, i] = np.asarray(spec.phase_values, float)[schedule_phases(switching, t)]
    return out


#: reference kinds that are piecewise constant: their jumps are set-point steps
PIECEWISE_KINDS = frozenset({"constant", "step", "phases"})


def setpoint_steps(refs: tuple[ReferenceSpec, ...], switching: Switching, Ts: float,
                   steps: int) -> list[float]:
    """Instants k Ts (0 < k < steps) where a piecewise-constant reference of the
    specification takes a new value; a moving one (sine, raised cosine) has none, however
    far it moves in one sample."""
    pw = [i for i, spec in enumerate(refs) if spec.kind in PIECEWISE_KINDS]
    if not pw or steps < 2:
        return []
    table = reference_table(tuple(refs[i] for i in pw), switching, Ts, steps)
    jumps = np.flatnonzero(np.any(table[1:] != table[:-1], axis=1)) + 1
    return [float(k * Ts) for k in jumps]
