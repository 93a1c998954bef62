"""The min-gamma LMI problem of one vertex set, and the two ways it is solved.

docs/formulations.md sections 2 and 4. `KothareProblem` builds the problem once as a cvxpy
Problem with Parameters (DPP) and solves it either through cvxpy (`backend="cvxpy"`, any SDP
solver; route_cvxpy.py) or, for Clarabel, directly (`backend="direct"`; route_direct.py): the
cone program is taken from cvxpy once (`get_problem_data`), and each step only applies the
parameters to its parameter-affine map (one sparse mat-vec), then hands the numbers to the
Clarabel solver object kept from the previous step (`update`, same sparsity; no
re-canonicalization, no symbolic re-analysis).

Form of the LMIs ("split", the default). Clarabel's interior-point method factors, every
iteration, a dense block of size k(k+1)/2 per PSD cone of order k: the cost grows like k^6.
The textbook vertex LMI of Kothare (order 2 nz + r + m) repeats, in every vertex, the cost
terms Q Wx^1/2 and Y'R^1/2, which do not depend on the vertex. With one more symmetric
variable S they are moved into a single shared block, exactly:

    [S  (Wx^1/2 Q)'  (R^1/2 Y)'  ]                  [Q - S        (A_j Q + B_j Y)'      ]
    [*   gamma I      0           ] >= 0,  and       [A_j Q + B_j Y  Q - Ad_j W Ad_j'    ] >= 0
    [*   0            gamma I     ]                   for every vertex j (order 2 nz)

(for L-K the shared block also carries [.. Q; .. W/dbar] and the vertex block the delayed term
Ad_j W Ad_j', a Schur complement on the W block of the L-K LMI; for augmented/no delay that
term is absent). Both directions hold: given a solution of the textbook LMIs take
S = (Q Wx Q + Y'RY)/gamma (+ dbar Q W^-1 Q for L-K); given a split solution the Schur
complements of the textbook blocks are >= the split vertex blocks. So gamma, Q, Y (hence F)
are those of the textbook problem; the numpy certificate (certificate.py) keeps checking the
textbook blocks themselves. On the pendulum the vertex cones shrink from order 19 to 14
(augmented) or from 21 to 8 (L-K), i.e. from 190 to 105 or 36 entries: per-iteration work
drops ~6x and ~100x. `form="kothare"` builds the textbook blocks (tests, benchmarks).

Symmetric matrix variables are built from plain vector variables (Q = reshape(E q)), so that
the direct backend reads them straight from Clarabel's x by column offsets.
"""

from __future__ import annotations

import gc
import math
import time
import warnings
from typing import Any

import cvxpy as cp
import numpy as np

from hftpc_bench.backends.sdp import ROUTES, sdp_backend
from hftpc_bench.controllers.hftpc.lmi_records import (
    LMIData,
    LMISolution,
    LMIStructure,
    SolveOutcome,
)
from hftpc_bench.controllers.hftpc.route_cvxpy import solve_cvxpy
from hftpc_bench.controllers.hftpc.route_direct import ClarabelDirect, solve_direct
from hftpc_bench.errors import DesignError

Form = str  # "split" | "kothare"
BACKENDS = ("auto", *ROUTES)
Y_BOUND2_CAP = 1e6  # cap of the squared scaled output bound of the L-K split form
#: margin of the normalised constraints (docs/methods.md "What the certificate certifies"):
#: the solve asks x'Q^-1 x (+ tr T) <= 1 - MARGIN and every normalised bound <= 1 - MARGIN.
#: Those rows are 1 by construction in every problem (the state is scaled to unit norm,
#: the bounds divided by their limit), so MARGIN is relative to the problem's scale; it is
#: 100x Clarabel's feasibility tolerance (1e-8), so a returned point keeps x inside its
#: ellipsoid and the bounds despite the solver's residual, and costs ~1e-6 of gamma.
MARGIN = 1e-6
#: margin of the vertex blocks in the scale of Q: [Q - S, .; ., Q] becomes
#: [(1 - VERTEX_MARGIN) Q - S, .; ., (1 - VERTEX_MARGIN) Q], i.e. the block >= VERTEX_MARGIN
#: diag(Q, Q), the scale the certificate checks in (certificate._scaled_min_eigs). Measured
#: (docs/methods.md): 3e-6 keeps the Cuzzola spring-mass points strictly inside (certified
#: design gamma 279.714, no uncertified step) for ~2e-6 of gamma on Kothare ex. 1; 1e-5 made
#: a delayed test plant's step "optimal_inaccurate", 3e-5 made Clarabel fail on Cuzzola.
VERTEX_MARGIN = 3e-6


