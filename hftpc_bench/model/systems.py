"""Pure linear-system helpers shared by plants, observers and controllers."""

from __future__ import annotations

import numpy as np
from scipy.signal import cont2discrete

from hftpc_bench.model.records import Mode, Vertex


def zoh(A: np.ndarray, B: np.ndarray, Ts: float, c: np.ndarray | None = None):
    """Zero-order-hold discretisation (scipy). Returns (Ad, Bd, cd); c is a constant input."""
    n, m = B.shape
    extra = np.zeros((n, 1)) if c is None else np.asarray(c, float).reshape(n, 1)
    Bx = np.hstack([B, extra])
    Adisc, Bdisc, *_ = cont2discrete((A, Bx, np.eye(n), np.zeros((n, m + 1))), Ts, method="zoh")
    return Adisc, Bdisc[:, :m], Bdisc[:, m]


def delay_augment(A: np.ndarray, Ad: np.ndarray, B: np.ndarray, d: int, d_max: int):
    """Exact augmented model of  x+ = A x + Ad x(k-d) + B u  with z = [x_k; ...; x_{k-d_max}].

    docs/formulations.md section 4(a). With d_max = 0 it returns (A + Ad, B) when d = 0.
    """
    n = A.shape[0]
    N = n * (d_max + 1)
    Abar = np.zeros((N, N))
    Abar[:n, :n] = A
    Abar[:n, d * n:(d + 1) * n] += Ad
    for i in range(1, d_max + 1):
        Abar[i * n:(i + 1) * n, (i - 1) * n:i * n] = np.eye(n)
    Bbar = np.zeros((N, B.shape[1]))
    Bbar[:n] = B
    return Abar, Bbar


def augment_rows(M: np.ndarray, d_max: int) -> np.ndarray:
    """Embed an (n, k) matrix acting on x(k+1) into the augmented state's rows."""
    n = M.shape[0]
    out = np.zeros((n * (d_max + 1), M.shape[1]))
    out[:n] = M
    return out


def augment_cols(C: np.ndarray, d_max: int) -> np.ndarray:
    """An output matrix on x extended with zeros for the delayed copies."""
    return np.hstack([C, np.zeros((C.shape[0], C.shape[1] * d_max))])


def blend_modes(modes: tuple[Mode, ...], weights: np.ndarray) -> Mode:
    """The convex combination of modes (T-S fuzzy model at given memberships)."""
    w = np.asarray(weights, float)
    nz = np.flatnonzero(w > 1e-12)
    if len(nz) == 1:
        return modes[int(nz[0])]

    def mix(attr):
        return sum(w[i] * getattr(modes[i], attr) for i in nz)

    A, B, C, Ad, E, c = (mix(a) for a in ("A", "B", "C", "Ad", "E", "c"))
    return Mode("blend", A, B, C, Ad, E, c, (Vertex(A, B, Ad),))


def steady_state_target(A: np.ndarray, B: np.ndarray, C_tracked: np.ndarray, r: np.ndarray,
                        offset: np.ndarray | None = None, disturbance: np.ndarray | None = None,
                        R: np.ndarray | None = None):
    """(x_ss, u_ss) with x_ss = A x_ss + B u_ss + offset + disturbance, C_t x_ss = r.

    A here already includes the delayed term (A + Ad) because at rest x(k-d) = x(k). When
    the equilibria form a family (more inputs than tracked outputs), the one with the least
    input effort u'Ru is chosen (target calculation as in Muske & Rawlings 1993); a target
    that cannot be met exactly is met in the least-squares sense.
    """
    n, m = B.shape
    q = C_tracked.shape[0]
    rhs_dyn = np.zeros(n)
    if offset is not None:
        rhs_dyn -= offset
    if disturbance is not None:
        rhs_dyn -= disturbance
    M = np.block([[A - np.eye(n), B], [C_tracked, np.zeros((q, m))]])
    rhs = np.concatenate([rhs_dyn, np.asarray(r, float).reshape(q)])
    sol, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    if R is not None:
        _, sv, vt = np.linalg.svd(M)
        rank = int(np.sum(sv > 1e-10 * max(sv.max(), 1.0)))
        N = vt[rank:].T  # null space of M: the family of equilibria
        if N.shape[1]:
            W = np.zeros((n + m, n + m))
            W[:n, :n] = 1e-9 * np.eye(n)
            W[n:, n:] = R
            G = N.T @ W @ N
            sol = sol - N @ np.linalg.solve(G + 1e-14 * np.eye(len(G)), N.T @ W @ sol)
    return sol[:n], sol[n:]


def ctrb_rank(A: np.ndarray, B: np.ndarray) -> int:
    n = A.shape[0]
    blocks = [B]
    for _ in range(n - 1):
        blocks.append(A @ blocks[-1])
    return int(np.linalg.matrix_rank(np.hstack(blocks)))


def obsv_rank(A: np.ndarray, C: np.ndarray) -> int:
    return ctrb_rank(A.T, C.T)


def uncontrollable_modes(A: np.ndarray, B: np.ndarray, tol: float = 1e-9) -> list[complex]:
    """Eigenvalues failing the PBH rank test rank[A - lambda I, B] = n."""
    n = A.shape[0]
    out = []
    for lam in np.linalg.eigvals(A):
        M = np.hstack([A - lam * np.eye(n), B])
        if np.linalg.matrix_rank(M, tol=max(tol, 1e-9 * np.linalg.norm(M))) < n:
            out.append(complex(lam))
    return out


def unobservable_modes(A: np.ndarray, C: np.ndarray, tol: float = 1e-9) -> list[complex]:
    return uncontrollable_modes(A.T, C.T, tol)


def spectral_radius(A: np.ndarray) -> float:
    return float(np.max(np.abs(np.linalg.eigvals(A))))
