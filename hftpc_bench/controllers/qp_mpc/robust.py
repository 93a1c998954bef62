"""Multi-stage (scenario-tree) robust MPC over the polytope's vertices: `robust-qp-mpc`.

The robust QP competitor of hftpc (docs/methods.md, "robust-qp-mpc"), in the form of do-mpc's
multi-stage MPC (Lucia, Finkler, Engell 2013): the uncertainty branches once per vertex at
each of the first `robust_horizon` stages and is held constant afterwards, so there are
S = L**robust_horizon scenarios s, each a vertex sequence v_s(0..N-1). Every scenario has its
own input sequence U_s, tied by non-anticipativity (u_i is shared by the scenarios whose
vertices agree on stages 0..i-1; u_0 by all). The decision variable theta stacks one input per
tree node, U_s = T_s theta, and

    min  (1/S) sum_s J_s(U_s)      s.t. every scenario's inputs and outputs within bounds

with J_s the qp-mpc cost (formulations §7: stage weights Q0, R0, the DARE of the scenario's
last vertex as terminal weight, the optional du weight) along the scenario's own prediction.
It is a QP (the mean over the scenarios, as do-mpc's default, not the max: a max over the
scenario costs is a QCQP). With one vertex it is exactly qp-mpc's QP (tested).

Vertex set: the current mode's vertices (switched models: the mode is known), or every
rule's vertices (T-S models, whose blend lies in their hull); with `fault_corners` also each
vertex with B diag(1 - loe_max). The delay is the nominal one of the augmented state, as in
qp-mpc (no delay branches); the estimated fault E fa_hat + c is held over the horizon and the
tracking target is the nominal (blended) model's, as in qp-mpc: its reference trajectory
(`target: trajectory`, the default `auto` for smooth references) or static targets. Each
scenario's prediction adds, per stage, the deviation offset (Abar - A_s) z_r(i) +
(Bbar - B_s) u_r(i) (`deviation_offsets`): the nominal reference trajectory then solves every
scenario's prediction and a vertex only changes how deviations from it grow. While a loss
of effectiveness is estimated (`loe_target`), the targets are fault_targets.py's, and Bbar is
the nominal B (I - diag(alpha_hat)).

Every solution is checked independently (backends/qp_solve.py) before it is applied; otherwise the
previous plan along the first scenario is shifted, else the previous input saturated.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import qpsolvers
import scipy.sparse as spa

from hftpc_bench.backends.qp import check_qp_solver, qp_backend
from hftpc_bench.backends.qp_direct import DIRECT_BACKENDS, prepared_qp
from hftpc_bench.backends.qp_solve import FEAS_TOL, QPOutcome, solve_qp
from hftpc_bench.controllers.base import ControlContext, ControllerInfo, ControlResult
from hftpc_bench.controllers.common import BlendKeeper, tracking_target
from hftpc_bench.controllers.fault_targets import FaultTargets, faulty_mode
from hftpc_bench.controllers.qp_mpc.condensing import stage_rows, terminal_weight
from hftpc_bench.controllers.qp_mpc.loe import loe_stage_targets
from hftpc_bench.controllers.qp_mpc.settings import RobustQPSettings
from hftpc_bench.controllers.registry import register
from hftpc_bench.controllers.trajectory import TrajectoryMaps, resolve_target, static_target_map
from hftpc_bench.model.records import ControllerModel, Mode, Scenario
from hftpc_bench.model.systems import augment_cols, delay_augment

__all__ = ["Branch", "RobustQPMPC", "Tree", "build", "build_tree", "deviation_offsets"]


@dataclass(frozen=True, eq=False)
class Branch:
    """One vertex of the tree: augmented (Abar, Bbar) at the nominal delay, offset data."""

    Abar: np.ndarray
    Bbar: np.ndarray
    E: np.ndarray
    c: np.ndarray
    P: np.ndarray  # terminal weight when a scenario ends on this vertex


@dataclass(frozen=True, eq=False)
class Tree:
    """Everything of the robust QP that does not depend on the state, reference or fault."""

    N: int
    n: int
    m: int
    nz: int
    S: int
    n_theta: int
    scen_branch: np.ndarray  # (S, N) branch index per stage
    H: np.ndarray  # scaled Hessian (n_theta, n_theta)
    scale: float
    Phi: np.ndarray  # (S, N nz, nz)
    Go: np.ndarray  # (S, N nz, n): response to the constant offset e on x+
    M1: np.ndarray  # (n_theta, S N nz): (1/S) T_s' Gamma_s' Qbar_s, scenarios side by side
    RT: np.ndarray  # (n_theta, N m): (1/S) sum_s T_s' Rbar
    Qb: np.ndarray  # (S, N, nz, nz) stage weights of z_1..z_N
    R0: np.ndarray
    T0: np.ndarray  # (N m,) node index of scenario 0's inputs (its plan)
    E: np.ndarray  # (S, n, m) per scenario (constant along it within one mode)
    c: np.ndarray  # (S, n)
    lb: np.ndarray | None
    ub: np.ndarray | None
    G: np.ndarray | None  # normalised rows: mixed input bounds, outputs of every scenario
    h_parts: tuple = ()  # what forms each block of rows' right-hand side h (see _rhs)
    du: float = 0.0
    A_seq: np.ndarray | None = None  # (S, N, nz, nz) the vertex of each scenario's stage
    B_seq: np.ndarray | None = None  # (S, N, nz, m)


def branches_of(model: ControllerModel, modes: tuple[Mode, ...],
                settings: RobustQPSettings) -> list[Branch]:
    """The vertices (x LOE corners) of `modes`, augmented at the nominal delay."""
    d_max = int(model.delay.d_max)
    d_nom = int(model.delay.nominal) if d_max > 0 else 0
    n = model.n
    Qt = np.zeros((n * (d_max + 1),) * 2)
    Qt[:n, :n] = np.asarray(model.Q0, float)
    R0 = np.asarray(model.R0, float)
    loe = np.asarray(model.loe_max, float)
    scales = [np.ones_like(loe)]
    if settings.fault_corners and np.any(loe > 0):
        scales.append(1.0 - loe)
    out = []
    for md in modes:
        for v in md.vertices:
            for sc in scales:
                Bv = np.asarray(v.B, float) * sc
                Abar, Bbar = delay_augment(np.asarray(v.A, float), np.asarray(v.Ad, float), Bv,
                                           d_nom, d_max)
                out.append(Branch(Abar, Bbar, np.asarray(md.E, float), np.asarray(md.c, float),
                                  terminal_weight(Abar, Bbar, Qt, R0, settings.terminal)[0]))
    return out


def build_tree(model: ControllerModel, branches: list[Branch],
               settings: RobustQPSettings) -> Tree:
    """Condense every scenario's prediction and tie the inputs by non-anticipativity."""
    N, Nr = int(settings.horizon), int(settings.robust_horizon)
    Nr = min(Nr, N)
    L = len(branches)
    n, m = model.n, model.m
    nz = branches[0].Abar.shape[0]
    S = L ** Nr
    if S > settings.max_scenarios:
        raise ValueError(f"robust-qp-mpc: {L} vertices ** robust_horizon {Nr} = {S} scenarios, "
                         f"above max_scenarios {settings.max_scenarios}")
    seqs = list(itertools.product(range(L), repeat=Nr))
    scen_branch = np.array([[seq[min(i, Nr - 1)] for i in range(N)] for seq in seqs])
    nodes: dict[tuple, int] = {}
    T = np.zeros((S, N), dtype=int)  # node number of (scenario, stage)
    for s, seq in enumerate(seqs):
        for i in range(N):
            key = (i, seq[:i]) if i < Nr else (i, seq)
            T[s, i] = nodes.setdefault(key, len(nodes))
    n_nodes = len(nodes)
    n_theta = n_nodes * m
    Phi = np.zeros((S, N * nz, nz))
    Go = np.zeros((S, N * nz, n))
    Gam = np.zeros((S, N * nz, N * m))
    Qb = np.zeros((S, N, nz, nz))
    Qt = np.zeros((nz, nz))
    Qt[:n, :n] = np.asarray(model.Q0, float)
    R0 = np.asarray(model.R0, float)
    Sel = np.zeros((nz, n))
    Sel[:n] = np.eye(n)
    for s in range(S):
        Pz, Po = np.eye(nz), np.zeros((nz, n))
        Pu = np.zeros((nz, N * m))
        for i in range(N):
            br = branches[scen_branch[s, i]]
            Pz = br.Abar @ Pz
            Po = br.Abar @ Po + Sel
            Pu = br.Abar @ Pu
            Pu[:, i * m:(i + 1) * m] += br.Bbar
            Phi[s, i * nz:(i + 1) * nz] = Pz
            Go[s, i * nz:(i + 1) * nz] = Po
            Gam[s, i * nz:(i + 1) * nz] = Pu
        Qb[s, :] = Qt
        Qb[s, -1] = branches[scen_branch[s, -1]].P
    # T_s as an index map: column block of U_s's stage i is node T[s, i]
    Tm = np.zeros((S, N * m, n_theta))
    for s in range(S):
        for i in range(N):
            Tm[s, i * m:(i + 1) * m, T[s, i] * m:(T[s, i] + 1) * m] = np.eye(m)
    Rbar = np.kron(np.eye(N), R0)
    du = float(settings.du_weight)
    D = np.eye(N * m) - np.eye(N * m, k=-m)
    H = np.zeros((n_theta, n_theta))
    M1 = np.zeros((n_theta, S * N * nz))
    RT = np.zeros((n_theta, N * m))
    for s in range(S):
        GQ = np.matmul(Qb[s].transpose(0, 2, 1), Gam[s].reshape(N, nz, N * m)).reshape(
            N * nz, N * m).T  # Gamma' Qbar
        Hs = GQ @ Gam[s] + Rbar + (du * D.T @ D if du > 0 else 0.0)
        H += Tm[s].T @ Hs @ Tm[s] / S
        M1[:, s * N * nz:(s + 1) * N * nz] = Tm[s].T @ GQ / S
        RT += Tm[s].T @ Rbar / S
    H = 0.5 * (H + H.T)
    scale = 1.0 / float(np.max(np.diag(H)))
    b = model.bounds
    u_lo = np.tile(np.asarray(b.u_min, float), n_nodes)
    u_hi = np.tile(np.asarray(b.u_max, float), n_nodes)
    lb = u_lo if np.all(np.isfinite(u_lo)) else None
    ub = u_hi if np.all(np.isfinite(u_hi)) else None
    g_rows, parts = [], []
    for full, sign, used in ((u_lo, -1.0, lb), (u_hi, 1.0, ub)):
        idx = np.flatnonzero(np.isfinite(full))
        if used is None and idx.size:
            g_rows.append(sign * np.eye(n_theta)[idx])
            parts.append(("box", sign * full[idx]))
    if b.has_output_bounds:
        d_max = int(model.delay.d_max)
        Cbar = augment_cols(np.asarray(model.modes[0].C, float), d_max)
        CN = np.kron(np.eye(N), Cbar)
        y_max = np.tile(np.asarray(b.y_max, float), N)
        y_min = np.tile(np.asarray(b.y_min, float), N)
        i_max, i_min = np.flatnonzero(np.isfinite(y_max)), np.flatnonzero(np.isfinite(y_min))
        idx = np.concatenate([i_max, i_min])
        sign = np.concatenate([np.ones(len(i_max)), -np.ones(len(i_min))])
        bound = np.concatenate([y_max[i_max], y_min[i_min]])
        for s in range(S):
            g = sign[:, None] * (CN @ Gam[s] @ Tm[s])[idx]
            norm = np.linalg.norm(g, axis=1)
            norm = np.where(norm > 1e-12 * max(1.0, float(np.abs(g).max(initial=0.0))), norm, 0.0)
            keep = norm > 0
            g_rows.append(g[keep] / norm[keep, None])
            parts.append(("out", s, (CN @ Phi[s])[idx], (CN @ Go[s])[idx], bound, sign, norm,
                          keep, CN[idx]))
    G = np.concatenate(g_rows) if g_rows and sum(len(g) for g in g_rows) else None
    E = np.array([branches[scen_branch[s, 0]].E for s in range(S)])
    c = np.array([branches[scen_branch[s, 0]].c for s in range(S)])
    T0 = T[0]
    A_seq = np.array([[branches[b].Abar for b in row] for row in scen_branch])
    B_seq = np.array([[branches[b].Bbar for b in row] for row in scen_branch])
    return Tree(N, n, m, nz, S, n_theta, scen_branch, H * scale, scale, Phi, Go, M1 * scale,
                RT * scale, Qb, R0, T0, E, c, lb, ub, G, tuple(parts), du, A_seq, B_seq)


