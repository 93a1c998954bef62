"""Numpy check of a returned LMI solution: a solver's "optimal" is not proof.

docs/formulations.md section 2: after every solve, every LMI block is rebuilt from the returned
numbers, symmetrized, and its smallest eigenvalue is taken relative to the block's norm. A
gain is certified only if every block passes (relative eigenvalue >= -tol), Q is positive
definite and the input/output bound inequalities hold. The closed-loop spectral radius per
vertex is computed for the report only: it is not part of the proof.

The same `LMIStructure` describes the problem to the cvxpy builder (lmi_minmax.py) and to this
check, so both see the same blocks; the blocks here are written out again in numpy on purpose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from hftpc_bench.controllers.hftpc.polytope import VertexSet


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

    @cached_property
    def u_index(self) -> np.ndarray:
        """u_rows as an index array (a step indexes with it; a tuple would be converted)."""
        return np.array(self.u_rows, dtype=np.intp)

    @cached_property
    def y_index(self) -> np.ndarray:
        return np.array(self.y_rows, dtype=np.intp)

    @cached_property
    def certify_plan(self) -> _Plan:
        """The layout `certify` fills (built on first use, then kept with the structure)."""
        return _Plan(self)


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
    # min over blocks of lambda_min after the congruence that brings Q, W and gamma I to the
    # identity (`_scaled_min_eigs`): the figure the check is made on
    min_eig_scaled: float = float("nan")

    @property
    def spectral_radius_max(self) -> float:
        return max(self.spectral_radius) if self.spectral_radius else float("nan")


def _sym(M: np.ndarray) -> np.ndarray:
    return 0.5 * (M + np.swapaxes(M, -1, -2))


def _sym_norm(M: np.ndarray) -> float:
    """Spectral norm of the symmetric part (largest |eigenvalue|)."""
    ev = np.linalg.eigvalsh(_sym(M))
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


class _Plan:
    """Per-structure layout of the one (N, k, k) eigenvalue stack that `certify` fills.

    Rows: the blocks of `_block_groups` in its order, then Q (absolute scale), then W and
    Q_prev (norms only: the scales of the difference blocks). A step computes the few
    products the blocks are made of ("ingredients"), concatenates them and scatters them
    into the stack with index arrays built here once, then makes one eigvalsh call: a
    handful of numpy calls instead of one per sub-block (the step-time budget of an online
    controller). `lmi_blocks` stays the readable reference the tests compare this against.
    """

    def __init__(self, struct: LMIStructure) -> None:
        vs = struct.vset
        self.A = np.asarray(vs.A, float)
        self.B = np.asarray(vs.B, float)
        self.Ad = np.asarray(vs.Ad, float)
        nz, m, L, dm = vs.nz, vs.m, vs.size, vs.d_max
        r = struct.Wh.shape[0]
        self.WhT, self.RhT = struct.Wh.T, struct.Rh.T
        self.lk, self.nested = struct.lk, struct.nested
        self.u_index, self.y_index = struct.u_index, struct.y_index
        mb, pb = len(struct.u_rows), len(struct.y_rows)
        self.Cy = np.asarray(vs.C, float)[:, self.y_index, :] if pb else None
        self.cap = struct.lk_w_cap * vs.dbar
        self.dbar = vs.dbar
        shapes: dict[str, tuple[int, ...]] = {"c": (1, 1), "g": (1, 1), "x": (1, nz),
                                              "Q": (nz, nz), "Phi": (L, nz, nz),
                                              "QW": (nz, r), "YR": (nz, m)}
        if self.lk:
            shapes.update(W=(nz, nz), AdW=(L, nz, nz), T=(dm, dm), G=(nz, dm),
                          capW=(nz, nz), Wd=(nz, nz))
        if mb:
            shapes.update(X=(mb, mb), DY=(mb, nz))
        if pb:
            shapes["Z"] = (pb, pb)
            shapes["CP"] = (L, pb, nz)
            if self.lk:
                shapes["CAdW"] = (L, pb, nz)
        if self.nested:
            shapes.update(Qd=(nz, nz), Qp=(nz, nz))
        self.ingredients = tuple(shapes)
        offset, at = {}, 0
        for name, shp in shapes.items():
            offset[name] = at
            at += int(np.prod(shp))
        self.vec_size = at
        # blocks: (name, order, placements (ingredient, vertex, row, col, transposed),
        # diagonal runs of gamma (start, count))
        blocks: list[tuple[str, int, list[tuple], list[tuple[int, int]]]] = []
        blocks.append(("initial", nz + 1, [("c", None, 0, 0, False), ("x", None, 0, 1, False),
                                           ("x", None, 1, 0, True), ("Q", None, 1, 1, False)],
                       []))
        if self.lk:
            blocks.append(("history", dm + nz, [("T", None, 0, 0, False),
                                                ("G", None, 0, dm, True),
                                                ("G", None, dm, 0, False),
                                                ("W", None, dm, dm, False)], []))
            blocks.append(("lk_cap", nz, [("capW", None, 0, 0, False)], []))
        n = nz
        for j in range(L):
            if self.lk:
                i1, i2, i3, i4, i5 = n, 2 * n, 3 * n, 3 * n + r, 3 * n + r + m
                pl = [("Q", None, 0, 0, False), ("Phi", j, 0, i2, True),
                      ("QW", None, 0, i3, False), ("YR", None, 0, i4, False),
                      ("Q", None, 0, i5, False), ("W", None, i1, i1, False),
                      ("AdW", j, i1, i2, True), ("Phi", j, i2, 0, False),
                      ("AdW", j, i2, i1, False), ("Q", None, i2, i2, False),
                      ("QW", None, i3, 0, True), ("YR", None, i4, 0, True),
                      ("Q", None, i5, 0, False), ("Wd", None, i5, i5, False)]
                blocks.append((f"vertex {j}", 4 * n + r + m, pl, [(i3, r + m)]))
            else:
                pl = [("Q", None, 0, 0, False), ("Phi", j, 0, n, True),
                      ("QW", None, 0, 2 * n, False), ("YR", None, 0, 2 * n + r, False),
                      ("Phi", j, n, 0, False), ("Q", None, n, n, False),
                      ("QW", None, 2 * n, 0, True), ("YR", None, 2 * n + r, 0, True)]
                blocks.append((f"vertex {j}", 2 * n + r + m, pl, [(2 * n, r + m)]))
        if mb:
            blocks.append(("input", mb + nz, [("X", None, 0, 0, False), ("DY", None, 0, mb, False),
                                              ("DY", None, mb, 0, True),
                                              ("Q", None, mb, mb, False)], []))
        for j in range(L if pb else 0):
            pl = [("Z", None, 0, 0, False), ("CP", j, 0, pb, False), ("CP", j, pb, 0, True),
                  ("Q", None, pb, pb, False)]
            if self.lk:
                pl += [("CAdW", j, 0, pb + nz, False), ("CAdW", j, pb + nz, 0, True),
                       ("W", None, pb + nz, pb + nz, False)]
            blocks.append((f"output {j}", pb + (2 * nz if self.lk else nz), pl, []))
        if self.nested:
            blocks.append(("nested", nz, [("Qd", None, 0, 0, False)], []))
        self.n_check = len(blocks)
        blocks.append(("Q", nz, [("Q", None, 0, 0, False)], []))
        if self.lk:
            blocks.append(("W", nz, [("W", None, 0, 0, False)], []))
        if self.nested:
            blocks.append(("Q_prev", nz, [("Qp", None, 0, 0, False)], []))
        self.names = [b[0] for b in blocks]
        index = {name: i for i, name in enumerate(self.names)}
        self.i_Q = index["Q"]
        self.i_W = index.get("W", -1)
        self.i_cap = index.get("lk_cap", -1)
        self.i_nested = index.get("nested", -1)
        self.i_Qp = index.get("Q_prev", -1)
        sizes = [b[1] for b in blocks]
        self.N, self.k = len(blocks), max(sizes)
        k = self.k
        dst: list[np.ndarray] = []
        src: list[np.ndarray] = []
        for bi, (_, _, placements, diag_runs) in enumerate(blocks):
            for ing, j, r0, c0, transposed in placements:
                shp = shapes[ing]
                rows, cols = shp[-2], shp[-1]
                base = offset[ing] + (j * rows * cols if j is not None else 0)
                I, J = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
                src.append((base + I * cols + J).ravel())
                dr, dc = (r0 + J, c0 + I) if transposed else (r0 + I, c0 + J)
                dst.append((bi * k * k + dr * k + dc).ravel())
            for start, count in diag_runs:
                d = np.arange(start, start + count)
                dst.append(bi * k * k + d * k + d)
                src.append(np.full(count, offset["g"]))
        # a block smaller than k is padded on the diagonal with its own (0, 0) entry: a
        # Rayleigh quotient, so it lies between the block's smallest and largest eigenvalue
        # and leaves both unchanged (an entry that is not placed is 0, equally so)
        corner = {int(d): int(c) for d, c in zip(np.concatenate(dst), np.concatenate(src),
                                                 strict=True)}
        for bi, ki in enumerate(sizes):
            c = corner.get(bi * k * k)
            if ki < k and c is not None:
                d = np.arange(ki, k)
                dst.append(bi * k * k + d * k + d)
                src.append(np.full(k - ki, c))
        self.dst = np.concatenate(dst).astype(np.intp)
        self.src = np.concatenate(src).astype(np.intp)
        # the congruence of `_scaled_min_eigs`: per checked block, its diagonal sub-blocks
        # (start, size, factor): "LQ" L_Q^-1, "LW" L_W^-1, "LWd" sqrt(dbar) L_W^-1 (for
        # W / dbar), "g" gamma^-1/2; the others (the corner 1, T, X~, Z~: scale 1 by their
        # normalisation) keep the identity
        factor = {"Q": "LQ", "W": "LW", "Wd": "LWd", "capW": "LQ", "Qd": "LQ"}
        self.congruence: list[list[tuple[int, int, str]]] = []
        self.sizes = sizes
        for _, _, placements, diag_runs in blocks[:self.n_check]:
            parts: dict[int, tuple[int, str]] = {}
            for ing, _j, r0, c0, transposed in placements:
                if r0 == c0 and not transposed and shapes[ing][-1] == shapes[ing][-2]:
                    parts[r0] = (shapes[ing][-1], factor.get(ing, "I"))
            for start, count in diag_runs:
                parts[start] = (count, "g")
            self.congruence.append([(r0, size, f) for r0, (size, f) in sorted(parts.items())])


_ONE = np.ones(1)


def _fill(p: _Plan, sol: LMISolution, data: LMIData) -> np.ndarray:
    """The (N, k, k) stack of every block of `_block_groups` (same entries), padded."""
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


def _scales(p: _Plan, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Each row's reference scale: its norm max(-lo, hi) = max |eigenvalue|, except for a
    difference of two terms (the sum of the terms' norms) and Q (1: absolute)."""
    sc = np.maximum(-lo, hi)
    if p.i_cap >= 0:
        sc[p.i_cap] = p.cap * sc[p.i_Q] + sc[p.i_W]
    if p.i_nested >= 0:
        sc[p.i_nested] = sc[p.i_Qp] + sc[p.i_Q]
    sc[p.i_Q] = 1.0
    return sc


