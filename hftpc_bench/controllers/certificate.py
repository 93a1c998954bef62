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
    return 0.5 * (M + np.swapaxes(M, -1, -2))


def _rel_min_eig(M: np.ndarray, scale: float | None = None) -> float:
    ev = np.linalg.eigvalsh(_sym(M))
    if scale is None:
        scale = float(np.max(np.abs(ev)))
    if not np.isfinite(scale) or not np.all(np.isfinite(ev)):
        return -np.inf
    return float(ev[0] / scale) if scale > 0 else 0.0


def _sym_norm(M: np.ndarray) -> float:
    """Spectral norm of the symmetric part (largest |eigenvalue|)."""
    ev = np.linalg.eigvalsh(_sym(M))
    return float(np.max(np.abs(ev))) if ev.size else 0.0


def _vertex_blocks(struct: LMIStructure, sol: LMISolution) -> np.ndarray:
    """(L, k, k) stack of the textbook vertex LMIs of formulations.md 2 / 4(b), filled by slices."""
    vs = struct.vset
    Q, Y, g = sol.Q, sol.Y, float(sol.gamma)
    Wh, Rh = struct.Wh, struct.Rh
    nz, m, r, L = vs.nz, vs.m, Wh.shape[0], vs.size
    A = np.asarray(vs.A)
    B = np.asarray(vs.B)
    Phi = A @ Q + B @ Y  # (L, nz, nz)
    QW, YR = Q @ Wh.T, Y.T @ Rh.T
    n = nz
    if struct.lk:
        W = sol.W
        Ad = np.asarray(vs.Ad)
        k = 3 * n + r + m + n
        M = np.zeros((L, k, k))
        i1, i2, i3, i4, i5 = n, 2 * n, 3 * n, 3 * n + r, 3 * n + r + m
        M[:, :i1, :i1] = Q
        M[:, :i1, i2:i3] = np.swapaxes(Phi, 1, 2)
        M[:, :i1, i3:i4] = QW
        M[:, :i1, i4:i5] = YR
        M[:, :i1, i5:] = Q
        M[:, i1:i2, i1:i2] = W
        M[:, i1:i2, i2:i3] = W @ np.swapaxes(Ad, 1, 2)
        M[:, i2:i3, :i1] = Phi
        M[:, i2:i3, i1:i2] = Ad @ W
        M[:, i2:i3, i2:i3] = Q
        M[:, i3:i4, :i1] = QW.T
        M[:, i3:i4, i3:i4] = g * np.eye(r)
        M[:, i4:i5, :i1] = YR.T
        M[:, i4:i5, i4:i5] = g * np.eye(m)
        M[:, i5:, :i1] = Q
        M[:, i5:, i5:] = W / vs.dbar
        return M
    k = 2 * n + r + m
    M = np.zeros((L, k, k))
    M[:, :n, :n] = Q
    M[:, :n, n:2 * n] = np.swapaxes(Phi, 1, 2)
    M[:, :n, 2 * n:2 * n + r] = QW
    M[:, :n, 2 * n + r:] = YR
    M[:, n:2 * n, :n] = Phi
    M[:, n:2 * n, n:2 * n] = Q
    M[:, 2 * n:2 * n + r, :n] = QW.T
    M[:, 2 * n:2 * n + r, 2 * n:2 * n + r] = g * np.eye(r)
    M[:, 2 * n + r:, :n] = YR.T
    M[:, 2 * n + r:, 2 * n + r:] = g * np.eye(m)
    return M


def _output_blocks(struct: LMIStructure, sol: LMISolution, data: LMIData) -> np.ndarray:
    vs = struct.vset
    Q, Y, Z = sol.Q, sol.Y, sol.Z
    nz, L = vs.nz, vs.size
    rows = list(struct.y_rows)
    yi = np.asarray(data.y_inv, float)[:, None]
    Cb = yi[None] * np.asarray(vs.C)[:, rows, :]  # (L, pb, nz)
    CAQBY = Cb @ (np.asarray(vs.A) @ Q + np.asarray(vs.B) @ Y)
    pb = len(rows)
    if struct.lk:
        W = sol.W
        CAdW = Cb @ np.asarray(vs.Ad) @ W
        k = pb + 2 * nz
        M = np.zeros((L, k, k))
        M[:, :pb, :pb] = Z
        M[:, :pb, pb:pb + nz] = CAQBY
        M[:, :pb, pb + nz:] = CAdW
        M[:, pb:pb + nz, :pb] = np.swapaxes(CAQBY, 1, 2)
        M[:, pb:pb + nz, pb:pb + nz] = Q
        M[:, pb + nz:, :pb] = np.swapaxes(CAdW, 1, 2)
        M[:, pb + nz:, pb + nz:] = W
        return M
    k = pb + nz
    M = np.zeros((L, k, k))
    M[:, :pb, :pb] = Z
    M[:, :pb, pb:] = CAQBY
    M[:, pb:, :pb] = np.swapaxes(CAQBY, 1, 2)
    M[:, pb:, pb:] = Q
    return M


