"""The cost bound a returned (Q, Y) actually certifies, and the bounds it actually keeps.

docs/methods.md "What the certificate certifies". A solver's gamma is the value of its
variable, not a proof: with a feasibility residual the returned (Q, Y) may satisfy the
vertex LMIs only for a larger gamma (measured on the Cuzzola spring-mass case: solver
gamma 279.652, certified only from 285.45 on). This module computes, from the returned
matrices alone, the smallest gamma they certify:

* every vertex block is M(gamma) = M0 + gamma E (gamma enters only its gamma I rows); with
  M11 the rows without gamma and K their coupling to the gamma rows, M(gamma) >= 0 iff
  M11 > 0 and gamma >= lambda_max(K' M11^-1 K) (Schur complement; a generalised
  eigenvalue). M11 not positive definite: no gamma certifies the gain (the closed loop
  A_j + B_j F leaves the ellipsoid; it is then not even contractive);
* the initial (and, for L-K, the history) block says x'Q^-1 x (+ tr G'W^-1 G) <= 1. Its value
  c is computed exactly; (c Q, c Y, c W, c gamma*) is then a feasible point with the same
  gain F, so gamma_cert = c * gamma* bounds the worst-case cost from x, and the bounds of
  the inputs and outputs over that ellipsoid are c times those over Q's:
  c * max_i (D Y Q^-1 Y' D)_ii <= 1 (and the same for each vertex's next output).

So the reported gamma is one the gain provably achieves, whatever the solver's residual,
and a bound is never kept by a slack variable X or Z alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class CertifiedBound:
    gamma: float  # the smallest cost bound the returned matrices certify (inf: none)
    ellipsoid: float  # c = x'Q^-1 x (+ tr G'W^-1 G for L-K)
    bound_excess: float  # max over bounded inputs/outputs of c * (worst normalised value^2) - 1
    reason: str = ""


def _chol_solve(M: np.ndarray, K: np.ndarray) -> np.ndarray | None:
    """L^-1 K with M = L L' (None if M is not numerically positive definite)."""
    try:
        L = np.linalg.cholesky(0.5 * (M + M.T))
    except np.linalg.LinAlgError:
        return None
    return np.linalg.solve(L, K)


def _quad_diag(M: np.ndarray, P: np.ndarray) -> np.ndarray | None:
    """diag(P M^-1 P') for M > 0 (None if not)."""
    Z = _chol_solve(M, P.T)
    return None if Z is None else np.sum(Z * Z, axis=0)


def vertex_gamma(S: np.ndarray, p, blocks: list[int]) -> float:
    """The smallest gamma with every vertex block b of the stack S (their gamma rows set to
    anything) positive semidefinite: max_b lambda_max(K' M11^-1 K); inf when some M11 is
    not > 0. The vertex blocks share one layout, so this is one batched factorisation."""
    b0 = blocks[0]
    kb = p.sizes[b0]
    g = [(r0, size) for r0, size, kind in p.congruence[b0] if kind == "g"]
    gi = np.concatenate([np.arange(r0, r0 + size) for r0, size in g])
    mask = np.ones(kb, bool)
    mask[gi] = False
    oi = np.flatnonzero(mask)
    M = S[blocks, :kb, :kb]
    M11 = M[:, oi][:, :, oi]
    K = M[:, oi][:, :, gi]
    try:
        L = np.linalg.cholesky(0.5 * (M11 + np.swapaxes(M11, 1, 2)))
    except np.linalg.LinAlgError:
        return math.inf
    Z = np.linalg.solve(L, K)
    if not np.isfinite(Z).all():
        return math.inf
    return float(np.linalg.eigvalsh(np.swapaxes(Z, 1, 2) @ Z)[:, -1].max())


def certified_bound(p, S: np.ndarray, sol, data) -> CertifiedBound:
    """The cost bound and bound excess certified by `sol` (its gamma and X, Z unused).

    p: the structure's CertifyPlan; S: its filled stack (certificate._fill)."""
    x = np.asarray(data.x, float).reshape(-1)
    qx = _quad_diag(sol.Q, x[None, :])
    if qx is None:
        return CertifiedBound(math.inf, math.inf, math.inf, "Q is not positive definite")
    c = float(qx[0])
    if p.lk:
        hg = _quad_diag(sol.W, np.asarray(data.G, float).T)
        if hg is None:
            return CertifiedBound(math.inf, math.inf, math.inf, "W is not positive definite")
        c += float(hg.sum())
    worst = 0.0
    if p.u_index.size:
        DY = np.asarray(data.u_inv, float)[:, None] * sol.Y[p.u_index]
        worst = max(worst, float(_quad_diag(sol.Q, DY).max()))
    if p.y_index.size:
        Cb = np.asarray(data.y_inv, float)[None, :, None] * p.Cy  # (L, pb, nz)
        P = Cb @ (p.A @ sol.Q + p.B @ sol.Y)  # every vertex's next output, (L, pb, nz)
        LQ = np.linalg.cholesky(0.5 * (sol.Q + sol.Q.T))  # Q > 0: checked above
        Z = np.linalg.solve(LQ[None], np.swapaxes(P, 1, 2))
        v = np.sum(Z * Z, axis=1)  # (L, pb): diag(P Q^-1 P')
        if p.lk:
            CA = Cb @ p.Ad
            v = v + np.einsum("lij,jk,lik->li", CA, sol.W, CA)
        worst = max(worst, float(v.max()))
    excess = c * worst - 1.0 if worst > 0 else -1.0
    gam = vertex_gamma(S, p, [b for b, name in enumerate(p.names[:p.n_check])
                              if name.startswith("vertex")])
    if not math.isfinite(gam):
        return CertifiedBound(math.inf, c, excess,
                              "a vertex closed loop A_j + B_j F does not keep the ellipsoid "
                              "invariant: no gamma certifies the gain")
    return CertifiedBound(c * gam, c, excess)


__all__ = ["CertifiedBound", "certified_bound", "vertex_gamma"]