def _psd(M: Any) -> cp.Constraint:
    return 0.5 * (M + M.T) >> 0


def _sym_basis(k: int) -> np.ndarray:
    """E (k*k, k(k+1)/2) with vec_F(Q) = E q for the upper-triangle vector q of Q."""
    t = k * (k + 1) // 2
    E = np.zeros((k * k, t))
    c = 0
    for j in range(k):
        for i in range(j + 1):
            E[i + k * j, c] = 1.0
            E[j + k * i, c] = 1.0
            c += 1
    return E


def _zero(M: np.ndarray) -> bool:
    return not np.any(np.asarray(M) != 0.0)


def output_rows_unique(struct: LMIStructure) -> list[int]:
    """Vertices whose output-constraint block differs (same C A_j, C B_j, C Ad_j: same block)."""
    vs = struct.vset
    rows = list(struct.y_rows)
    keep: list[int] = []
    seen: list[tuple[np.ndarray, ...]] = []
    for j in range(vs.size):
        Cb = vs.C[j][rows]
        key = (Cb @ vs.A[j], Cb @ vs.B[j], Cb @ vs.Ad[j])
        if not any(all(np.array_equal(a, b) for a, b in zip(key, s, strict=True))
                   for s in seen):
            seen.append(key)
            keep.append(j)
    return keep


def scaled_vertices(vs: Any, d: np.ndarray) -> tuple[list, list, list, list]:
    """The vertex matrices (A, B, Ad, C) in the scaled coordinates x' = x / d (the problem's
    own and the naive baseline's, benchmarks/naive.py)."""
    As = [a * d[None, :] / d[:, None] for a in vs.A]
    Bs = [b / d[:, None] for b in vs.B]
    Ads = [a * d[None, :] / d[:, None] for a in vs.Ad]
    Cs = [c * d[None, :] for c in vs.C]
    return As, Bs, Ads, Cs


def output_bound_lmis(struct: LMIStructure, verts: tuple[list, list, list, list], rows: Any,
                      Dy: Any, Q: Any, Y: Any, W: Any, Z: Any) -> list[cp.Constraint]:
    """The normalised output-bound LMIs (docs/formulations.md section 2), one block per
    vertex in `rows`, then diag(Z) <= 1 - MARGIN:

        [Z, Dy C (A_j Q + B_j Y); ., Q] >= 0, and for L-K
        [Z, Dy C (A_j Q + B_j Y), Dy C Ad_j W; ., Q, 0; ., 0, W] >= 0,

    with `verts` the (A, B, Ad, C) vertex lists in the problem's coordinates
    (scaled_vertices) and Dy the diagonal of inverse bounds (a cvxpy Parameter's diag in
    KothareProblem, numbers in the naive baseline, benchmarks/naive.py): one builder, so
    the two cannot drift apart."""
    Avs, Bvs, Advs, Cvs = verts
    nz = struct.vset.nz
    zero = np.zeros((nz, nz))
    cons: list[cp.Constraint] = []
    for j in rows:
        Cb = Cvs[j][list(struct.y_rows)]
        CAQBY = Dy @ (Cb @ (Avs[j] @ Q + Bvs[j] @ Y))
        CAd = Cb @ Advs[j]
        if struct.lk:
            CAdW = Dy @ (CAd @ W)
            M = cp.bmat([[Z, CAQBY, CAdW], [CAQBY.T, Q, zero], [CAdW.T, zero, W]])
        else:
            M = cp.bmat([[Z, CAQBY], [CAQBY.T, Q]])
        cons.append(_psd(M))
    cons.append(cp.diag(Z) <= 1.0 - MARGIN)
    return cons


