"""Faults actually injected into the plant's actuators and sensors (unknown to controllers)."""

from __future__ import annotations

import numpy as np

from hftpc_bench.model.records import FaultEvent


def _active(ev: FaultEvent, t: float) -> bool:
    return ev.onset <= t + 1e-12 and t < ev.end - 1e-12


def _pulse_on(ev: FaultEvent, t: float) -> bool:
    phase = ((t - ev.onset) % ev.period) / ev.period
    return phase < ev.duty


class FaultInjector:
    """Applies the fault schedule: `actuate(u, t)` and `sense(y, t)`.

    Several events on one channel compose in order of onset (two LOEs multiply their
    effectiveness). A frozen sensor holds the measured value at its onset instant; a stuck
    actuator holds the value it delivered at the first step of its fault (the other events
    on that channel applied before it), whatever is commanded afterwards.
    """

    def __init__(self, faults: tuple[FaultEvent, ...], m: int, p: int) -> None:
        self.actuator_events = sorted((f for f in faults if f.target == "actuator"),
                                      key=lambda f: f.onset)
        self.sensor_events = sorted((f for f in faults if f.target == "sensor"),
                                    key=lambda f: f.onset)
        self.m, self.p = m, p
        self._frozen: dict[int, float] = {}
        self._stuck: dict[int, float] = {}

    def reset(self) -> None:
        self._frozen.clear()
        self._stuck.clear()

    @property
    def onsets(self) -> list[float]:
        return sorted({f.onset for f in self.actuator_events + self.sensor_events})

    @property
    def windows(self) -> list[list[float | None]]:
        """[onset, end] of every fault event (end None: permanent), by onset."""
        evs = sorted(self.actuator_events + self.sensor_events, key=lambda f: f.onset)
        return [[float(f.onset), None if f.end == float("inf") else float(f.end)] for f in evs]

    def effectiveness(self, t: float) -> np.ndarray:
        """diag(Lambda(t)): the multiplicative effectiveness of each actuator."""
        lam = np.ones(self.m)
        for ev in self.actuator_events:
            if not _active(ev, t):
                continue
            if ev.kind == "loe":
                lam[ev.index] *= 1.0 - ev.magnitude
            elif ev.kind == "intermittent" and _pulse_on(ev, t):
                lam[ev.index] *= 1.0 - ev.magnitude + ev.overshoot
        return lam

    def actuate(self, u: np.ndarray, t: float) -> np.ndarray:
        u_eff = np.asarray(u, float) * self.effectiveness(t)
        for ev in self.actuator_events:
            if not _active(ev, t):
                continue
            if ev.kind == "bias":
                u_eff[ev.index] += ev.magnitude
            elif ev.kind == "drift":
                u_eff[ev.index] += ev.magnitude * (t - ev.onset)
        for ev in self.actuator_events:
            if ev.kind != "stuck":
                continue
            j = ev.index
            if not _active(ev, t):
                if t >= ev.end - 1e-12:
                    self._stuck.pop(j, None)
                continue
            if j not in self._stuck:
                self._stuck[j] = float(u_eff[j])
            u_eff[j] = self._stuck[j]
        return u_eff

    def sense(self, y: np.ndarray, t: float) -> np.ndarray:
        y_meas = np.array(y, float)
        for ev in self.sensor_events:
            j = ev.index
            if not _active(ev, t):
                if ev.kind == "freeze":
                    self._frozen.pop(j, None)
                continue
            if ev.kind == "loss_of_accuracy":
                y_meas[j] *= 1.0 - ev.magnitude
            elif ev.kind == "bias":
                y_meas[j] += ev.magnitude
            elif ev.kind == "drift":
                y_meas[j] += ev.magnitude * (t - ev.onset)
            elif ev.kind == "intermittent" and _pulse_on(ev, t):
                y_meas[j] *= 1.0 - ev.magnitude + ev.overshoot
            elif ev.kind == "freeze":
                if j not in self._frozen:
                    self._frozen[j] = float(y_meas[j])
                y_meas[j] = self._frozen[j]
        return y_meas
