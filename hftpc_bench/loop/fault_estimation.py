"""One controller loop's estimation: its own estimator (estimation/registry.py, of its
`observer:` design), its fault detector and its mode selection on the estimates; and what
the controller is handed of them (its `fault_accommodation`).

Per step: the mode weights from the previous estimate, the estimator's step, the weights
again from the new estimate (the controller's model), the detector on the fault estimate
the design watches (actuator or sensor; none: no detection).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hftpc_bench.estimation.base import Estimate
from hftpc_bench.estimation.detector import FaultDetector
from hftpc_bench.estimation.registry import make_estimator
from hftpc_bench.model.records import Scenario
from hftpc_bench.model.switching import ModeSelector


@dataclass(frozen=True, slots=True)
class Estimated:
    """One step of a loop's estimation."""

    estimate: Estimate
    weights: np.ndarray  # the controller model's mode weights from x(k|k)
    detected: bool  # the detector's (latched) flag
    first_detection: bool  # the detector fired at this step


class FaultEstimation:
    """The estimator, detector and mode selector of controller `name`'s loop (built per
    loop, so nothing of one loop's estimation leaks into another's)."""

    def __init__(self, sc: Scenario, name: str) -> None:
        model = sc.model
        obs = sc.observer_of(name)  # this loop's own observer and detector, of its design
        self.estimator = make_estimator(model, obs, np.asarray(sc.x0_hat))
        self.selector = ModeSelector(model.switching, len(model.modes))
        self.watch_fa = obs.estimate == "actuator"
        self.detect = obs.estimate != "none"
        self.detector = FaultDetector(obs.detection_threshold, obs.detection_hold)
        # fault_accommodation "none": the estimator and detector run as designed (the rows
        # record them), the controller is handed f_hat = 0 and no detection
        self.blind = accommodation_of(sc, name) == "none"
        self.no_fa, self.no_fs = np.zeros(model.m), np.zeros(model.p)
        self.x_hat = np.array(sc.x0_hat, float)
        self.was_detected = False

    def step(self, t: float, k: int, y_meas: np.ndarray, u_prev: np.ndarray) -> Estimated:
        """The estimates at step k from the measurement and the input applied at k-1."""
        w_prior = self.selector.weights(t, self.x_hat, y_meas)
        est = self.estimator.step(y_meas, u_prev, k, w_prior)
        self.x_hat = est.x_hat
        w_ctrl = self.selector.weights(t, est.x_hat, y_meas)
        detected = (self.detector.step(est.fa_hat if self.watch_fa else est.fs_hat, k)
                    if self.detect else False)
        first = detected and not self.was_detected
        self.was_detected = self.was_detected or detected
        return Estimated(est, w_ctrl, detected, first)

    def handed(self, e: Estimated) -> tuple[np.ndarray, np.ndarray, bool]:
        """(fa_hat, fs_hat, fault_detected) as the controller is handed them."""
        if self.blind:
            return self.no_fa.copy(), self.no_fs.copy(), False
        return e.estimate.fa_hat, e.estimate.fs_hat, e.detected


class EstimateHistory:
    """x(k|k) of every step in one buffer, newest first, below d_max rows of x0_hat: rows
    j..j+d_max (j = steps-1-k) are [x(k), x(k-1), ..., x(k-d_max)]. The controller gets a
    fresh copy each step (a controller or a caller recording contexts may keep it)."""

    def __init__(self, steps: int, x0_hat: np.ndarray, d_max: int) -> None:
        self.steps, self.D = steps, d_max + 1
        self.hist = np.empty((steps + self.D, len(x0_hat)))
        self.hist[steps:] = x0_hat

    def push(self, k: int, x_hat: np.ndarray) -> np.ndarray:
        """Record x(k|k); returns [x(k), ..., x(k-d_max)] (a copy)."""
        j = self.steps - 1 - k
        self.hist[j] = x_hat
        return self.hist[j:j + self.D].copy()


def accommodation_of(sc: Scenario, name: str) -> str:
    """Controller `name`'s `fault_accommodation` ("estimate" for a controller the scenario
    has no settings of: an injected one)."""
    if name not in sc.controller_settings:
        return "estimate"
    return str(getattr(sc.settings_of(name), "fault_accommodation", "estimate"))
