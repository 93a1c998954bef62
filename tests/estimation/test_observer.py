"""The augmented-state fault observer estimates faults; the detector fires and latches."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.errors import DesignError
from hftpc_bench.estimation.observer import AugmentedFaultObserver, detectability_report
from hftpc_bench.model.records import ObserverSettings
from hftpc_bench.spec.scenario import load_scenario_text

DOC = """
name: bias
Ts: 0.1
steps: 100
model:
  modes:
    - A: [[0.9, 0.1], [0.0, 0.8]]
      B: [[0.0], [0.1]]
      C: [[1.0, 0.0], [0.0, 1.0]]
  weights: {Q0: 1.0, R0: 1.0}
observer: {design: DESIGN, estimate: actuator}
"""

STEPS_TO_1_PERCENT = 40  # the stated convergence: within 40 samples


@pytest.mark.parametrize("design", ["kalman", "poles", "lmi"])
def test_constant_actuator_bias_estimated_to_one_percent(design):
    sc = load_scenario_text(DOC.replace("DESIGN", design))
    md = sc.model.modes[0]
    obs = AugmentedFaultObserver(sc.model, sc.observer, np.zeros(2))
    x = np.array([0.5, -0.2])
    bias = 0.8
    u = np.zeros(1)
    est, x_k = None, x
    for k in range(STEPS_TO_1_PERCENT):
        x_k = x
        est = obs.step(md.C @ x, u, k, np.array([1.0]))
        u = np.array([0.3 * np.cos(0.2 * k)])
        x = md.A @ x + md.B @ (u + bias)
    assert est is not None
    assert abs(est.fa_hat[0] - bias) <= 0.01 * bias
    np.testing.assert_allclose(est.x_hat, x_k, atol=1e-3)


def test_additive_sensor_fault_estimated():
    doc = DOC.replace("DESIGN", "kalman").replace("estimate: actuator", "estimate: sensor")
    doc = doc.replace("C: [[1.0, 0.0], [0.0, 1.0]]", "C: [[1.0, 0.0]]")
    sc = load_scenario_text(doc)
    md = sc.model.modes[0]
    obs = AugmentedFaultObserver(sc.model, sc.observer, np.zeros(2))
    x = np.array([0.5, -0.2])
    for k in range(80):
        est = obs.step(md.C @ x + 0.3, np.zeros(1), k, np.array([1.0]))
        x = md.A @ x
    assert est.fs_hat[0] == pytest.approx(0.3, rel=0.01)


def test_undetectable_pair_is_reported_in_plain_words():
    doc = DOC.replace("DESIGN", "kalman").replace("C: [[1.0, 0.0], [0.0, 1.0]]", "C: [[1.0, 0.0]]")
    doc = doc.replace("B: [[0.0], [0.1]]", "B: [[0.0, 1.0], [0.1, 0.0]]").replace(
        "R0: 1.0", "R0: [[1.0, 0.0], [0.0, 1.0]]")
    sc = load_scenario_text(doc)
    problems = detectability_report(sc.model, "actuator")
    assert problems and "not detectable" in problems[0]
    with pytest.raises(DesignError, match="not detectable"):
        AugmentedFaultObserver(sc.model, ObserverSettings(estimate="actuator"), np.zeros(2))