def _relative_min_eigs(p: _Plan, S: np.ndarray) -> np.ndarray:
    """Relative smallest eigenvalue of every row (scale: the block's norm, or for a
    difference of two terms the sum of their norms, as in `lmi_blocks`); -inf for a row
    with a non-finite entry."""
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
        L = np.linalg.cholesky(_sym(M))
    except np.linalg.LinAlgError:
        return None
    return np.linalg.inv(L)


def _scaled_min_eigs(p: _Plan, S: np.ndarray, sol: LMISolution) -> np.ndarray | None:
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
    for b, ki in enumerate(p.sizes[:p.n_check]):  # padding: a Rayleigh quotient (see _Plan)
        if ki < k:
            d = np.arange(ki, k)
            T[b, d, d] = T[b, 0, 0]
    if not np.isfinite(T).all():
        return None
    return np.linalg.eigvalsh(0.5 * (T + np.swapaxes(T, 1, 2)))[:, 0]


#: tolerance of the check in the scale of the unknowns (`_scaled_min_eigs`). Measured on the
#: shipped problems: a solve that lands on the strict-feasibility boundary carries the
#: solver's feasibility residual (Clarabel 1e-8 in its own scaling), which reads up to
#: 6e-5 after the congruence by a Q whose smallest eigenvalue is 5e-4 (Cuzzola spring-mass,
#: pendulum); the infeasible points the check must reject read -4e-3 (x'Q^-1 x = 1.0087)
#: and -5e-2 (the spring-mass vertex blocks at gamma 275.39). A violation of 1e-4 here means
#: the cost bound and the invariant ellipsoid hold to a factor 1 +- 1e-4.
SCALED_TOL = 1e-4