def _block_groups(struct: LMIStructure, sol: LMISolution, data: LMIData
                  ) -> list[tuple[list[str], np.ndarray, float | None]]:
    """The blocks as groups (names, (g, k, k) stack, scale): vertex and output blocks stacked."""
    vs = struct.vset
    Q = sol.Q
    nz = vs.nz
    x = np.asarray(data.x, float).reshape(nz)
    groups: list[tuple[list[str], np.ndarray, float | None]] = []

    def add(name: str, M: np.ndarray, *terms: np.ndarray) -> None:
        scale = float(sum(_sym_norm(t) for t in terms)) if terms else None
        groups.append(([name], M[None], scale))

    def framed(corner: float) -> np.ndarray:
        M = np.empty((nz + 1, nz + 1))
        M[0, 0] = corner
        M[0, 1:] = x
        M[1:, 0] = x
        M[1:, 1:] = Q
        return M

    if struct.lk:
        W, T, G = sol.W, sol.T, data.G
        if W is None or T is None or G is None:
            raise ValueError("an LK solution needs W, T and the history factor G")
        add("initial", framed(1.0 - float(np.trace(T))))
        dm = T.shape[0]
        H = np.empty((dm + nz, dm + nz))
        H[:dm, :dm], H[:dm, dm:], H[dm:, :dm], H[dm:, dm:] = T, G.T, G, W
        add("history", H)
        cap = struct.lk_w_cap * vs.dbar * Q
        add("lk_cap", cap - W, cap, W)
    else:
        add("initial", framed(1.0))
    groups.append(([f"vertex {j}" for j in range(vs.size)], _vertex_blocks(struct, sol), None))
    if struct.u_rows:
        X = sol.X
        if X is None:
            raise ValueError("a solution with input bounds needs X")
        DY = np.asarray(data.u_inv, float)[:, None] * sol.Y[list(struct.u_rows)]
        mb = X.shape[0]
        M = np.empty((mb + nz, mb + nz))
        M[:mb, :mb], M[:mb, mb:], M[mb:, :mb], M[mb:, mb:] = X, DY, DY.T, Q
        add("input", M)
    if struct.y_rows:
        if sol.Z is None:
            raise ValueError("a solution with output bounds needs Z")
        groups.append(([f"output {j}" for j in range(vs.size)],
                       _output_blocks(struct, sol, data), None))
    if struct.nested:
        if data.Q_prev is None:
            raise ValueError("a nested problem needs Q_prev")
        add("nested", data.Q_prev - Q, data.Q_prev, Q)
    return groups


def lmi_blocks(struct: LMIStructure, sol: LMISolution, data: LMIData
               ) -> list[tuple[str, np.ndarray, float | None]]:
    """Every matrix inequality block at `sol` (each must be >= 0), with its reference scale.

    The scale (None) is the block's own norm, except for a difference of two terms: when
    such a constraint is active the block is ~0 and its own norm says nothing, so the sum
    of the terms' norms is used. Vertex and output blocks are the textbook ones
    (formulations.md 2 and 4(b)), whatever form the solver was given.
    """
    return [(name, M, scale) for names, stack, scale in _block_groups(struct, sol, data)
            for name, M in zip(names, stack, strict=True)]


def _min_rel_eigs(groups: list[tuple[list[str], np.ndarray, float | None]]
                  ) -> tuple[np.ndarray, list[str]]:
    """(relative smallest eigenvalue of every block, names), in one eigvalsh call.

    The blocks are stacked into one (N, k, k) array; a smaller block is padded on the
    diagonal with its mean eigenvalue trace/k_i, which lies between its smallest and largest
    eigenvalue, so both (and hence the relative smallest eigenvalue) are exactly unchanged.
    Blocks with a non-finite entry get -inf.
    """
    N = 0
    k = 0
    for _, st, _ in groups:
        N += st.shape[0]
        k = max(k, st.shape[1])
    stack = np.zeros((N, k, k))
    scales = np.full(N, np.nan)
    names: list[str] = []
    i = 0
    for nm, st, scale in groups:
        g, ki = st.shape[0], st.shape[1]
        stack[i:i + g, :ki, :ki] = st
        if ki < k:
            pad = np.arange(ki, k)
            stack[i:i + g, pad, pad] = (np.einsum("ijj->i", st) / ki)[:, None]
        if scale is not None:
            scales[i:i + g] = scale
        names += nm
        i += g
    stack += np.swapaxes(stack, 1, 2)
    stack *= 0.5
    finite = np.isfinite(stack).all(axis=(1, 2))
    if finite.all():
        ev = np.linalg.eigvalsh(stack)
    else:
        ev = np.full((N, k), -np.inf)
        if finite.any():
            ev[finite] = np.linalg.eigvalsh(stack[finite])
    lo = ev[:, 0]
    sc = np.where(np.isnan(scales), np.max(np.abs(ev), axis=1), scales)
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(sc > 0, lo / np.where(sc > 0, sc, 1.0), 0.0)
    rel[~(np.isfinite(lo) & np.isfinite(sc))] = -np.inf
    return rel, names


