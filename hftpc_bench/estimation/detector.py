"""The fault detector: a threshold on the norm of the fault estimate, held and latched."""

from __future__ import annotations

import numpy as np


class FaultDetector:
    """Fires when ||f_hat|| stays above `threshold` for `hold` consecutive steps; then latches."""

    def __init__(self, threshold: float, hold: int) -> None:
        self.threshold = threshold
        self.hold = hold
        self.count = 0
        self.fired_at: int | None = None

    def step(self, f_hat: np.ndarray, k: int) -> bool:
        if self.fired_at is not None:
            return True
        self.count = self.count + 1 if float(np.linalg.norm(f_hat)) > self.threshold else 0
        if self.count >= self.hold:
            self.fired_at = k
            return True
        return False
