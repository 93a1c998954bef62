"""Numpy check of a returned LMI solution: a solver's "optimal" is not proof.

docs/formulations.md section 2: after every solve, every LMI block is rebuilt from the returned
numbers, symmetrized, and its smallest eigenvalue is taken relative to the block's norm. A
gain is certified only if every block passes (relative eigenvalue >= -tol), Q is positive
definite, the input/output bounds hold over the ellipsoid the matrices certify, some gamma
certifies the vertex blocks (certified_bound.py: the gamma reported is that one, never the
solver's variable) and every vertex closed loop has spectral radius < 1.

The blocks are those of textbook_blocks.py (the readable reference), filled into one stack
laid out by `CertifyPlan` (lmi_records.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hftpc_bench.backends.sdp import CLARABEL_SCALED_TOL
from hftpc_bench.controllers.hftpc.certified_bound import certified_bound
from hftpc_bench.controllers.hftpc.lmi_records import (
    CertifyPlan,
    LMIData,
    LMISolution,
    LMIStructure,
)
from hftpc_bench.controllers.hftpc.polytope import VertexSet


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
    # min over blocks of lambda_min after the congruence that brings Q, W and gamma I to the
    # identity (`_scaled_min_eigs`): the figure the check is made on
    min_eig_scaled: float = float("nan")
    # the smallest cost bound the returned matrices certify (certified_bound.py), in the
    # problem's units: what a table reports, never the solver's own gamma variable
    gamma_certified: float = float("nan")
    ellipsoid: float = float("nan")  # x'Q^-1 x (+ tr G'W^-1 G), <= 1 on a certified point

    @property
    def spectral_radius_max(self) -> float:
        return max(self.spectral_radius) if self.spectral_radius else float("nan")


def sym_part(M: np.ndarray) -> np.ndarray:
    """The symmetric part of a matrix (or of a stack of them)."""
    return 0.5 * (M + np.swapaxes(M, -1, -2))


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



_ONE = np.ones(1)


def _fill(p: CertifyPlan, sol: LMISolution, data: LMIData) -> np.ndarray:
    """The (N, k, k) stack of every block of `textbook_blocks.lmi_blocks` (same entries), padded."""
    Q, Y = sol.Q, sol.Y
    Phi = p.A @ Q + p.B @ Y  # (L, nz, nz)
    g = np.array([float(sol.gamma)])
    parts: list = [g, g, np.asarray(data.x, float), Q, Phi, Q @ p.WhT, Y.T @ p.RhT]
    AdW = None
    if p.lk:
        W, T, G = sol.W, sol.T, data.G
        if W is None or T is None or G is None:
            raise ValueError("an LK solution needs W, T and the history factor G")
        parts[0] = np.array([1.0 - float(np.trace(T))])
        AdW = p.Ad @ W
        parts += [W, AdW, T, G, p.cap * Q - W, W / p.dbar]
    else:
        parts[0] = _ONE
    if p.u_index.size:
        if sol.X is None:
            raise ValueError("a solution with input bounds needs X")
        parts += [sol.X, np.asarray(data.u_inv, float)[:, None] * Y[p.u_index]]
    if p.y_index.size:
        if sol.Z is None:
            raise ValueError("a solution with output bounds needs Z")
        Cb = np.asarray(data.y_inv, float)[None, :, None] * p.Cy  # (L, pb, nz)
        parts += [sol.Z, Cb @ Phi]
        if p.lk:
            parts.append(Cb @ AdW)
    if p.nested:
        if data.Q_prev is None:
            raise ValueError("a nested problem needs Q_prev")
        parts += [data.Q_prev - Q, data.Q_prev]
    vec = np.concatenate(parts, axis=None)
    if vec.size != p.vec_size:
        raise ValueError("the solution's shapes do not match the problem structure")
    k = p.k
    S = np.zeros(p.N * k * k)
    S[p.dst] = vec[p.src]  # every block, and the padding of the smaller ones
    S = S.reshape(p.N, k, k)
    S += np.swapaxes(S, 1, 2)
    S *= 0.5
    return S


def _scales(p: CertifyPlan, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Each row's reference scale: its norm max(-lo, hi) = max |eigenvalue|, except for a
    difference of two terms (the sum of the terms' norms) and Q (1: absolute)."""
    sc = np.maximum(-lo, hi)
    if p.i_cap >= 0:
        sc[p.i_cap] = p.cap * sc[p.i_Q] + sc[p.i_W]
    if p.i_nested >= 0:
        sc[p.i_nested] = sc[p.i_Qp] + sc[p.i_Q]
    sc[p.i_Q] = 1.0
    return sc


