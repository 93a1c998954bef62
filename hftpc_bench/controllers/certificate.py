"""Numpy check of a returned LMI solution: a solver's "optimal" is not proof.

formulations.md section 2: after every solve, every LMI block is rebuilt from the returned
numbers, symmetrized, and its smallest eigenvalue is taken relative to the block's norm. A
gain is certified only if every block passes (relative eigenvalue >= -tol), Q is positive
definite and the input/output bound inequalities hold. The closed-loop spectral radius per
vertex is computed for the report only: it is not part of the proof.

The same `LMIStructure` describes the problem to the cvxpy builder (lmi_minmax.py) and to this
check, so both see the same blocks; the blocks here are written out again in numpy on purpose.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..systems import delay_augment
from .polytope import VertexSet


@dataclass(frozen=True)
class LMIStructure:
    """What defines one min-max LMI problem apart from the per-step data.

    Wh: (r, nz) factor with Wh' Wh = state weight on the LMI's state; Rh: (m, m) with
    Rh' Rh = R; u_rows / y_rows: indices of the bounded inputs / outputs; nested: an extra
    Q <= Q_prev constraint (offline ellipsoid tables); lk_w_cap: the LK problem's
    W <= lk_w_cap * dbar * Q, which keeps its optimum attained when Ad is rank-deficient.
    """

    vset: VertexSet
    Wh: np.ndarray
    Rh: np.ndarray
    u_rows: tuple[int, ...] = ()
    y_rows: tuple[int, ...] = ()
    nested: bool = False
    lk_w_cap: float = 100.0

    @property
    def lk(self) -> bool:
        return self.vset.method == "lk"


@dataclass
class LMISolution:
    """Values returned by a solve, in the (scaled) coordinates the problem was solved in.

    X and Z are the bound-normalised X~ = D X D, Z~ (see LMIData); diag <= 1 is the bound.
    """

    Q: np.ndarray
    Y: np.ndarray
    gamma: float
    X: np.ndarray | None = None
    Z: np.ndarray | None = None
    W: np.ndarray | None = None
    T: np.ndarray | None = None

    @property
    def F(self) -> np.ndarray:
        """F = Y Q^-1 (solved, not inverted)."""
        return np.linalg.solve(self.Q, self.Y.T).T


@dataclass(frozen=True)
class LMIData:
    """The per-step data: scaled state, inverse scaled bounds, LK history factor, Q_prev.

    The bounds enter as 1/u_max: Kothare's [X Y; Y' Q] >= 0, X_hh <= u_max^2 is used in the
    congruent form [X~ D Y; Y'D Q] >= 0, X~_hh <= 1 with D = diag(1/u_max), so that a loose
    bound (u_max/||x|| large near the target) does not put huge numbers into the problem.
    """

    x: np.ndarray  # (nz,)
    u_inv: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (len(u_rows),) 1/u_max
    y_inv: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (len(y_rows),) 1/y_max
    G: np.ndarray | None = None  # (n, d_max): columns sqrt(n_j) x(k-j), LK only
    Q_prev: np.ndarray | None = None  # nested tables only


@dataclass(frozen=True)
class Certificate:
    certified: bool
    min_eig_rel: float  # min over blocks of lambda_min / ||block||
    worst_block: str
    q_min_eig: float
    bounds_ok: bool
    bound_violation_rel: float  # max excess of diag(X~), diag(Z~) over 1 (relative to bound^2)
    spectral_radius: tuple[float, ...]  # closed loop per vertex (info only)
    reason: str = ""

    @property
    def spectral_radius_max(self) -> float:
        return max(self.spectral_radius) if self.spectral_radius else float("nan")


def _sym(M: np.ndarray) -> np.ndarray:
    return 0.5 * (M + M.T)


def _rel_min_eig(M: np.ndarray, scale: float | None = None) -> float:
    ev = np.linalg.eigvalsh(_sym(M))
    if scale is None:
        scale = float(np.max(np.abs(ev)))
    if not np.isfinite(scale) or not np.all(np.isfinite(ev)):
        return -np.inf
    return float(ev[0] / scale) if scale > 0 else 0.0


def lmi_blocks(struct: LMIStructure, sol: LMISolution, data: LMIData
               ) -> list[tuple[str, np.ndarray, float | None]]:
    """Every matrix inequality block at `sol` (each must be >= 0), with its reference scale.

    The scale (None) is the block's own norm, except for a difference of two terms: when
    such a constraint is active the block is ~0 and its own norm says nothing, so the sum
    of the terms' norms is used.
    """
    vs = struct.vset
    Q, Y, g = sol.Q, sol.Y, float(sol.gamma)
    Wh, Rh = struct.Wh, struct.Rh
    nz, m, r = vs.nz, vs.m, Wh.shape[0]
    x = np.asarray(data.x, float).reshape(nz, 1)
    blocks: list[tuple[str, np.ndarray, float | None]] = []

    def add(name: str, M: np.ndarray, *terms: np.ndarray) -> None:
        scale = float(sum(np.linalg.norm(_sym(t), 2) for t in terms)) if terms else None
        blocks.append((name, M, scale))

    if struct.lk:
        W, T, G = sol.W, sol.T, data.G
        if W is None or T is None or G is None:
            raise ValueError("an LK solution needs W, T and the history factor G")
        add("initial", np.block([[np.array([[1.0 - np.trace(T)]]), x.T], [x, Q]]))
        add("history", np.block([[T, G.T], [G, W]]))
        cap = struct.lk_w_cap * vs.dbar * Q
        add("lk_cap", cap - W, cap, W)
    else:
        add("initial", np.block([[np.ones((1, 1)), x.T], [x, Q]]))
    Z0 = np.zeros
    for j in range(vs.size):
        A, B, Ad = vs.A[j], vs.B[j], vs.Ad[j]
        AQBY = A @ Q + B @ Y
        if struct.lk:
            n = nz
            M = np.block([
                [Q, Z0((n, n)), AQBY.T, Q @ Wh.T, Y.T @ Rh.T, Q],
                [Z0((n, n)), W, W @ Ad.T, Z0((n, r)), Z0((n, m)), Z0((n, n))],
                [AQBY, Ad @ W, Q, Z0((n, r)), Z0((n, m)), Z0((n, n))],
                [Wh @ Q, Z0((r, n)), Z0((r, n)), g * np.eye(r), Z0((r, m)), Z0((r, n))],
                [Rh @ Y, Z0((m, n)), Z0((m, n)), Z0((m, r)), g * np.eye(m), Z0((m, n))],
                [Q, Z0((n, n)), Z0((n, n)), Z0((n, r)), Z0((n, m)), W / vs.dbar],
            ])
        else:
            M = np.block([
                [Q, AQBY.T, Q @ Wh.T, Y.T @ Rh.T],
                [AQBY, Q, Z0((nz, r)), Z0((nz, m))],
                [Wh @ Q, Z0((r, nz)), g * np.eye(r), Z0((r, m))],
                [Rh @ Y, Z0((m, nz)), Z0((m, r)), g * np.eye(m)],
            ])
        add(f"vertex {j}", M)
    if struct.u_rows:
        X = sol.X
        if X is None:
            raise ValueError("a solution with input bounds needs X")
        DY = np.asarray(data.u_inv, float)[:, None] * Y[list(struct.u_rows)]
        add("input", np.block([[X, DY], [DY.T, Q]]))
    if struct.y_rows:
        Z = sol.Z
        if Z is None:
            raise ValueError("a solution with output bounds needs Z")
        for j in range(vs.size):
            Cb = np.asarray(data.y_inv, float)[:, None] * vs.C[j][list(struct.y_rows)]
            CAQBY = Cb @ (vs.A[j] @ Q + vs.B[j] @ Y)
            if struct.lk:
                W = sol.W
                CAdW = Cb @ vs.Ad[j] @ W
                M = np.block([[Z, CAQBY, CAdW], [CAQBY.T, Q, Z0((nz, nz))],
                              [CAdW.T, Z0((nz, nz)), W]])
            else:
                M = np.block([[Z, CAQBY], [CAQBY.T, Q]])
            add(f"output {j}", M)
    if struct.nested:
        if data.Q_prev is None:
            raise ValueError("a nested problem needs Q_prev")
        add("nested", data.Q_prev - Q, data.Q_prev, Q)
    return blocks


def closed_loop_radii(vs: VertexSet, F: np.ndarray) -> tuple[float, ...]:
    """Spectral radius of each vertex's closed loop (for LK: worst over the delay range)."""
    out = []
    for j in range(vs.size):
        Acl = vs.A[j] + vs.B[j] @ F
        if vs.method == "lk":
            rho = 0.0
            zeros = np.zeros((Acl.shape[0], 1))
            for d in range(vs.d_min, vs.d_max + 1):
                Ab, _ = delay_augment(Acl, vs.Ad[j], zeros, d, vs.d_max)
                rho = max(rho, float(np.max(np.abs(np.linalg.eigvals(Ab)))))
        else:
            rho = float(np.max(np.abs(np.linalg.eigvals(Acl))))
        out.append(rho)
    return tuple(out)


def certify(struct: LMIStructure, sol: LMISolution, data: LMIData,
            tol: float = 1e-6) -> Certificate:
    """Check `sol` against every block and bound of `struct` at `data` (pure numpy)."""
    arrays = [sol.Q, sol.Y] + [a for a in (sol.X, sol.Z, sol.W, sol.T) if a is not None]
    if not np.isfinite(sol.gamma) or not all(np.all(np.isfinite(a)) for a in arrays):
        return Certificate(False, -np.inf, "values", -np.inf, False, np.inf, (),
                           "non-finite values")
    q_min = float(np.linalg.eigvalsh(_sym(sol.Q))[0])
    try:
        blocks = lmi_blocks(struct, sol, data)
    except ValueError as exc:
        return Certificate(False, -np.inf, "structure", q_min, False, np.inf, (), str(exc))
    rel = [(_rel_min_eig(M, scale), name) for name, M, scale in blocks]
    min_rel, worst = min(rel)
    viol = 0.0
    if struct.u_rows and sol.X is not None:
        viol = max(viol, float(np.max(np.diag(sol.X) - 1.0)))
    if struct.y_rows and sol.Z is not None:
        viol = max(viol, float(np.max(np.diag(sol.Z) - 1.0)))
    bounds_ok = viol <= tol
    q_ok = q_min > 0.0
    try:
        radii = closed_loop_radii(struct.vset, sol.F) if q_ok else ()
    except np.linalg.LinAlgError:
        radii = ()
    ok = bool(min_rel >= -tol and q_ok and bounds_ok)
    reason = "" if ok else "; ".join(
        s for s, bad in ((f"block '{worst}' has relative eigenvalue {min_rel:.3g}",
                          min_rel < -tol),
                         (f"Q is not positive definite (min eigenvalue {q_min:.3g})", not q_ok),
                         (f"bounds exceeded by {viol:.3g} (relative)", not bounds_ok)) if bad)
    return Certificate(ok, float(min_rel), worst, q_min, bounds_ok, viol, radii, reason)


__all__ = ["Certificate", "LMIData", "LMISolution", "LMIStructure", "certify",
           "closed_loop_radii", "lmi_blocks"]
