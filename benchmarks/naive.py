"""The baseline a user would write from the paper: the cvxpy problem rebuilt at every step.

`NaiveHFTPC` is HFTPC with one change: each solve builds Kothare's LMIs afresh as a cvxpy
Problem with the step's numbers as constants (no Parameters, no reuse), in the textbook form
of docs/methods.md (one block per vertex, no split blocks), and calls
`problem.solve(solver=cp.CLARABEL, ...)` through cvxpy's own Clarabel interface. It is the
same problem as hftpc's, posed with the same data scaling and solved to the same
tolerances, so that both reach the same optimum (bench checks gamma to 1e-3 on the steps
both solve):

* the same coordinates: the state scaled by hftpc's diagonal DARE scaling d
  (`state_scaling`) and by the norm s of the scaled state (the problem is homogeneous), the
  cost rows by om = gamma_hint^-1/2 with gamma_hint the naive controller's own previous
  scaled gamma (1 at the first solve);
* the same Clarabel settings as hftpc's: the option sets of Clarabel's record
  (backends/sdp.py, `attempts`: `CLARABEL_FIRST`, then Clarabel's defaults if that is not
  acceptable).

The blocks are written out here on purpose, not taken from lmi_problem's builder, except the
output-bound blocks, which have one builder (`output_bound_lmis`) so the baseline cannot
drift from hftpc's problem there. Everything
else (vertex sets, targets, the numpy certificate) is HFTPC's own, so a ratio of the two
measures the solving path only: canonicalization every step and the textbook cone sizes,
against the prebuilt direct path.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import cvxpy as cp
import numpy as np

from hftpc_bench.backends.sdp import sdp_backend
from hftpc_bench.controllers.hftpc.certificate import certify
from hftpc_bench.controllers.hftpc.lmi_problem import (
    MARGIN,
    VERTEX_MARGIN,
    KothareProblem,
    output_bound_lmis,
    scaled_vertices,
    state_scaling,
)
from hftpc_bench.controllers.hftpc.lmi_records import (
    LMIData,
    LMISolution,
    LMIStructure,
    SolveOutcome,
)
from hftpc_bench.controllers.hftpc.online import HFTPC
from hftpc_bench.controllers.hftpc.solve_attempts import CertifiedSolve, acceptable

CLARABEL = sdp_backend("clarabel")  # the solver of the baseline, and its facts


def _psd(M) -> cp.Constraint:
    return 0.5 * (M + M.T) >> 0


@dataclass(frozen=True)
class NaiveProblem:
    """The textbook problem of one step, with its variables and the scalings to undo."""

    problem: cp.Problem
    Q: cp.Variable
    Y: cp.Variable
    g: cp.Variable
    W: cp.Variable | None
    T: cp.Variable | None
    X: cp.Variable | None
    Z: cp.Variable | None
    d: np.ndarray  # the state scaling (state_scaling)
    sn: float  # the norm of the scaled state the data were divided by
    om: float  # the cost rows' scale: gamma = g / om^2


def naive_problem(struct: LMIStructure, data: LMIData, gamma_hint: float = 1.0) -> NaiveProblem:
    """The textbook problem with constants in hftpc's scaled coordinates (module docstring)."""
    vs = struct.vset
    nz, m = vs.nz, vs.m
    d = state_scaling(struct)
    # the model in the scaled coordinates x' = x / d
    As, Bs, Ads, Cs = scaled_vertices(vs, d)
    Wh, Rh = struct.Wh * d[None, :], struct.Rh
    r = Wh.shape[0]
    z = np.zeros
    xd = np.asarray(data.x, float).reshape(-1) / d
    Gd = None if data.G is None else np.asarray(data.G, float) / d[:, None]
    sn = float(np.sqrt(xd @ xd + (0.0 if Gd is None else np.sum(Gd * Gd))))
    sn = sn if sn > 0 and np.isfinite(sn) else 1.0
    h = gamma_hint if np.isfinite(gamma_hint) and gamma_hint > 0 else 1.0
    om = 1.0 / np.sqrt(h)  # gamma = gt / om^2: the cost rows scaled by om
    Q = cp.Variable((nz, nz), symmetric=True)
    Y = cp.Variable((m, nz))
    g = cp.Variable()
    x = (xd / sn).reshape(-1, 1)
    W = T = X = Z = None
    cons = []
    if struct.lk:
        dm = vs.d_max
        W = cp.Variable((nz, nz), symmetric=True)
        T = cp.Variable((dm, dm), symmetric=True)
        G = Gd / sn
        cons += [_psd(cp.bmat([[cp.reshape(1 - MARGIN - cp.trace(T), (1, 1), order="F"), x.T],
                               [x, Q]])),
                 _psd(cp.bmat([[T, G.T], [G, W]])), _psd(struct.lk_w_cap * vs.dbar * Q - W)]
    else:
        cons.append(_psd(cp.bmat([[np.full((1, 1), 1.0 - MARGIN), x.T], [x, Q]])))
    Qm = (1.0 - VERTEX_MARGIN) * Q  # the same margins as hftpc's problem (lmi_problem.py)
    for j in range(vs.size):
        A, B, Ad = As[j], Bs[j], Ads[j]
        AQBY = A @ Q + B @ Y
        n = nz
        QW, YR = om * (Q @ Wh.T), om * (Y.T @ Rh.T)
        if struct.lk:
            M = cp.bmat([
                [Qm, z((n, n)), AQBY.T, QW, YR, Q],
                [z((n, n)), W, W @ Ad.T, z((n, r)), z((n, m)), z((n, n))],
                [AQBY, Ad @ W, Qm, z((n, r)), z((n, m)), z((n, n))],
                [QW.T, z((r, n)), z((r, n)), g * np.eye(r), z((r, m)), z((r, n))],
                [YR.T, z((m, n)), z((m, n)), z((m, r)), g * np.eye(m), z((m, n))],
                [Q, z((n, n)), z((n, n)), z((n, r)), z((n, m)), W / vs.dbar]])
        else:
            M = cp.bmat([[Qm, AQBY.T, QW, YR],
                         [AQBY, Qm, z((n, r)), z((n, m))],
                         [QW.T, z((r, n)), g * np.eye(r), z((r, m))],
                         [YR.T, z((m, n)), z((m, r)), g * np.eye(m)]])
        cons.append(_psd(M))
    if struct.u_rows:
        mb = len(struct.u_rows)
        X = cp.Variable((mb, mb), symmetric=True)
        DY = np.diag(np.asarray(data.u_inv, float) * sn) @ Y[list(struct.u_rows), :]
        cons += [_psd(cp.bmat([[X, DY], [DY.T, Q]])), cp.diag(X) <= 1.0 - MARGIN]
    if struct.y_rows:
        pb = len(struct.y_rows)
        Z = cp.Variable((pb, pb), symmetric=True)
        Dy = np.diag(np.asarray(data.y_inv, float) * sn)
        cons += output_bound_lmis(struct, (As, Bs, Ads, Cs), range(vs.size), Dy, Q, Y, W, Z)
    return NaiveProblem(cp.Problem(cp.Minimize(g), cons), Q, Y, g, W, T, X, Z, d, sn, om)


