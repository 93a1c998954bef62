"""Calling a QP backend through qpsolvers: timed alone, never raising, checked by us.

Both QP controllers (qp-mpc, robust-qp-mpc) hand their QP to `solve_qp`; what differs
between backends (default options, warm start, sparse matrices, the reported objective,
iteration counts and status words) is looked up in the registry (backends/qp.py).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as spa

from hftpc_bench.backends.qp import qp_backend

__all__ = ["FEAS_TOL", "QPOutcome", "as_sparse", "judged", "max_violation", "solve_qp"]

FEAS_TOL = 1e-6  # independent feasibility check: max violation <= FEAS_TOL * scale


@dataclass(slots=True)
class QPOutcome:
    """What one backend call produced, judged by us and not only by the backend."""

    x: np.ndarray | None
    # "optimal"; "infeasible" when the backend says so (or an output bound no input can
    # meet); "failed" otherwise: exception, no solution, or a solution our check rejects
    status: str
    solve_time_s: float
    iterations: int = -1
    backend_status: str | None = None
    error: str | None = None
    violation: float = float("nan")
    obj: float = float("nan")  # 1/2 x'Px + q'x as the backend reports it (trusted ones only)


def max_violation(problem: qpsolvers.Problem, x: np.ndarray) -> float:
    """Largest violation of lb <= x <= ub and G x <= h, computed by numpy."""
    parts = [0.0]
    if problem.lb is not None:
        parts.append(float((problem.lb - x).max()))
    if problem.ub is not None:
        parts.append(float((x - problem.ub).max()))
    if problem.G is not None:
        parts.append(float((problem.G @ x - problem.h).max()))
    if len(parts) == 1:
        parts.append(0.0 if math.isfinite(float(x.sum())) else math.nan)
    return math.nan if any(p != p for p in parts) else max(parts)


def as_sparse(problem: qpsolvers.Problem) -> qpsolvers.Problem:
    """The same QP with CSC matrices (what the sparse backends convert to anyway)."""
    G = None if problem.G is None else spa.csc_matrix(problem.G)
    A = None if problem.A is None else spa.csc_matrix(problem.A)
    return qpsolvers.Problem(spa.csc_matrix(problem.P), problem.q, G, problem.h, A,
                             problem.b, problem.lb, problem.ub)


def solve_qp(problem: qpsolvers.Problem, backend: str, initvals: np.ndarray | None = None,
             options: Mapping[str, Any] | None = None, scale_rhs: float = 1.0,
             check: Callable[[np.ndarray], float] | None = None) -> QPOutcome:
    """One qpsolvers call, timed alone, never raising; the result is checked independently.

    `check(x)` returns the largest constraint violation (NaN if x is not finite); the
    default is `max_violation` on the problem's own data.
    """
    spec = qp_backend(backend)
    opts = spec.options if options is None else options
    if spec.sparse and isinstance(problem.P, np.ndarray):
        problem = as_sparse(problem)  # the controller hands them over as CSC already
    if not spec.warm_start:
        initvals = None  # e.g. HiGHS warns on every call otherwise
    t0 = time.perf_counter()
    try:
        sol = qpsolvers.solve_problem(problem, solver=backend, initvals=initvals, **opts)
    except Exception as exc:  # a solver problem is a result, not a crash
        return QPOutcome(None, "failed", time.perf_counter() - t0,
                         error=f"{type(exc).__name__}: {exc}")
    dt = time.perf_counter() - t0
    extras = sol.extras or {}
    iters = spec.read_iterations(extras) if extras else -1
    x = sol.x
    if not sol.found or x is None:
        bstatus = spec.status(extras)  # daqp, highs: qpsolvers passes no status on
        word = "infeasible" if bstatus is not None and "infeas" in bstatus.lower() else "failed"
        return QPOutcome(None, word, dt, iters, bstatus, "backend returned no solution")
    obj = float(sol.obj) if spec.objective_reported and sol.obj is not None else float("nan")
    return judged(problem, x, dt, iters, scale_rhs, check, obj, lambda: spec.status(extras))


def judged(problem: qpsolvers.Problem, x: Any, dt: float, iters: int, scale_rhs: float,
           check: Callable[[np.ndarray], float] | None, obj: float,
           status: Callable[[], str | None]) -> QPOutcome:
    """A backend's solution x, checked by us (`check`, else `max_violation` on the problem's
    own data): the one judgement of every route (qpsolvers or a direct call, qp_direct.py)."""
    x = np.asarray(x, float)
    if x.shape != problem.q.shape:
        viol = math.nan
    else:
        viol = max_violation(problem, x) if check is None else check(x)
    if viol != viol:
        return QPOutcome(None, "failed", dt, iters, status(), "non-finite or misshaped solution")
    if viol > FEAS_TOL * scale_rhs and problem.h is not None:  # relative to |h| as well
        scale_rhs = max(scale_rhs, float(np.abs(problem.h).max()))
    if viol > FEAS_TOL * scale_rhs:
        return QPOutcome(None, "failed", dt, iters, status(),
                         f"independent check: constraint violation {viol:.3g}", viol)
    return QPOutcome(x, "optimal", dt, iters, None, None, viol, obj)