def certify(struct: LMIStructure, sol: LMISolution, data: LMIData,
            tol: float = 1e-6, radii: bool | str = True,
            scaled_tol: float = SCALED_TOL) -> Certificate:
    """Check `sol` against every block and bound of `struct` at `data` (pure numpy).

    radii: compute the closed-loop spectral radii (information, not part of the proof):
    True, False, or "rejected" (only when the check fails, to report the rejected gain).
    The blocks are those of `lmi_blocks`, filled into one stack (`_Plan`). Two checks must
    both pass: each block's smallest eigenvalue relative to its norm (>= -tol), and the
    same block in the scale of the unknowns (`_scaled_min_eigs`, >= -scaled_tol), so that a
    gamma-sized block cannot hide a violation in a Q-sized part.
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
    bounds_ok = viol <= tol
    q_ok = q_min > 0.0
    ok = bool(min_rel >= -tol and min_scaled >= -scaled_tol and q_ok and bounds_ok)
    rho: tuple[float, ...] = ()
    if q_ok and (radii is True or (radii == "rejected" and not ok)):
        try:
            rho = closed_loop_radii(struct.vset, sol.F)
        except np.linalg.LinAlgError:
            rho = ()
    if ok:
        return Certificate(True, min_rel, worst, q_min, bounds_ok, viol, rho, "", min_scaled)
    reason = "; ".join(
        s for s, bad in ((f"block '{worst}' has relative eigenvalue {min_rel:.3g}",
                          min_rel < -tol),
                         (f"block '{worst}' has eigenvalue {min_scaled:.3g} in the scale of "
                          "Q and gamma", min_scaled < -scaled_tol and q_ok),
                         (f"Q is not positive definite (min eigenvalue {q_min:.3g})", not q_ok),
                         (f"bounds exceeded by {viol:.3g} (relative)", not bounds_ok)) if bad)
    return Certificate(ok, min_rel, worst, q_min, bounds_ok, viol, rho, reason, min_scaled)


__all__ = ["SCALED_TOL", "Certificate", "LMIData", "LMISolution", "LMIStructure", "certify",
           "closed_loop_radii", "lmi_blocks"]
