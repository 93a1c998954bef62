"""The measured-state estimator: x_hat = C^+ y of the current mode, no fault estimate."""

from __future__ import annotations

import numpy as np
import pytest

from hftpc_bench.errors import DesignError, ScenarioError
from hftpc_bench.estimation.measured import MeasuredState
from hftpc_bench.model.records import ObserverSettings
from hftpc_bench.spec.scenario import load_scenario_text

DOC = """
name: measured
Ts: 0.1
steps: 10
model:
  modes:
    - A: [[0.9, 0.1], [0.0, 0.8]]
      B: [[0.0], [0.1]]
      C: [[1.0, 0.0], [1.0, 1.0], [0.0, 2.0]]
  weights: {Q0: 1.0, R0: 1.0}
observer: {design: measured_state, estimate: none}
"""


def test_the_estimate_is_the_least_squares_state_of_y():
    sc = load_scenario_text(DOC)
    est = MeasuredState(sc.model, sc.observer, np.zeros(2))
    x = np.array([0.3, -0.4])
    y = sc.model.modes[0].C @ x + np.array([1e-3, -1e-3, 0.0])
    e = est.step(y, np.zeros(1), 0, np.array([1.0]))
    C = sc.model.modes[0].C
    np.testing.assert_allclose(e.x_hat, np.linalg.solve(C.T @ C, C.T @ y), atol=1e-12)
    assert not e.fa_hat.any() and not e.fs_hat.any() and e.residual == 0.0


def test_a_partial_measurement_or_a_fault_estimate_is_refused():
    sc = load_scenario_text(DOC)
    with pytest.raises(DesignError, match="estimates no faults"):
        MeasuredState(sc.model, ObserverSettings("measured_state", "actuator"), np.zeros(2))
    with pytest.raises(ScenarioError, match="C has rank 1 < 2") as info:
        load_scenario_text(DOC.replace("C: [[1.0, 0.0], [1.0, 1.0], [0.0, 2.0]]",
                                       "C: [[1.0, 0.0]]"), file="m.yaml")
    assert info.value.key == "model.modes[0].C"
