"""The baseline a user would write from the paper: the cvxpy problem rebuilt at every step.

`NaiveHFTPC` is HFTPC with one change: each solve builds Kothare's LMIs afresh as a cvxpy
Problem with the step's numbers as constants (no Parameters, no reuse), in the textbook form
of formulations.md 2 / 4(b) (no split blocks, no scaling beyond the homogeneous ||x||), and
calls `problem.solve(solver=cp.CLARABEL)` with Clarabel's default settings. Everything else
(vertex sets, targets, the numpy certificate, fallbacks) is HFTPC's own, so a ratio of the
two measures the solving path only: canonicalization every step, the textbook cone sizes and
Clarabel's defaults, against the prebuilt direct path.
"""

from __future__ import annotations

import time
import warnings

import cvxpy as cp
import numpy as np

from hftpc_bench.controllers.certificate import LMIData, LMISolution, LMIStructure, certify
from hftpc_bench.controllers.lmi_minmax import HFTPC, CertifiedSolve, acceptable
from hftpc_bench.controllers.lmi_problem import KothareProblem, SolveOutcome


def _psd(M) -> cp.Constraint:
    return 0.5 * (M + M.T) >> 0


def naive_solve(struct: LMIStructure, data: LMIData) -> SolveOutcome:
    """Build the textbook problem with constants and solve it with Clarabel's defaults."""
    t0 = time.perf_counter()
    vs = struct.vset
    nz, m = vs.nz, vs.m
    Wh, Rh = struct.Wh, struct.Rh
    r = Wh.shape[0]
    z = np.zeros
    Q = cp.Variable((nz, nz), symmetric=True)
    Y = cp.Variable((m, nz))
    g = cp.Variable()
    x = np.asarray(data.x, float).reshape(-1, 1)
    W = T = X = Z = None
    cons = []
    if struct.lk:
        dm = vs.d_max
        W = cp.Variable((nz, nz), symmetric=True)
        T = cp.Variable((dm, dm), symmetric=True)
        G = np.asarray(data.G, float)
        cons += [_psd(cp.bmat([[cp.reshape(1 - cp.trace(T), (1, 1), order="F"), x.T], [x, Q]])),
                 _psd(cp.bmat([[T, G.T], [G, W]])), _psd(struct.lk_w_cap * vs.dbar * Q - W)]
    else:
        cons.append(_psd(cp.bmat([[np.ones((1, 1)), x.T], [x, Q]])))
    for j in range(vs.size):
        A, B, Ad = vs.A[j], vs.B[j], vs.Ad[j]
        AQBY = A @ Q + B @ Y
        n = nz
        if struct.lk:
            M = cp.bmat([
                [Q, z((n, n)), AQBY.T, Q @ Wh.T, Y.T @ Rh.T, Q],
                [z((n, n)), W, W @ Ad.T, z((n, r)), z((n, m)), z((n, n))],
                [AQBY, Ad @ W, Q, z((n, r)), z((n, m)), z((n, n))],
                [Wh @ Q, z((r, n)), z((r, n)), g * np.eye(r), z((r, m)), z((r, n))],
                [Rh @ Y, z((m, n)), z((m, n)), z((m, r)), g * np.eye(m), z((m, n))],
                [Q, z((n, n)), z((n, n)), z((n, r)), z((n, m)), W / vs.dbar]])
        else:
            M = cp.bmat([[Q, AQBY.T, Q @ Wh.T, Y.T @ Rh.T],
                         [AQBY, Q, z((n, r)), z((n, m))],
                         [Wh @ Q, z((r, n)), g * np.eye(r), z((r, m))],
                         [Rh @ Y, z((m, n)), z((m, r)), g * np.eye(m)]])
        cons.append(_psd(M))
    if struct.u_rows:
        mb = len(struct.u_rows)
        X = cp.Variable((mb, mb), symmetric=True)
        DY = np.diag(np.asarray(data.u_inv, float)) @ Y[list(struct.u_rows), :]
        cons += [_psd(cp.bmat([[X, DY], [DY.T, Q]])), cp.diag(X) <= 1]
    if struct.y_rows:
        pb = len(struct.y_rows)
        Z = cp.Variable((pb, pb), symmetric=True)
        Dy = np.diag(np.asarray(data.y_inv, float))
        for j in range(vs.size):
            Cb = Dy @ vs.C[j][list(struct.y_rows)]
            CAQBY = Cb @ (vs.A[j] @ Q + vs.B[j] @ Y)
            if struct.lk:
                CAdW = (Cb @ vs.Ad[j]) @ W
                M = cp.bmat([[Z, CAQBY, CAdW], [CAQBY.T, Q, z((nz, nz))],
                             [CAdW.T, z((nz, nz)), W]])
            else:
                M = cp.bmat([[Z, CAQBY], [CAQBY.T, Q]])
            cons.append(_psd(M))
        cons.append(cp.diag(Z) <= 1)
    problem = cp.Problem(cp.Minimize(g), cons)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=cp.CLARABEL)
        status, err = str(problem.status), ""
    except Exception as exc:  # noqa: BLE001 - recorded like HFTPC does
        status, err = "solver_error", f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    sol = None
    if not err and Q.value is not None and Y.value is not None and g.value is not None:
        def val(v):
            return None if v is None or v.value is None else np.array(v.value, float)

        sol = LMISolution(np.array(Q.value), np.array(Y.value), float(g.value), val(X), val(Z),
                          val(W), val(T))
    stats = problem.solver_stats if not err else None
    st = getattr(stats, "solve_time", None)
    it = getattr(stats, "num_iters", None)
    return SolveOutcome("clarabel", status, sol, float(st) if st is not None else wall,
                        int(it) if it is not None else -1,
                        float(problem.compilation_time or np.nan) if not err else np.nan,
                        np.nan, wall, err, "naive-cvxpy")


class NaiveHFTPC(HFTPC):
    """HFTPC whose every solve rebuilds the textbook cvxpy problem (see module docstring)."""

    name = "naive-cvxpy"

    def solve_certified(self, prob: KothareProblem, data: LMIData) -> CertifiedSolve:
        out = naive_solve(prob.struct, data)
        cert = certify(prob.struct, out.solution, data, self.settings.certificate_tol,
                       radii="rejected") if out.solution else None
        ok = acceptable(out, cert, self.settings.accept_certified_inaccurate)
        return CertifiedSolve(out, cert, ok, False, [f"clarabel:{out.status}"])


__all__ = ["NaiveHFTPC", "naive_solve"]
