"""Mode rules: state/output regions, time schedules (batch phases), T-S memberships.

The same rule is evaluated on the plant's true signals (to switch the plant) and on the
controller's estimates (to pick the controller's model); see `ModeSelector`.
"""

from __future__ import annotations

import numpy as np

from hftpc_bench.model.records import Membership, Switching


def _sigmoid(z: float) -> float:
    # numerically safe logistic
    if z >= 0:
        return 1.0 / (1.0 + np.exp(-z))
    ez = np.exp(z)
    return ez / (1.0 + ez)


def membership_value(mb: Membership, z: float) -> float:
    if mb.shape == "sigmoid_band":
        return (1.0 - _sigmoid(mb.slope * (z - mb.center))) * _sigmoid(mb.slope * (z + mb.center))
    if mb.shape == "sigmoid":
        return _sigmoid(mb.slope * (z - mb.center))
    if mb.shape == "gaussian":
        return float(np.exp(-0.5 * ((z - mb.center) / mb.width) ** 2))
    if mb.shape == "triangle":
        if z <= mb.left or z >= mb.right:
            return 0.0
        if z <= mb.center:
            return (z - mb.left) / (mb.center - mb.left) if mb.center > mb.left else 1.0
        return (mb.right - z) / (mb.right - mb.center) if mb.right > mb.center else 1.0
    raise ValueError(f"membership shape {mb.shape} has no value of its own")


def membership_values(memberships: tuple[Membership, ...], z: float) -> np.ndarray:
    """Weights h_i(z); a `complement` rule takes 1 - (sum of the others)."""
    vals = np.zeros(len(memberships))
    comp = [i for i, mb in enumerate(memberships) if mb.shape == "complement"]
    for i, mb in enumerate(memberships):
        if mb.shape != "complement":
            vals[i] = membership_value(mb, float(z))
    if comp:
        rest = max(0.0, 1.0 - vals.sum())
        vals[comp] = rest / len(comp)
    return vals


def schedule_phase(sw: Switching, t: float) -> int:
    """Index of the schedule phase active at time t (cycling if `repeat`)."""
    total = sum(ph.duration for ph in sw.schedule)
    if sw.repeat:
        t = t % total
    acc = 0.0
    for i, ph in enumerate(sw.schedule):
        acc += ph.duration
        if t < acc - 1e-12:
            return i
    return len(sw.schedule) - 1


def schedule_phases(sw: Switching, t: np.ndarray) -> np.ndarray:
    """`schedule_phase` at every time of the array t (same arithmetic, one searchsorted)."""
    durations = [ph.duration for ph in sw.schedule]
    t = np.asarray(t, float)
    if sw.repeat:
        t = t % sum(durations)
    ends = np.cumsum(durations) - 1e-12  # the loop's running sums, each less 1e-12
    return np.minimum(np.searchsorted(ends, t, side="right"), len(durations) - 1)


class ModeSelector:
    """Weights over the modes at time t for a state x and output y (one-hot unless fuzzy)."""

    def __init__(self, sw: Switching, n_modes: int) -> None:
        self.sw = sw
        self.n_modes = n_modes
        self._eye = np.eye(n_modes)

    def weights(self, t: float, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        sw = self.sw
        if sw.kind == "single":
            return self._eye[0]
        if sw.kind == "schedule":
            return self._eye[sw.schedule[schedule_phase(sw, t)].mode]
        if sw.kind == "fuzzy":
            return membership_values(sw.memberships, float(x[sw.premise_index]))
        s = x if sw.signal == "x" else y
        for rule in sw.regions:
            if float(rule.a @ s) <= rule.b:
                return self._eye[rule.mode]
        return self._eye[sw.default_mode]
