"""Reference signals of the tracked outputs, sampled for a whole run up front."""

from __future__ import annotations

import numpy as np

from .models import ReferenceSpec, Switching
from .switching import schedule_phase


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
    """(steps, n_tracked) array of r(k Ts)."""
    out = np.zeros((steps, len(refs)))
    for k in range(steps):
        t = k * Ts
        for i, spec in enumerate(refs):
            out[k, i] = reference_value(spec, t, switching)
    return out
