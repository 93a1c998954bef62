"""Integration of a nonlinear plant over one sample with the input held (scipy)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.integrate import solve_ivp


def integrate_sample(rhs: Callable[[float, np.ndarray], np.ndarray], x: np.ndarray, Ts: float,
                     rtol: float = 1e-8, atol: float = 1e-10) -> np.ndarray:
    """x(Ts) of  dx/dt = rhs(t, x)  from x(0) = x (adaptive Dormand-Prince, scipy)."""
    sol = solve_ivp(rhs, (0.0, Ts), np.asarray(x, float), method="RK45", rtol=rtol, atol=atol)
    if not sol.success:  # surfaced as non-finite state -> divergence is recorded by the loop
        return np.full_like(np.asarray(x, float), np.nan)
    return sol.y[:, -1]