def state_scaling(struct: LMIStructure, clip: float = 1e3) -> np.ndarray:
    """Diagonal scaling d of the LMI state: x' = x / d with d_i = P_ii^-1/2 (normalised).

    P solves the DARE of the first vertex's delay-free model (A_0 + Ad_0) with the problem's
    weights, so a unit step of every scaled coordinate costs about the same; a delayed copy
    (augmented state) gets the scale of its component. Physical units (rad, m,
    bar, ...) otherwise make the invariant ellipsoid Q very elongated and the interior point
    path long (pendulum: 24-34 iterations, or a numerical failure, instead of ~20). The ratio
    of the largest to the smallest d is capped at clip^2; ones if the DARE has no solution
    (e.g. a mode that is not stabilizable).
    """
    from scipy.linalg import solve_discrete_are

    vs = struct.vset
    nz = vs.nz
    n = vs.n if vs.method == "augmented" else nz
    keep = list(vs.delay_keep) if vs.delay_keep is not None else list(range(n))
    A0 = vs.A[0]
    if vs.method == "augmented":  # the delay-free x model: A + Ad of the first realization
        A = A0[:n, :n].copy()
        q = len(keep)
        for i in range(vs.d_max):
            A[:, keep] += A0[:n, n + i * q:n + (i + 1) * q]
    else:
        A = A0 + (vs.Ad[0] if vs.method == "lk" else 0.0)
    B = vs.B[0][:n]
    Wh = struct.Wh[:, :n]
    Wx = Wh.T @ Wh
    R = struct.Rh.T @ struct.Rh
    eps = 1e-9 * max(float(np.trace(Wx)), 1e-12)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            P = solve_discrete_are(A, B, Wx + eps * np.eye(n), R)
        p = np.diag(P)
    except (np.linalg.LinAlgError, ValueError):
        return np.ones(nz)
    if not np.all(np.isfinite(p)) or np.any(p <= 0):
        return np.ones(nz)
    d = 1.0 / np.sqrt(p)
    d = np.clip(d / np.exp(np.mean(np.log(d))), 1.0 / clip, clip)
    if vs.method == "augmented":  # a delayed copy of x_i has the units of x_i
        d = np.concatenate([d] + [d[keep]] * vs.d_max)
    return d


