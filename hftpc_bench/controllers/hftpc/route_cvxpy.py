"""The cvxpy route of the LMI problem: `problem.solve` with any installed SDP solver.

docs/formulations.md section 2. Used for every solver whose record (backends/sdp.py) has no
direct route, and for Clarabel when the backend "cvxpy" is asked for; cvxpy canonicalizes the
DPP problem and calls the solver by the record's `cvxpy_name`.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable
from typing import Protocol

import cvxpy as cp
import numpy as np

from hftpc_bench.backends.sdp import SDPBackend
from hftpc_bench.controllers.hftpc.lmi_records import LMIData, LMISolution, SolveOutcome


class CvxpyProgram(Protocol):
    """What the cvxpy route needs of an LMI problem (lmi_problem.KothareProblem)."""

    problem: cp.Problem

    def set_data(self, data: LMIData) -> None: ...

    def variable_value(self, name: str) -> np.ndarray | None: ...

    def to_solution(self, get: Callable[[str], np.ndarray | None]) -> LMISolution | None: ...


def solve_cvxpy(kp: CvxpyProgram, data: LMIData, rec: SDPBackend, opts: dict,
                warm_start: bool, t0: float) -> SolveOutcome:
    """One solve through cvxpy with the solver of `rec`; failure is an outcome (status
    'solver_error'). cvxpy's warm start only where the record says it helps
    (`cvxpy_warm_start`: not Clarabel's)."""
    kp.set_data(data)
    solver = rec.name
    warm = bool(warm_start and rec.cvxpy_warm_start)
    try:
        with warnings.catch_warnings():  # the status is recorded; no console noise
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            kp.problem.solve(solver=rec.cvxpy_name, warm_start=warm, **opts)
        status, err = str(kp.problem.status), ""
    except Exception as exc:  # cvxpy.SolverError, numerical errors inside a backend
        status, err = "solver_error", f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    stats = getattr(kp.problem, "solver_stats", None) if not err else None  # not stale
    st = getattr(stats, "solve_time", None) if stats is not None else None
    it = getattr(stats, "num_iters", None) if stats is not None else None
    setup = getattr(stats, "setup_time", None) if stats is not None else None
    comp = getattr(kp.problem, "compilation_time", None) if not err else None
    sol = kp.to_solution(kp.variable_value) if err == "" else None
    solve_s = min(float(st), wall) if st is not None else wall
    return SolveOutcome(solver, status, sol, solve_s,
                        int(it) if it is not None else -1,
                        float(comp) if comp is not None else float("nan"),
                        float(setup) if setup is not None else float("nan"), wall, err,
                        "cvxpy", float(st) if st is not None else float("nan"))


__all__ = ["CvxpyProgram", "solve_cvxpy"]
