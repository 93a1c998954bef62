"""What every controller receives and returns each step (the registry: registry.py).

A controller sees only the observer's estimates, its own model and the reference; never the
plant's truth. Its `step(ctx) -> ControlResult` is timed by the closed loop as a whole; the
controller reports the solver's own time inside the result.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass(frozen=True, slots=True)
class ControlContext:
    """The information available to a controller at step k."""

    k: int
    t: float
    x_hat: np.ndarray  # (n,) state estimate x(k|k)
    x_hist: np.ndarray  # (d_max+1, n) estimates [x(k), x(k-1), ..., x(k-d_max)]
    fa_hat: np.ndarray  # (m,) estimated additive actuator fault (equivalent input units)
    fs_hat: np.ndarray  # (p,) estimated additive sensor fault
    mode_weights: np.ndarray  # (n_modes,) one-hot for switched systems, memberships for T-S
    reference: np.ndarray  # (len(tracked),) reference of the tracked outputs at k
    reference_preview: np.ndarray  # (N + 1, len(tracked)) references at k..k+N
    fault_detected: bool
    u_prev: np.ndarray  # (m,) input applied at k-1

    @property
    def mode(self) -> int:
        return int(np.argmax(self.mode_weights))


@dataclass(slots=True)
class ControlResult:
    """One step's decision and what it cost.

    The closed loop reads only the typed fields; `info` is the controller's own free-form
    detail (objective, attempts, certificate figures, ...), for tests and diagnosis, never
    read by the loop."""

    u: np.ndarray
    status: str  # "optimal" | "inaccurate" | "infeasible" | "failed" | "fallback" | ...
    solve_time_s: float = float("nan")  # the solver's own figure (or perf_counter around it)
    iterations: int = -1
    certified: bool | None = None  # None: no certificate applies (QP)
    gamma: float = float("nan")
    failed: bool = False  # the step could not use a fresh solution
    vertex_set: str = ""
    info: dict = field(default_factory=dict)
    event: str | None = field(default=None, kw_only=True)  # e.g. "switched_to_faulty_set"
    error: str | None = field(default=None, kw_only=True)  # why the step failed
    solver_status: str | None = field(default=None, kw_only=True)  # the backend's own word
    gain: np.ndarray | None = field(default=None, kw_only=True)  # the applied feedback F


class Controller(Protocol):
    name: str

    def step(self, ctx: ControlContext) -> ControlResult: ...

    def describe(self) -> dict:
        """Settings and design-time facts for the manifest."""
        ...
