"""What every controller receives and returns each step (the registry: registry.py).

A controller sees only the observer's estimates, its own model and the reference; never the
plant's truth. Its `step(ctx) -> ControlResult` is timed by the closed loop as a whole; the
controller reports the solver's own time inside the result.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from hftpc_bench.evaluation.statuses import StepStatus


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

    The closed loop reads only the typed fields; `failed` follows from `status`. `info` is
    the controller's own free-form detail (objective, attempts, certificate figures, ...),
    for tests and diagnosis, never read by the loop."""

    u: np.ndarray
    status: StepStatus  # a status word (evaluation/statuses.py); a plain str is converted
    solve_time_s: float = float("nan")  # the solver's own figure (or perf_counter around it)
    iterations: int = -1
    certified: bool | None = None  # None: no certificate applies (QP)
    gamma: float = float("nan")
    vertex_set: str = ""
    info: dict = field(default_factory=dict)
    event: str | None = field(default=None, kw_only=True)  # e.g. "switched_to_faulty_set"
    error: str | None = field(default=None, kw_only=True)  # why the step failed
    solver_status: str | None = field(default=None, kw_only=True)  # the backend's own word
    gain: np.ndarray | None = field(default=None, kw_only=True)  # the applied feedback F

    def __post_init__(self) -> None:
        self.status = StepStatus.of(self.status)  # an unknown word raises here, in the step

    @property
    def failed(self) -> bool:
        """The step could not use a fresh solution: derived from `status` (its group is
        infeasible or failed), so the two cannot disagree."""
        return self.status.failed


@dataclass(frozen=True)
class ControllerInfo:
    """What the harness reads from a controller, typed: the manifest's `solvers_used` and
    `validate`'s design notes. `route` is how a solver was reached (hftpc: "direct" or
    "cvxpy"), never a solver's name, so the two cannot be confused again."""

    solver: str  # the numerical solver that ran: clarabel, daqp, ... (or "none")
    route: str | None = None
    fallback_solver: str | None = None
    fallback_steps: int = 0  # steps that used the fallback solver
    design_notes: tuple[str, ...] = ()

    @property
    def solvers_used(self) -> str:
        """The manifest's entry: the solver, plus the fallback when a step used it."""
        if self.fallback_solver and self.fallback_steps > 0:
            return f"{self.solver}+{self.fallback_solver}"
        return self.solver


@dataclass(frozen=True)
class DesignFacts(Mapping[str, Any]):
    """A controller's `describe()` as a run keeps it (summary.json's `design` entry): a copy
    taken when it was read, read-only, written unchanged (`to_dict`). A plugin's describe()
    may return any mapping; `of` refuses anything else instead of storing it."""

    _facts: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def of(cls, described: Mapping[str, Any]) -> DesignFacts:
        if not isinstance(described, Mapping):
            raise TypeError(f"describe() returned {type(described).__name__}, not a mapping")
        return cls(dict(described))

    def __getitem__(self, key: str) -> Any:
        return self._facts[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self._facts)

    def __len__(self) -> int:
        return len(self._facts)

    def to_dict(self) -> dict[str, Any]:
        """The stored form: the mapping describe() returned, keys in its order."""
        return dict(self._facts)


class Controller(Protocol):
    """The interface the closed loop drives (docs/extending.md)."""

    name: str

    def step(self, ctx: ControlContext) -> ControlResult:
        """One decision from the estimates at step k."""
        ...

    def reset(self) -> None:
        """Forget the previous run's step state, so an instance can run again from k = 0
        (the closed loop calls it before the first step)."""
        ...

    def info(self) -> ControllerInfo:
        """The typed facts the harness reads."""
        ...

    def describe(self) -> Mapping[str, Any]:
        """Settings and design-time facts for summary.json's `design` entry (free form)."""
        ...
