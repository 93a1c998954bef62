"""What every estimator returns each step, and the interface the closed loop drives
(the registry: registry.py; docs/extending.md "Adding an estimator").

An estimator sees what a controller's observer may see: the measurement, the input applied
at k-1 and the mode weights of the controller's model; never the plant's truth. The closed
loop builds one per controller loop (each controller has its own estimator and detector).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


@dataclass(frozen=True, slots=True)
class Estimate:
    """One step's estimates: the state x(k|k) and the fault estimates f(k|k)."""

    x_hat: np.ndarray
    fa_hat: np.ndarray  # (m,) zeros unless the observer estimates actuator faults
    fs_hat: np.ndarray  # (p,) zeros unless it estimates sensor faults
    residual: float  # ||y - C z(k|k-1)||


class Estimator(Protocol):
    """`step(y, u_prev, k, weights) -> Estimate`, like a plant's and a controller's `step`:
    y the measurement at k (sensor faults and noise included), u_prev the input the
    controller applied at k-1 (zeros at k = 0), weights the controller model's mode weights
    at k (one-hot for a switched model, memberships for a T-S one)."""

    def step(self, y: np.ndarray, u_prev: np.ndarray, k: int,
             weights: np.ndarray) -> Estimate:
        """The estimates at step k, in filter form (x(k|k), f(k|k))."""
        ...
