"""The fault detector fires after `hold` consecutive steps above the threshold, then latches."""

from __future__ import annotations

import numpy as np

from hftpc_bench.estimation.detector import FaultDetector


def test_detector_needs_hold_consecutive_steps_then_latches():
    det = FaultDetector(threshold=0.5, hold=3)
    seq = [0.6, 0.6, 0.1, 0.6, 0.6, 0.6, 0.0, 0.0]
    fired = [det.step(np.array([v]), k) for k, v in enumerate(seq)]
    assert fired == [False, False, False, False, False, True, True, True]
    assert det.fired_at == 5