def naive_solve(struct: LMIStructure, data: LMIData, gamma_hint: float = 1.0,
                options: dict | None = None) -> tuple[SolveOutcome, float]:
    """Build the textbook problem with constants in hftpc's scaled coordinates and solve it.

    Returns (outcome in the model's coordinates, the scaled gamma for the next hint)."""
    t0 = time.perf_counter()
    npb = naive_problem(struct, data, gamma_hint)
    problem, Q, Y, g = npb.problem, npb.Q, npb.Y, npb.g
    W, T, X, Z, d, sn, om = npb.W, npb.T, npb.X, npb.Z, npb.d, npb.sn, npb.om
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Solution may be inaccurate")
            problem.solve(solver=CLARABEL.cvxpy_name, **(options or {}))
        status, err = str(problem.status), ""
    except Exception as exc:  # noqa: BLE001 - recorded like HFTPC does
        status, err = "solver_error", f"{type(exc).__name__}: {exc}"
    wall = time.perf_counter() - t0
    sol = None
    g_scaled = float("nan")
    if not err and Q.value is not None and Y.value is not None and g.value is not None:
        def val(v):
            return None if v is None or v.value is None else np.array(v.value, float)

        # back to the model's coordinates: undo d, s and om (X~, Z~, T are scale-free)
        s2, dd = sn ** 2, np.outer(d, d)
        g_scaled = float(g.value) / om ** 2
        Wv = val(W)
        sol = LMISolution(s2 * np.array(Q.value) * dd, s2 * np.array(Y.value) * d[None, :],
                          s2 * g_scaled, val(X), val(Z),
                          None if Wv is None else s2 * Wv * dd, val(T))
    stats = problem.solver_stats if not err else None
    st = getattr(stats, "solve_time", None)
    it = getattr(stats, "num_iters", None)
    return SolveOutcome(CLARABEL.name, status, sol, float(st) if st is not None else wall,
                        int(it) if it is not None else -1,
                        float(problem.compilation_time or np.nan) if not err else np.nan,
                        np.nan, wall, err, "naive-cvxpy"), g_scaled


class NaiveHFTPC(HFTPC):
    """HFTPC whose every solve rebuilds the textbook cvxpy problem (see module docstring)."""

    name = "naive-cvxpy"

    def solve_certified(self, prob: KothareProblem, data: LMIData) -> CertifiedSolve:
        """hftpc's attempts (its Clarabel option sets, in order) on the rebuilt problem."""
        hints = self.__dict__.setdefault("_naive_hints", {})
        tried: list[str] = []
        first = None
        for opts in CLARABEL.attempts:
            out, g = naive_solve(prob.struct, data, hints.get(id(prob), 1.0), dict(opts))
            if np.isfinite(g) and g > 0:
                hints[id(prob)] = g
            cert = certify(prob.struct, out.solution, data, self.settings.certificate_tol,
                           radii="rejected", scaled_tol=CLARABEL.certificate_scaled_tol) \
                if out.solution else None
            tried.append(f"{CLARABEL.name}:{out.status}")
            first = first or (out, cert)
            if acceptable(out, cert, self.settings.accept_certified_inaccurate):
                return CertifiedSolve(out, cert, True, False, tried)
        out, cert = first
        return CertifiedSolve(out, cert, False, False, tried)


__all__ = ["NaiveHFTPC", "NaiveProblem", "naive_problem", "naive_solve"]