def _relative_min_eigs(p: CertifyPlan, S: np.ndarray) -> np.ndarray:
    """Relative smallest eigenvalue of every row (scale: the block's norm, or for a
    difference of two terms the sum of their norms, as in `textbook_blocks.lmi_blocks`);
    -inf for a row with a non-finite entry."""
    if np.isfinite(S.sum()):  # a NaN or an infinity anywhere makes the sum non-finite
        ev = np.linalg.eigvalsh(S)
        lo = ev[:, 0]
        sc = _scales(p, lo, ev[:, -1])
        return lo / np.where(sc > 0, sc, 1.0)  # sc = 0: a zero block, lo = 0 too
    ev = np.full((p.N, p.k), -np.inf)
    finite = np.isfinite(S).all(axis=(1, 2))
    if finite.any():
        ev[finite] = np.linalg.eigvalsh(S[finite])
    lo = ev[:, 0]
    with np.errstate(invalid="ignore"):
        sc = _scales(p, lo, ev[:, -1])
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(sc > 0, lo / np.where(sc > 0, sc, 1.0), 0.0)
    rel[~(np.isfinite(lo) & np.isfinite(sc))] = -np.inf
    return rel


def _inv_chol(M: np.ndarray) -> np.ndarray | None:
    """L^-1 with M = L L' (None if M is not numerically positive definite)."""
    try:
        L = np.linalg.cholesky(sym_part(M))
    except np.linalg.LinAlgError:
        return None
    return np.linalg.inv(L)


def _scaled_min_eigs(p: CertifyPlan, S: np.ndarray, sol: LMISolution) -> np.ndarray | None:
    """Smallest eigenvalue of every checked block in the scale of the unknowns.

    Each block M is replaced by D M D' with D block-diagonal: L_Q^-1 on its Q-sized
    diagonal blocks (Q = L_Q L_Q'), L_W^-1 on W, gamma^-1/2 on gamma I, the identity on
    the parts whose scale is 1 by construction (the corner 1, T, the bound-normalised X~
    and Z~). A congruence keeps the inertia, so D M D' >= 0 iff M >= 0; but its diagonal
    blocks are now the identity, so a violation hidden in a Q-sized part (Q ~ 1e-4) of a
    block whose norm is gamma (~ 1e2) is no longer divided by gamma: with the norm-relative
    figure alone, lambda_min = -4e-5 passed as -3e-7 (the Cuzzola spring-mass case). None
    when Q (or W) is not positive definite."""
    LQ = _inv_chol(sol.Q)
    if LQ is None:
        return None
    f: dict[str, np.ndarray] = {"LQ": LQ}
    if p.lk:
        LW = _inv_chol(sol.W)
        if LW is None:
            return None
        f["LW"], f["LWd"] = LW, math.sqrt(p.dbar) * LW
    g = float(sol.gamma)
    if not g > 0:
        return None
    gi = 1.0 / math.sqrt(g)
    k = p.k
    D = np.zeros((p.n_check, k, k))
    for b, parts in enumerate(p.congruence):
        for r0, size, kind in parts:
            blk = D[b, r0:r0 + size, r0:r0 + size]
            if kind == "g":
                blk[...] = gi * np.eye(size)
            elif kind == "I":
                blk[...] = np.eye(size)
            else:
                blk[...] = f[kind]
    T = D @ S[:p.n_check] @ np.swapaxes(D, 1, 2)
    for b, ki in enumerate(p.sizes[:p.n_check]):  # padding: a Rayleigh quotient (see CertifyPlan)
        if ki < k:
            d = np.arange(ki, k)
            T[b, d, d] = T[b, 0, 0]
    if not np.isfinite(T).all():
        return None
    return np.linalg.eigvalsh(0.5 * (T + np.swapaxes(T, 1, 2)))[:, 0]


#: default tolerance of the check in the scale of the unknowns (`_scaled_min_eigs`): the
#: figure calibrated on Clarabel (backends/sdp.py's CLARABEL_SCALED_TOL says how). A solve
#: is certified with its solver's own figure, its record's `certificate_scaled_tol`
#: (solve_attempts.py). It screens for solver trouble; it is NOT a bound on the reported
#: gamma: the reported gamma and the bounds come from certified_bound.py, which is exact.
SCALED_TOL = CLARABEL_SCALED_TOL