def deviation_offsets(tree: Tree, Abar: np.ndarray, Bbar: np.ndarray, Zr: np.ndarray,
                      Ur: np.ndarray) -> np.ndarray:
    """(S, N nz): each scenario's response at stages 1..N to the offsets
    d_s(i) = (Abar - A_s(i)) z_r(i) + (Bbar - B_s(i)) u_r(i), i = 0..N-1.

    Added to the scenario's prediction, the nominal reference trajectory (z_r, u_r), which
    satisfies z_r(i+1) = Abar z_r(i) + Bbar u_r(i) + e, satisfies every scenario's
    prediction too: a vertex only changes how deviations from it grow (docs/methods.md,
    "robust-qp-mpc")."""
    N, nz = tree.N, tree.nz
    nominal = Zr @ Abar.T + Ur @ Bbar.T  # (N, nz)
    d = nominal[None] - (np.einsum("snij,nj->sni", tree.A_seq, Zr)
                         + np.einsum("snij,nj->sni", tree.B_seq, Ur))  # (S, N, nz)
    out = np.empty((tree.S, N, nz))
    o = np.zeros((tree.S, nz))
    for i in range(N):
        o = np.einsum("sij,sj->si", tree.A_seq[:, i], o) + d[:, i]
        out[:, i] = o
    return out.reshape(tree.S, N * nz)


