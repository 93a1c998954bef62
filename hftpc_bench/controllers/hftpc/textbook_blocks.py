"""Every LMI block at a solution, written out block by block: the readable reference.

docs/formulations.md sections 2 and 4(b). certificate.py checks the same blocks filled into
one stack (`CertifyPlan`), for speed; the tests compare the two. The blocks here are the
textbook ones whatever form the solver was given, written out again in numpy on purpose.
"""

from __future__ import annotations

import numpy as np

from hftpc_bench.controllers.hftpc.certificate import sym_part
from hftpc_bench.controllers.hftpc.lmi_records import LMIData, LMISolution, LMIStructure


def _sym_norm(M: np.ndarray) -> float:
    """Spectral norm of the symmetric part (largest |eigenvalue|)."""
    ev = np.linalg.eigvalsh(sym_part(M))
    return float(np.max(np.abs(ev))) if ev.size else 0.0


def _vertex_blocks(struct: LMIStructure, sol: LMISolution) -> np.ndarray:
    """(L, k, k) stack of the textbook vertex LMIs (docs/formulations.md 2 / 4(b)), by slices."""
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
    (docs/formulations.md 2 and 4(b)), whatever form the solver was given.
    """
    return [(name, M, scale) for names, stack, scale in _block_groups(struct, sol, data)
            for name, M in zip(names, stack, strict=True)]



__all__ = ["lmi_blocks"]