def certify(struct: LMIStructure, sol: LMISolution, data: LMIData,
            tol: float = 1e-6, radii: bool | str = True,
            scaled_tol: float = SCALED_TOL) -> Certificate:
    """Check `sol` against every block and bound of `struct` at `data` (pure numpy).

    radii: compute the closed-loop spectral radii (information, not part of the proof):
    True, False, or "rejected" (only when the check fails, to report the rejected gain).
    The blocks are those of `textbook_blocks.lmi_blocks`, filled into one stack
    (`CertifyPlan`). Two checks must both pass: each block's smallest eigenvalue relative to
    its norm (>= -tol), and the same block in the scale of the unknowns (`_scaled_min_eigs`,
    >= -scaled_tol), so that a gamma-sized block cannot hide a violation in a Q-sized part.
    """
    if not math.isfinite(sol.gamma):
        return Certificate(False, -np.inf, "values", -np.inf, False, np.inf, (),
                           "non-finite values")
    p = struct.certify_plan
    try:
        S = _fill(p, sol, data)
    except ValueError as exc:
        return Certificate(False, -np.inf, "structure", -np.inf, False, np.inf, (), str(exc))
    # every variable appears in some block, so a non-finite value anywhere shows as -inf
    rel = _relative_min_eigs(p, S)
    q_min = float(rel[p.i_Q])
    if not np.isfinite(q_min):
        return Certificate(False, -np.inf, "values", -np.inf, False, np.inf, (),
                           "non-finite values")
    j = int(rel[:p.n_check].argmin())
    min_rel, worst = float(rel[j]), p.names[j]
    scaled = _scaled_min_eigs(p, S, sol) if q_min > 0.0 else None
    if scaled is None:
        min_scaled = -np.inf
    else:
        js = int(scaled.argmin())
        min_scaled = float(scaled[js])
        if min_scaled < -scaled_tol and not min_rel < -tol:
            worst = p.names[js]
    viol = 0.0
    if p.u_index.size and sol.X is not None:
        viol = max(viol, float(sol.X.diagonal().max()) - 1.0)
    if p.y_index.size and sol.Z is not None:
        viol = max(viol, float(sol.Z.diagonal().max()) - 1.0)
    q_ok = q_min > 0.0
    cb = certified_bound(p, S, sol, data) if q_ok else None
    if cb is not None:
        viol = max(viol, cb.bound_excess)
    bounds_ok = viol <= tol
    gam_ok = cb is not None and math.isfinite(cb.gamma)
    ok = bool(min_rel >= -tol and min_scaled >= -scaled_tol and q_ok and bounds_ok and gam_ok)
    rho: tuple[float, ...] = ()
    # the method claims every vertex closed loop stable: a gain whose spectral radius is >= 1
    # at some vertex is rejected whatever the eigenvalue checks say (they imply rho < 1 in
    # exact arithmetic, not within a tolerance)
    if q_ok and (ok or radii is True or radii == "rejected"):
        try:
            rho = closed_loop_radii(struct.vset, sol.F)
        except np.linalg.LinAlgError:
            rho = (math.inf,)
    stable = bool(rho) and max(rho) < 1.0
    ok = ok and stable
    rho_max = max(rho) if rho else float("nan")
    if not (radii is True or (radii == "rejected" and not ok)):
        rho = ()
    g_cert = cb.gamma if cb is not None else math.inf
    ell = cb.ellipsoid if cb is not None else math.inf
    if ok:
        return Certificate(True, min_rel, worst, q_min, bounds_ok, viol, rho, "", min_scaled,
                           g_cert, ell)
    reason = "; ".join(
        s for s, bad in ((f"block '{worst}' has relative eigenvalue {min_rel:.3g}",
                          min_rel < -tol),
                         (f"block '{worst}' has eigenvalue {min_scaled:.3g} in the scale of "
                          "Q and gamma", min_scaled < -scaled_tol and q_ok),
                         (f"Q is not positive definite (min eigenvalue {q_min:.3g})", not q_ok),
                         (cb.reason if cb is not None else "", q_ok and not gam_ok),
                         (f"bounds exceeded by {viol:.3g} (relative)", not bounds_ok),
                         (f"a vertex closed loop has spectral radius {rho_max:.6g} >= 1",
                          rho_max >= 1.0)) if bad)
    return Certificate(ok, min_rel, worst, q_min, bounds_ok, viol, rho, reason, min_scaled,
                       g_cert, ell)


__all__ = ["SCALED_TOL", "Certificate", "certify", "closed_loop_radii", "sym_part"]
