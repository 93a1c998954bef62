"""One loop's estimation: the estimator of its design, the detector's first firing, and
what a controller without fault accommodation is handed."""

from __future__ import annotations

import numpy as np

from hftpc_bench.estimation.observer import AugmentedFaultObserver
from hftpc_bench.loop.fault_estimation import EstimateHistory, FaultEstimation, accommodation_of
from hftpc_bench.spec.scenario import load_scenario_text

DOC = """
name: est
Ts: 0.1
steps: 30
model:
  modes:
    - A: [[0.9, 0.1], [0.0, 0.8]]
      B: [[0.0], [0.1]]
      C: [[1.0, 0.0], [0.0, 1.0]]
  weights: {Q0: 1.0, R0: 1.0}
observer: {estimate: actuator, detection_threshold: 0.3, detection_hold: 2}
controllers:
  run: [qp-mpc, plain]
  plain: {base: qp-mpc, fault_accommodation: none}
"""


def _run(est: FaultEstimation, sc, steps: int = 30):
    """A bias of 1.0 on the input from step 0, u = 0: the estimator sees B (0 + 1)."""
    md = sc.model.modes[0]
    x, out = np.zeros(2), []
    for k in range(steps):
        out.append(est.step(k * sc.Ts, k, md.C @ x, np.zeros(1)))
        x = md.A @ x + md.B @ np.array([1.0])
    return out


def test_the_detector_fires_once_and_the_blind_loop_is_handed_nothing():
    sc = load_scenario_text(DOC)
    seen, blind = FaultEstimation(sc, "qp-mpc"), FaultEstimation(sc, "plain")
    assert isinstance(seen.estimator, AugmentedFaultObserver)
    assert accommodation_of(sc, "plain") == "none" and accommodation_of(sc, "other") == "estimate"
    a, b = _run(seen, sc), _run(blind, sc)
    assert [e.first_detection for e in a].count(True) == 1
    first = next(k for k, e in enumerate(a) if e.detected)
    assert a[first].first_detection and all(e.detected for e in a[first:])
    assert abs(a[-1].estimate.fa_hat[0] - 1.0) < 0.05  # the bias is estimated
    for ea, eb in zip(a, b, strict=True):  # the same estimation in both loops
        np.testing.assert_array_equal(ea.estimate.x_hat, eb.estimate.x_hat)
        assert ea.detected == eb.detected
    fa, fs, detected = seen.handed(a[-1])
    assert fa[0] == a[-1].estimate.fa_hat[0] and detected
    fa, fs, detected = blind.handed(b[-1])
    assert not fa.any() and not fs.any() and not detected


def test_the_history_is_newest_first_below_the_initial_estimate():
    h = EstimateHistory(4, np.array([9.0]), d_max=2)
    assert h.push(0, np.array([0.0]))[:, 0].tolist() == [0.0, 9.0, 9.0]
    h.push(1, np.array([1.0]))
    window = h.push(2, np.array([2.0]))
    assert window[:, 0].tolist() == [2.0, 1.0, 0.0]
    window[0] = -1.0  # a copy: the controller may keep or change it
    assert h.push(3, np.array([3.0]))[:, 0].tolist() == [3.0, 2.0, 1.0]