def _rhs(tree: Tree, z: np.ndarray, e: np.ndarray, dev: np.ndarray | None = None
         ) -> tuple[np.ndarray | None, float]:
    """h of the rows of G for this step, and the largest violation of a row no input moves
    (`dev`: the scenarios' deviation-offset responses, `deviation_offsets`)."""
    hs, fixed = [], 0.0
    for part in tree.h_parts:
        if part[0] == "box":
            hs.append(part[1])
            continue
        _, s, Cz, Ce, bound, sign, norm, keep, CN = part
        r = sign * (bound - Cz @ z - Ce @ e[s] - (0.0 if dev is None else CN @ dev[s]))
        if np.any(~keep):
            fixed = max(fixed, float(np.max(-r[~keep], initial=0.0)))
        hs.append(r[keep] / norm[keep])
    return (np.concatenate(hs) if hs else None), fixed


class RobustQPMPC:
    """Scenario-tree robust MPC over the vertices (module docstring)."""

    name = "robust-qp-mpc"

    def __init__(self, scenario: Scenario, settings: RobustQPSettings | None = None,
                 solver_options: Mapping[str, Any] | None = None) -> None:
        self.scenario = scenario
        self.model: ControllerModel = scenario.model
        settings = settings or scenario.settings_of("robust-qp-mpc")
        # "auto" resolved against the scenario's references, as qp-mpc's (trajectory for
        # smooth ones): the same dynamically consistent stage targets as qp-mpc's
        self.target_setting = settings.target
        self.target = resolve_target(settings.target, scenario.references)
        self.settings = settings.model_copy(update={"target": self.target})
        # per (mode, preview length): the modes of a switched model, the kept T-S blends
        self._trajectories = TrajectoryMaps(self.model, with_fault=True, max_maps=64)
        self.backend = check_qp_solver(self.settings.qp_solver)
        backend = qp_backend(self.backend)
        self.sparse = backend.sparse
        self.options = dict(backend.options)
        if solver_options:
            self.options.update(solver_options)
        self.warm_start = bool(self.settings.warm_start) and backend.warm_start
        self.route = ("direct" if self.settings.qp_route == "auto"
                      and self.backend in DIRECT_BACKENDS and not self.sparse else "qpsolvers")
        self._fuzzy = self.model.switching.kind == "fuzzy"
        groups = ([self.model.modes] if self._fuzzy else [(md,) for md in self.model.modes])
        self._trees = [build_tree(self.model, branches_of(self.model, g, self.settings),
                                  self.settings) for g in groups]
        # per tree, what depends on it only: the QP object (its q, h set per step), the
        # stage weight kron(I_N, R0), the direct route's prepared QP
        self._qp = [_TreeQP.of(t, self.sparse, self.backend if self.route == "direct" else None,
                               self.options) for t in self._trees]
        # T-S: the nominal model (target) kept like qp-mpc's, within its reblend_tolerance
        self._keeper = BlendKeeper(self.model, self.settings.reblend_tolerance)
        self._delayed = self.model.delay.d_max > 0
        b = self.model.bounds
        self._u_lo, self._u_hi = np.asarray(b.u_min, float), np.asarray(b.u_max, float)
        self._plan: np.ndarray | None = None
        self._age = 0
        self._theta: np.ndarray | None = None
        self._target_cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
        self._target_mode: Mode | None = None
        self._maps: dict[int, tuple[Mode, Any]] = {}
        self._nominal_of: tuple[Mode, np.ndarray, np.ndarray] | None = None
        self._loe = FaultTargets.for_qp(self.model) if self.settings.loe_target else None

    def _trajectory_targets(self, mode: Mode, preview: np.ndarray, fa_hat: np.ndarray,
                            N: int, nz: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Zs (N, nz), Us (N m,), Zr (N, nz): z_r(1..N), u_r(0..N-1) and z_r(0..N-1) of the
        nominal model's reference trajectory (trajectory.py, the fault in its dynamics as in
        qp-mpc), for the preview r(k..k+N) (a shorter preview holds its last row). The map is
        built once per mode and preview length; the delayed copies are the trajectory's own
        past when the tree's augmented state is the trajectory's, else x_r repeated."""
        if preview.shape[0] < N + 1:
            preview = np.vstack([preview, np.repeat(preview[-1:], N + 1 - preview.shape[0], 0)])
        L = preview.shape[0]
        tm = self._trajectories.get(mode, L)
        tr = tm.at(preview, fa_hat)
        Z = tr.z[:N + 1] if tm.nz == nz else np.tile(tr.x[:N + 1], (1, nz // tm.n))
        return Z[1:], tr.u[:N].ravel(), Z[:N]

    def _targets(self, mode: Mode, preview: np.ndarray, fa_hat: np.ndarray, N: int):
        """Xs (N, n), Us (N m,), Xr (N, n): the nominal model's static targets at the preview
        rows of the states x_1..x_N, of the inputs u_0..u_{N-1}, and of the states at the
        inputs' stages (through trajectory.static_target_map, probed once per kept mode,
        where it is affine)."""
        if mode is not self._target_mode:
            self._target_cache, self._target_mode = {}, mode
            # probed once per mode, not at every switch (keyed by identity, the mode kept)
            got = self._maps.get(id(mode))
            if got is None or got[0] is not mode:
                if len(self._maps) > 64:  # T-S blends come and go
                    self._maps.clear()
                got = self._maps[id(mode)] = (mode, static_target_map(self.model, mode))
            self._affine = got[1]
        L = preview.shape[0]
        ix, iu = stage_rows(L, N)
        t = self._affine
        if t.affine:
            xs = t.x0 + preview @ t.Lxr.T + t.Lxf @ fa_hat  # (L, n)
            us = t.u0 + preview @ t.Lur.T + t.Luf @ fa_hat  # (L, m)
            return xs[ix], us[iu].ravel(), xs[iu]
        fkey = fa_hat.tobytes()
        got = []
        for r in preview:
            key = r.tobytes() + fkey
            t = self._target_cache.get(key)
            if t is None:
                if len(self._target_cache) > 4096:
                    self._target_cache.clear()
                t = self._target_cache[key] = tracking_target(self.model, mode, r, fa_hat)
            got.append(t)
        return (np.array([got[j][0] for j in ix]), np.concatenate([got[j][1] for j in iu]),
                np.array([got[j][0] for j in iu]))

    def _nominal(self, mode: Mode) -> tuple[np.ndarray, np.ndarray]:
        """(Abar, Bbar) of the nominal (blended) model at the nominal delay, kept per mode."""
        got = self._nominal_of
        if got is None or got[0] is not mode:
            d_max = int(self.model.delay.d_max)
            d_nom = int(self.model.delay.nominal) if d_max > 0 else 0
            got = self._nominal_of = (mode, *delay_augment(
                np.asarray(mode.A, float), np.asarray(mode.Ad, float), np.asarray(mode.B, float),
                d_nom, d_max))
        return got[1], got[2]

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(u, self._u_lo), self._u_hi)

    def step(self, ctx: ControlContext) -> ControlResult:
        model = self.model
        if self._fuzzy:
            tree = self._trees[0]
            mode, _ = self._keeper.mode_for(ctx.mode_weights)
        else:
            idx = int(np.argmax(ctx.mode_weights)) if len(model.modes) > 1 else 0
            tree, mode = self._trees[idx], model.modes[idx]
        tq = self._qp[0 if self._fuzzy else idx]
        N, m, nz, S = tree.N, tree.m, tree.nz, tree.S
        preview = ctx.reference_preview
        if preview is None or len(preview) == 0:
            preview = np.atleast_2d(ctx.reference)
        z = ctx.x_hist.ravel() if self._delayed else ctx.x_hat
        fa = np.asarray(ctx.fa_hat, float)
        info: dict[str, Any] = {}
        loe = self._loe
        if loe is not None:
            ev = loe.update(fa, ctx.u_prev)
            if ev:
                info["event"] = ev
        if loe is not None and loe.active:  # §7c: the loss in the targets, counted once
            Zs, Us, Zr = loe_stage_targets(loe, model, mode, preview, z, N, nz,
                                           self.target == "trajectory")
            fa = loe.f_add
            Abar, Bbar = self._nominal(faulty_mode(mode, loe.alpha))
            info["alpha_hat"] = loe.alpha.tolist()
        elif self.target == "trajectory":
            Z, Us, Zr = self._trajectory_targets(mode, np.atleast_2d(preview), fa, N, nz)
            Zs = Z.ravel()
            Abar, Bbar = self._nominal(mode)
        else:
            Xs, Us, Xr = self._targets(mode, np.atleast_2d(preview), fa, N)
            Zs = np.tile(Xs, (1, nz // tree.n)).ravel()
            Zr = np.tile(Xr, (1, nz // tree.n))
            Abar, Bbar = self._nominal(mode)
        e = np.einsum("snm,m->sn", tree.E, fa) + tree.c  # (S, n)
        dev = deviation_offsets(tree, Abar, Bbar, Zr, Us.reshape(N, m))
        free = tree.Phi @ z + np.einsum("sij,sj->si", tree.Go, e) + dev - Zs  # (S, N nz)
        f = tree.M1 @ free.ravel() - tree.RT @ Us
        const = _weighted(free, tree) / S + float(Us @ tq.Rbar @ Us)
        if tree.du > 0:
            f[:m] -= tree.scale * tree.du * np.asarray(ctx.u_prev, float)
            const += tree.du * float(ctx.u_prev @ ctx.u_prev)
        h, fixed = _rhs(tree, z, e, dev)
        initvals = None
        if self.warm_start and self._theta is not None:
            initvals = self._theta
        if fixed > FEAS_TOL * max(1.0, float(np.abs(h).max()) if h is not None else 1.0):
            out = QPOutcome(None, "infeasible", 0.0,
                            error=f"output bound violated whatever the input (by {fixed:.3g})")
        else:
            problem = tq.problem
            problem.q, problem.h = f, h
            out = (tq.direct.solve(problem, initvals) if tq.direct is not None
                   else solve_qp(problem, self.backend, initvals, self.options))
        info.update({"scenarios": S, "tree_inputs": tree.n_theta,
                     "warm_started": initvals is not None})
        if out.x is not None:
            theta = out.x
            self._theta = theta
            plan = theta.reshape(-1, m)[tree.T0].ravel()
            self._plan, self._age = plan, 0
            info.update({"objective": float(theta @ tree.H @ theta + 2 * f @ theta) / tree.scale
                         + const, "fallback": None})
            return ControlResult(self._clip(theta[:m]), "optimal", out.solve_time_s,
                                 out.iterations, None, vertex_set=mode.name,
                                 info=info, event=info.get("event"))
        self._theta = None
        if self._plan is not None and self._age < N - 1:
            self._plan = np.concatenate([self._plan[m:], self._plan[-m:]])
            self._age += 1
            u, how = self._clip(self._plan[:m]), "shifted_plan"
        else:
            self._plan = None
            u, how = self._clip(np.asarray(ctx.u_prev, float)), "saturated_previous"
        info.update({"objective": float("nan"), "fallback": how, "error": out.error,
                     "backend_status": out.backend_status})
        return ControlResult(u, out.status, out.solve_time_s, out.iterations, None,
                             vertex_set=mode.name, info=info, error=out.error,
                             solver_status=out.backend_status, event=info.get("event"))

    def reset(self) -> None:
        self._plan, self._age, self._theta = None, 0, None
        self._keeper.reset()
        if self._loe is not None:
            self._loe.reset()

    def info(self) -> ControllerInfo:
        return ControllerInfo(solver=self.backend, route=self.route)

    def describe(self) -> dict:
        s = self.settings
        t = self._trees[0]
        return {
            "controller": self.name,
            "formulation": "multi-stage scenario-tree MPC, mean of the scenario costs, robust "
                           "constraints (docs/methods.md)",
            "backend": self.backend, "solver_options": dict(self.options),
            "qp_route": self.route,
            "horizon": int(s.horizon), "robust_horizon": int(s.robust_horizon),
            "scenarios_per_tree": [tr.S for tr in self._trees],
            "tree_inputs_per_tree": [tr.n_theta for tr in self._trees],
            "vertex_set": "every rule's vertices" if self._fuzzy else "the current mode's "
                          "vertices",
            "fault_corners": bool(s.fault_corners), "terminal": s.terminal,
            "target": self.target, "target_setting": self.target_setting,
            "loe_target": None if self._loe is None else self._loe.describe(),
            "du_weight": float(s.du_weight), "warm_start": self.warm_start,
            "delay_model": {"kind": "augmented (nominal delay)", "state_dim": t.nz}
            if self._delayed else {"kind": "none"},
            "failure_fallback": "previous plan (first scenario) shifted by one step, else "
                                "previous input saturated to the bounds",
        }


@dataclass(frozen=True, eq=False)
class _TreeQP:
    """What a tree's steps share: the QP object (q, h replaced per step), kron(I_N, R0),
    and the prepared direct QP (None: through qpsolvers)."""

    problem: qpsolvers.Problem
    Rbar: np.ndarray
    direct: Any

    @classmethod
    def of(cls, tree: Tree, sparse: bool, direct_backend: str | None,
           options: Mapping[str, Any]) -> _TreeQP:
        P = spa.csc_matrix(tree.H) if sparse else tree.H
        G = None if tree.G is None else (spa.csc_matrix(tree.G) if sparse else tree.G)
        problem = qpsolvers.Problem(P, np.zeros(tree.n_theta), G,
                                    None if G is None else np.zeros(G.shape[0]), None, None,
                                    tree.lb, tree.ub)
        direct = None if direct_backend is None else prepared_qp(direct_backend, problem,
                                                                 options)
        return cls(problem, np.kron(np.eye(tree.N), tree.R0), direct)


def _weighted(free: np.ndarray, tree: Tree) -> float:
    """sum_s e_s' Qbar_s e_s over the scenarios' free responses."""
    F = free.reshape(tree.S, tree.N, tree.nz)
    return float(np.einsum("sni,snij,snj->", F, tree.Qb, F))


@register("robust-qp-mpc", settings=RobustQPSettings, aliases=("robust_qp_mpc",))
def build(scenario: Scenario) -> RobustQPMPC:
    """Registry factory."""
    return RobustQPMPC(scenario)
