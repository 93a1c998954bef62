"""DAQP called directly on a prepared problem, for the QP controllers' per-step solves.

A qp-mpc step's QP has H, G, lb, ub fixed per mode (the prediction); only f and h change.
qpsolvers' DAQP wrapper rebuilds the constraint stack (bupper, blower, sense, A) on every
call and costs about as much as DAQP's own solve on these small QPs (issue 26: 45-50 % of a
qp-mpc step outside the solver); here those arrays are built once per prepared problem and
a step writes f and h into a DAQP workspace set up once with the arguments qpsolvers would
pass (the same bounds as simple bounds first, G's rows after), so the QP is the same; the
solution agrees with the qpsolvers route to 1e-9 (tests/backends/test_qp_direct.py). The
result is judged by the same independent check as every qpsolvers call (qp_solve.judged).
Every other backend, and the cross-check in the tests, keep going through qpsolvers.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from ctypes import c_int
from typing import Any

import numpy as np
import qpsolvers

from hftpc_bench.backends.qp_solve import QPOutcome, judged

__all__ = ["DIRECT_BACKENDS", "PreparedDAQP", "prepared_qp"]

DIRECT_BACKENDS = ("daqp",)

# DAQP's exit flags (daqp/include/constants.h): > 0 solved; the words as qpsolvers' users see
_EXIT = {-1: "infeasible", -2: "cycling", -3: "unbounded", -4: "iteration limit",
         -5: "nonconvex problem", -6: "initial working set overdetermined",
         -7: "time limit"}


class PreparedDAQP:
    """One QP structure (H, G, lb, ub) in a DAQP workspace (`daqp.Model`), its f and h set
    per call: H is factorised once, and each solve starts from the previous solve's working
    set (DAQP's own hot start; the primal start of the qpsolvers route is not passed)."""

    def __init__(self, H: np.ndarray, G: np.ndarray | None, lb: np.ndarray | None,
                 ub: np.ndarray | None, options: Mapping[str, Any]) -> None:
        import daqp

        self._model = daqp.Model()
        self._ready = False
        self.H = np.ascontiguousarray(H, dtype=float)
        n = self.H.shape[0]
        self.ms = n if (lb is not None or ub is not None) else 0
        self.mineq = 0 if G is None else int(G.shape[0])
        m = self.ms + self.mineq
        self.A = (np.ascontiguousarray(G, dtype=float) if self.mineq
                  else np.zeros((0, n)))
        self.bupper = np.empty(m)
        self.blower = np.full(m, -1e30)
        if self.ms:
            self.bupper[:self.ms] = ub if ub is not None else 1e30
            if lb is not None:
                self.blower[:self.ms] = lb
        self.sense = np.zeros(m, dtype=c_int)
        self.options = dict(options)

    def solve(self, problem: qpsolvers.Problem, initvals: np.ndarray | None = None,
              scale_rhs: float = 1.0, check: Callable[[np.ndarray], float] | None = None
              ) -> QPOutcome:
        """Solve with `problem`'s q and h (its H, G, lb, ub are this prepared structure's),
        timed alone, never raising; the solution judged as `solve_qp` judges one.
        `initvals` is accepted for the interface and not used (see the class)."""
        model = self._model
        if self.mineq:
            self.bupper[self.ms:] = problem.h
        t0 = time.perf_counter()
        try:
            if not self._ready:
                model.setup(self.H, problem.q, self.A, self.bupper, self.blower, self.sense)
                if self.options:
                    model.settings = self.options
                self._ready = True
            elif self.mineq:
                model.update(f=problem.q, bupper=self.bupper)
            else:
                model.update(f=problem.q)
            x, obj, flag, info = model.solve()
        except Exception as exc:  # a solver problem is a result, not a crash
            self._ready = False  # set up afresh next time
            return QPOutcome(None, "failed", time.perf_counter() - t0,
                             error=f"{type(exc).__name__}: {exc}")
        dt = time.perf_counter() - t0
        iters = int(info.get("iterations", -1)) if type(info) is dict else -1
        if flag <= 0:
            word = _EXIT.get(int(flag), f"exit flag {int(flag)}")
            return QPOutcome(None, "infeasible" if flag == -1 else "failed", dt, iters, word,
                             "backend returned no solution")
        return judged(problem, x, dt, iters, scale_rhs, check, float(obj), _no_status)


def _no_status() -> None:
    return None


def prepared_qp(backend: str, problem: qpsolvers.Problem,
                options: Mapping[str, Any]) -> PreparedDAQP | None:
    """The direct route for `backend` on `problem`'s fixed matrices (dense), or None: the
    backend has none, or the matrices are sparse (go through qpsolvers)."""
    if backend not in DIRECT_BACKENDS or not isinstance(problem.P, np.ndarray):
        return None
    if problem.A is not None or (problem.G is not None and not isinstance(problem.G,
                                                                         np.ndarray)):
        return None
    return PreparedDAQP(problem.P, problem.G, problem.lb, problem.ub, options)
