"""The records of one min-max LMI problem: its structure, the per-step data, a solution,
what a solve returned, and the layout of its blocks.

docs/formulations.md section 2. The same `LMIStructure` describes the problem to the cvxpy
builder (lmi_problem.py) and to the numpy check (certificate.py), so both see the same blocks.
`CertifyPlan` places those blocks in the one eigenvalue stack the check fills; it is built once
per structure and kept with it (`LMIStructure.certify_plan`).
"""

from __future__ import annotations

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
    def certify_plan(self) -> CertifyPlan:
        """The layout `certify` fills (built on first use, then kept with the structure)."""
        return CertifyPlan(self)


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



@dataclass
class SolveOutcome:
    """What one solve returned, and what it cost.

    solve_time_s: the solver's own time for the work done in this call (direct backend: the
    Clarabel calls, data update + solve, by perf_counter; cvxpy backend: the solver's
    self-reported time, from a fresh solver object so that no earlier setup is included).
    wall_s: the whole call including cvxpy or our data preparation. compile_s: cvxpy's
    canonicalization (nan for the direct backend, which does none per step).
    """

    solver: str
    status: str
    solution: LMISolution | None
    solve_time_s: float
    iterations: int
    compile_s: float
    setup_s: float
    wall_s: float
    error: str = ""
    backend: str = "cvxpy"
    reported_s: float = float("nan")  # the solver's self-reported time (Clarabel: setup+solve)



class CertifyPlan:
    """Per-structure layout of the one (N, k, k) eigenvalue stack that `certify` fills.

    Rows: the blocks of `textbook_blocks.lmi_blocks` in its order, then Q (absolute scale),
    then W and Q_prev (norms only: the scales of the difference blocks). A step computes the
    few products the blocks are made of ("ingredients"), concatenates them and scatters them
    into the stack with index arrays built here once, then makes one eigvalsh call: a
    handful of numpy calls instead of one per sub-block (the step-time budget of an online
    controller). textbook_blocks.py stays the readable reference the tests compare this
    against.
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
        # the congruence of certificate.py's scaled check: per checked block, its diagonal
        # sub-blocks (start, size, factor): "LQ" L_Q^-1, "LW" L_W^-1, "LWd" sqrt(dbar) L_W^-1 (for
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



__all__ = ["CertifyPlan", "LMIData", "LMISolution", "LMIStructure", "SolveOutcome"]