class KothareProblem:
    """The min-gamma LMI problem of one vertex set, built once with cvxpy Parameters.

    Parameters: scaled state x (nz, 1), inverse scaled bounds u_inv, y_inv, the LK history factor
    G (n, d_max), and Q_prev for nested (offline) tables. Raises DesignError if not DPP.
    """

    def __init__(self, struct: LMIStructure, form: Form = "split",
                 scaling: str = "dare") -> None:
        if form not in ("split", "kothare"):
            raise ValueError(f"unknown LMI form '{form}'; known: split, kothare")
        if scaling not in ("dare", "none"):
            raise ValueError(f"unknown LMI scaling '{scaling}'; known: dare, none")
        self.struct, self.form, self.scaling = struct, form, scaling
        vs = struct.vset
        nz, m = vs.nz, vs.m
        # the problem is solved in coordinates x' = x / d (diagonal), see state_scaling;
        # set_data and to_solution translate, so callers only see the model's coordinates
        d = state_scaling(struct) if scaling == "dare" else np.ones(nz)
        self.d = d
        self._dd = np.outer(d, d)
        Avs, Bvs, Advs, Cvs = scaled_vertices(vs, d)
        Wh, Rh = struct.Wh * d[None, :], struct.Rh
        r = Wh.shape[0]
        self._s = 1.0  # the norm the current data were divided by (param_values)
        self._om = 1.0
        # name -> (vector variable, shape of the matrix, E with vec(matrix) = E v, or None)
        self.variables: dict[str, tuple[cp.Variable, tuple[int, ...], np.ndarray | None]] = {}
        Q = self._sym("Q", nz)
        Y = self._plain("Y", (m, nz))
        # gamma = gt / om^2 with the congruence diag(I, om I) on the cost rows:
        # [S, om K'; om K, gt I] >= 0 is [S, K'; K, gamma I] >= 0. With om^2 = 1/(expected
        # gamma) the solver's variable gt is ~1 and the block's entries O(1), instead of an
        # interior-point path that has to climb from 1 to gamma ~ 1e3..1e4 (pendulum).
        g = self._plain("gt", ())
        x = cp.Parameter((nz, 1), name="x")
        om = cp.Parameter(nonneg=True, name="om", value=1.0)
        self.om = om
        self.Q, self.Y, self.gamma, self.x = Q, Y, g, x
        self.X = self.Z = self.W = self.T = self.S = None
        self.G = self.u_inv = self.y_inv = self.Q_prev = None
        cons: list[cp.Constraint] = []
        z = np.zeros
        W = None
        if struct.lk:
            dm = vs.d_max
            W = self._sym("W", nz)
            T = self._sym("T", dm)
            G = cp.Parameter((nz, dm), name="G")
            self.W, self.T, self.G = W, T, G
            cons.append(_psd(cp.bmat([[cp.reshape(1 - MARGIN - cp.trace(T), (1, 1),
                                                             order="F"), x.T],
                                      [x, Q]])))
            cons.append(_psd(cp.bmat([[T, G.T], [G, W]])))
            # With a rank-deficient Ad, W can grow without bound along ker Ad (S = gamma W^-1
            # -> 0 there) and the optimum is not attained: solvers then stop "inaccurate".
            # Capping W relative to Q keeps it attained; it is a sound restriction (it only
            # removes candidates) and costs < 1 % of gamma in the tests.
            cons.append(_psd(struct.lk_w_cap * vs.dbar * Q - W))
        else:
            cons.append(_psd(cp.bmat([[np.full((1, 1), 1.0 - MARGIN), x.T], [x, Q]])))
        if form == "split":
            S = self._sym("S", nz)
            self.S = S
            # (r + m, nz): the vertex-independent cost terms, om-scaled
            K = om * cp.vstack([Wh @ Q, Rh @ Y])
            rm = r + m
            cons.append(_psd(cp.bmat([[S, K.T], [K, g * np.eye(rm)]])))
            if struct.lk:
                # S + S2 >= (Q Wx Q + Y'RY)/gamma + dbar Q W^-1 Q in two cones (orders
                # nz + r + m and 2 nz) rather than one of order 2 nz + r + m: exact, cheaper
                S2 = self._sym("S2", nz)
                cons.append(_psd(cp.bmat([[S2, Q], [Q, W / vs.dbar]])))
                S = S + S2
            Qm = (1.0 - VERTEX_MARGIN) * Q
            for j in range(vs.size):
                A, B, Ad = Avs[j], Bvs[j], Advs[j]
                AQBY = A @ Q + B @ Y
                low = Qm - Ad @ W @ Ad.T if (struct.lk and not _zero(Ad)) else Qm
                cons.append(_psd(cp.bmat([[Qm - S, AQBY.T], [AQBY, low]])))
        else:
            Qm = (1.0 - VERTEX_MARGIN) * Q
            for j in range(vs.size):
                A, B, Ad = Avs[j], Bvs[j], Advs[j]
                AQBY = A @ Q + B @ Y
                if struct.lk:
                    n = nz
                    M = cp.bmat([
                        [Qm, z((n, n)), AQBY.T, om * (Q @ Wh.T), om * (Y.T @ Rh.T), Q],
                        [z((n, n)), W, W @ Ad.T, z((n, r)), z((n, m)), z((n, n))],
                        [AQBY, Ad @ W, Qm, z((n, r)), z((n, m)), z((n, n))],
                        [om * (Wh @ Q), z((r, n)), z((r, n)), g * np.eye(r), z((r, m)),
                         z((r, n))],
                        [om * (Rh @ Y), z((m, n)), z((m, n)), z((m, r)), g * np.eye(m),
                         z((m, n))],
                        [Q, z((n, n)), z((n, n)), z((n, r)), z((n, m)), W / vs.dbar],
                    ])
                else:
                    M = cp.bmat([
                        [Qm, AQBY.T, om * (Q @ Wh.T), om * (Y.T @ Rh.T)],
                        [AQBY, Qm, z((nz, r)), z((nz, m))],
                        [om * (Wh @ Q), z((r, nz)), g * np.eye(r), z((r, m))],
                        [om * (Rh @ Y), z((m, nz)), z((m, r)), g * np.eye(m)],
                    ])
                cons.append(_psd(M))
        if struct.u_rows:
            mb = len(struct.u_rows)
            X = self._sym("X", mb)
            u_inv = cp.Parameter(mb, nonneg=True, name="u_inv")
            self.X, self.u_inv = X, u_inv
            DY = cp.diag(u_inv) @ Y[list(struct.u_rows), :]
            cons += [_psd(cp.bmat([[X, DY], [DY.T, Q]])), cp.diag(X) <= 1.0 - MARGIN]
        self.y_bound2 = None
        self._z_unnormalized = bool(struct.y_rows and struct.lk and form == "split")
        if struct.y_rows:
            pb = len(struct.y_rows)
            Z = self._sym("Z", pb)
            self.Z = Z
            # identical blocks (vertices differing only where C does not look) once
            rows = output_rows_unique(struct) if form == "split" else range(vs.size)
            if self._z_unnormalized:
                # L-K: Z_u = Dy^-1 Z Dy^-1 (the congruence diag(Dy^-1, I) of the normalised
                # block) lets the delayed term C Ad W Ad'C' enter by a Schur complement on W
                # (order p + n instead of p + 2n; with Dy inside it would not be DPP). The
                # bound moves into b: diag(Z_u) <= 1/y_inv^2, capped at Y_BOUND2_CAP, which
                # only tightens it (sound).
                yb2 = cp.Parameter(pb, nonneg=True, name="y_bound2")
                self.y_bound2 = yb2
                for j in rows:
                    Cb = Cvs[j][list(struct.y_rows)]
                    CAQBY = Cb @ (Avs[j] @ Q + Bvs[j] @ Y)
                    CAd = Cb @ Advs[j]
                    top = Z - CAd @ W @ CAd.T if not _zero(CAd) else Z
                    cons.append(_psd(cp.bmat([[top, CAQBY], [CAQBY.T, Q]])))
                cons.append(cp.diag(Z) <= yb2)
            else:
                y_inv = cp.Parameter(pb, nonneg=True, name="y_inv")
                self.y_inv = y_inv
                cons += output_bound_lmis(struct, (Avs, Bvs, Advs, Cvs), rows, cp.diag(y_inv),
                                          Q, Y, W, Z)
        if struct.nested:
            Qp = cp.Parameter((nz, nz), name="Q_prev")
            self.Q_prev = Qp
            cons.append(_psd(Qp - Q))
        self.problem = cp.Problem(cp.Minimize(g), cons)
        if not self.problem.is_dcp(dpp=True):
            raise DesignError(f"the LMI problem of vertex set '{vs.name}' is not DPP; it would "
                              "be recompiled at every step")
        self.n_solves = 0
        # expected (scaled) gamma: om^2 = 1/gamma_hint; the last solution's gamma after each
        # solve, so the cost rows stay O(1) as gamma moves with the operating point
        self.gamma_hint = 1.0
        self.last_scaled_gamma = float("nan")
        self._direct: ClarabelDirect | None = None

    # -- variables -------------------------------------------------------------------

    def _plain(self, name: str, shape: tuple[int, ...]) -> cp.Variable:
        v = cp.Variable(shape, name=name)
        self.variables[name] = (v, shape, None)
        return v

    def _sym(self, name: str, k: int) -> cp.Expression:
        E = _sym_basis(k)
        v = cp.Variable(E.shape[1], name=name)
        self.variables[name] = (v, (k, k), E)
        return cp.reshape(E @ v, (k, k), order="F")

    def variable_value(self, name: str) -> np.ndarray | None:
        """Value of a (symmetric) matrix variable after a cvxpy solve."""
        v, shape, E = self.variables[name]
        if v.value is None:
            return None
        val = np.asarray(v.value, float)
        return (E @ val).reshape(shape, order="F") if E is not None else val.reshape(shape)

    # -- data --------------------------------------------------------------------------

    def param_values(self, data: LMIData) -> dict[str, Any]:
        """Parameter values at `data` (model coordinates), in the solver's scaled coordinates.

        x' = x / d, G' = G / d, renormalised to unit norm by s (the LMIs are homogeneous: Q, Y,
        W, gamma scale by s^2, X, Z, T do not, the inverse bounds by s). Keyed by parameter
        name; also records s (and the scaled inverse output bounds) for `to_solution`.
        """
        d = self.d
        x = np.asarray(data.x, float).reshape(-1) / d
        G = None if self.G is None else np.asarray(data.G, float) / d[:, None]
        s = math.sqrt(float(x @ x) + (0.0 if G is None else float(np.sum(G * G))))
        s = s if s > 0 and math.isfinite(s) else 1.0
        self._s = s
        h = float(self.gamma_hint)
        h = h if (math.isfinite(h) and h > 0) else 1.0
        vals: dict[str, Any] = {"x": (x / s).reshape(-1, 1), "om": 1.0 / math.sqrt(h)}
        if self.u_inv is not None:
            vals["u_inv"] = np.asarray(data.u_inv, float) * s
        if self.y_inv is not None:
            vals["y_inv"] = np.asarray(data.y_inv, float) * s
        if self.y_bound2 is not None:
            self._y_inv_s = np.asarray(data.y_inv, float) * s
            with np.errstate(divide="ignore"):
                vals["y_bound2"] = (1.0 - MARGIN) * np.minimum(1.0 / self._y_inv_s ** 2,
                                                               Y_BOUND2_CAP)
        if self.G is not None:
            vals["G"] = G / s
        if self.Q_prev is not None:
            vals["Q_prev"] = np.asarray(data.Q_prev, float) / np.outer(d, d) / s ** 2
        self._om = vals["om"]
        return vals

    def set_data(self, data: LMIData) -> None:
        """Set the cvxpy Parameters from `data` (see param_values)."""
        by_name = {p.name(): p for p in self.problem.parameters()}
        for name, val in self.param_values(data).items():
            by_name[name].value = val

    def to_solution(self, get) -> LMISolution | None:
        """The solution in model coordinates (undoing d, s and om)."""
        Q, Y, gt = get("Q"), get("Y"), get("gt")
        if Q is None or Y is None or gt is None:
            return None
        d, s2 = self.d, self._s ** 2
        om2 = float(self._om) ** 2
        self.last_scaled_gamma = float(np.asarray(gt).reshape(-1)[0]) / om2
        W = get("W") if "W" in self.variables else None
        dd = self._dd
        return LMISolution(s2 * Q * dd, s2 * Y * d[None, :],
                           s2 * self.last_scaled_gamma,
                           get("X") if "X" in self.variables else None,
                           self._z_value(get),
                           None if W is None else s2 * W * dd,
                           get("T") if "T" in self.variables else None)

    def _z_value(self, get) -> np.ndarray | None:
        """The normalised Z~ (diag <= 1 is the bound) that the certificate checks."""
        if "Z" not in self.variables:
            return None
        Z = get("Z")
        if Z is None or not self._z_unnormalized:
            return Z
        return Z * np.outer(self._y_inv_s, self._y_inv_s)

    # -- solving -----------------------------------------------------------------------

    @staticmethod
    def backend_for(solver: str, backend: str = "auto") -> str:
        """The backend a solve with `solver` uses: direct where the solver's record has it."""
        return sdp_backend(solver).route(backend)

    def direct(self) -> ClarabelDirect:
        """The direct route's Clarabel data, built on first use."""
        if self._direct is None:
            self._direct = ClarabelDirect(self)
        return self._direct

    @property
    def direct_built(self) -> ClarabelDirect | None:
        """The direct route's Clarabel data if a solve has built them, else None."""
        return self._direct

    def solve(self, data: LMIData, solver: str, time_limit_s: float | None = None,
              options: dict | None = None, warm_start: bool = True,
              backend: str = "auto") -> SolveOutcome:
        """Solve at `data`; failure is an outcome (status 'solver_error'), never an exception.

        Both backends go through `self.problem.solve` (the direct one as a registered cvxpy
        solve method), so there is one entry point to observe or replace.
        """
        rec = sdp_backend(solver)
        which = rec.route(backend)
        opts = dict(options or {})
        key = rec.time_limit_option
        if time_limit_s is not None and key:
            opts[key] = float(time_limit_s)
        t0 = time.perf_counter()
        if which == "direct":
            out = solve_direct(self, data, opts, t0, rec)
        else:
            out = solve_cvxpy(self, data, rec, opts, warm_start, t0)
        self.n_solves += 1
        g = getattr(self, "last_scaled_gamma", float("nan"))
        if out.solution is not None and np.isfinite(g) and g > 0:
            self.gamma_hint = g
        return out


def settle_gc() -> None:
    """Collect once, then move every live object out of the collector's reach (gc.freeze).

    Building the cvxpy problems leaves ~10^5 long-lived Python objects; a full (generation 2)
    collection traverses all of them and, when it fires inside a control step, costs that
    step 35-50 ms (measured on the pendulum: p99 step 87 ms with, 56 ms without). Called at
    the end of a controller's construction (design time), so the steps only pay for the few
    objects they create themselves.
    """
    gc.collect()
    gc.freeze()


__all__ = ["BACKENDS", "KothareProblem", "output_bound_lmis", "output_rows_unique",
           "settle_gc", "state_scaling"]