def closed_loop_radii(vs: VertexSet, F: np.ndarray) -> tuple[float, ...]:
    """Spectral radius of each vertex's closed loop (for LK: worst over the delay range)."""
    Acl = np.asarray(vs.A) + np.asarray(vs.B) @ F  # (L, nz, nz)
    if vs.method != "lk":
        return tuple(float(r) for r in np.max(np.abs(np.linalg.eigvals(Acl)), axis=1))
    # the closed loop on z = [x_k; ...; x_{k-d_max}] (systems.delay_augment) for every vertex
    # and delay value, built as one stack
    n, dm, L = Acl.shape[1], vs.d_max, vs.size
    delays = range(vs.d_min, vs.d_max + 1)
    N = n * (dm + 1)
    Ad = np.asarray(vs.Ad)
    stack = np.zeros((len(delays), L, N, N))
    for i in range(1, dm + 1):
        stack[:, :, i * n:(i + 1) * n, (i - 1) * n:i * n] = np.eye(n)
    for t, d in enumerate(delays):
        stack[t, :, :n, :n] = Acl
        stack[t, :, :n, d * n:(d + 1) * n] += Ad
    rho = np.max(np.abs(np.linalg.eigvals(stack.reshape(-1, N, N))), axis=1)
    return tuple(float(r) for r in rho.reshape(len(delays), L).max(axis=0))


def certify(struct: LMIStructure, sol: LMISolution, data: LMIData,
            tol: float = 1e-6, radii: bool | str = True) -> Certificate:
    """Check `sol` against every block and bound of `struct` at `data` (pure numpy).

    radii: compute the closed-loop spectral radii (information, not part of the proof):
    True, False, or "rejected" (only when the check fails, to report the rejected gain).
    """
    if not np.isfinite(sol.gamma):
        return Certificate(False, -np.inf, "values", -np.inf, False, np.inf, (),
                           "non-finite values")
    try:
        groups = _block_groups(struct, sol, data)
    except ValueError as exc:
        return Certificate(False, -np.inf, "structure", -np.inf, False, np.inf, (), str(exc))
    # Q itself rides along (its smallest eigenvalue, absolute); every variable appears in
    # some block, so a non-finite value anywhere shows as -inf
    groups.append((["Q"], sol.Q[None], 1.0))
    rel, names = _min_rel_eigs(groups)
    q_min = float(rel[-1])
    if not np.isfinite(q_min):
        return Certificate(False, -np.inf, "values", -np.inf, False, np.inf, (),
                           "non-finite values")
    j = int(np.argmin(rel[:-1]))
    min_rel, worst = float(rel[j]), names[j]
    viol = 0.0
    if struct.u_rows and sol.X is not None:
        viol = max(viol, float(np.max(np.diag(sol.X) - 1.0)))
    if struct.y_rows and sol.Z is not None:
        viol = max(viol, float(np.max(np.diag(sol.Z) - 1.0)))
    bounds_ok = viol <= tol
    q_ok = q_min > 0.0
    ok = bool(min_rel >= -tol and q_ok and bounds_ok)
    rho: tuple[float, ...] = ()
    if q_ok and (radii is True or (radii == "rejected" and not ok)):
        try:
            rho = closed_loop_radii(struct.vset, sol.F)
        except np.linalg.LinAlgError:
            rho = ()
    reason = "" if ok else "; ".join(
        s for s, bad in ((f"block '{worst}' has relative eigenvalue {min_rel:.3g}",
                          min_rel < -tol),
                         (f"Q is not positive definite (min eigenvalue {q_min:.3g})", not q_ok),
                         (f"bounds exceeded by {viol:.3g} (relative)", not bounds_ok)) if bad)
    return Certificate(ok, float(min_rel), worst, q_min, bounds_ok, viol, rho, reason)


__all__ = ["Certificate", "LMIData", "LMISolution", "LMIStructure", "certify",
           "closed_loop_radii", "lmi_blocks"]
