"""HFTPC: online robust min-max MPC by LMIs (Kothare 1996) with fault-triggered vertex sets.

docs/formulations.md sections 2-5. Each step minimises an upper bound gamma on the worst-case
infinite-horizon cost over the current vertex set (polytope.py) at the current deviation from
the tracking target, and applies u = u_ss + F (x_hat - x_ss) + u_comp with F = Y Q^-1. Before
the fault detector fires the healthy set is used; afterwards the set with the LOE corners and
the estimated-fault compensation u_comp = -B^+ E f_a_hat (Algorithm 3.2, soundly). Every solve
is checked in numpy (certificate.py) and an uncertified gain is never applied.

One problem is built per vertex set with cvxpy Parameters (DPP) and re-solved each step
(lmi_problem.py): with Clarabel directly from its prebuilt cone program (backend "direct", the
default), or through cvxpy. It is solved in coordinates scaled by s = ||x|| so that it stays
conditioned near the target (the LMIs are homogeneous: F is unchanged and gamma = s^2
gamma_scaled), and inside lmi_problem also per state component and in gamma.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from hftpc_bench.backends.sdp import check_sdp_solver
from hftpc_bench.controllers.base import ControlContext, ControlResult
from hftpc_bench.controllers.common import BlendKeeper, current_mode, tracking_target
from hftpc_bench.controllers.hftpc.certificate import Certificate, LMIData, LMIStructure, certify
from hftpc_bench.controllers.hftpc.lmi_problem import (
    SOLVER_TIME_LIMIT_KEY,
    KothareProblem,
    SolveOutcome,
    settle_gc,
)
from hftpc_bench.controllers.hftpc.polytope import (
    VertexSet,
    build_vertex_set,
    has_fault_corners,
    lmi_state,
    resolve_method,
)
from hftpc_bench.controllers.hftpc.settings import HFTPCSettings
from hftpc_bench.controllers.registry import register
from hftpc_bench.controllers.trajectory import TrajectoryMap, TrajectoryMaps, resolve_target
from hftpc_bench.errors import DesignError
from hftpc_bench.model.records import ControllerModel, Mode, Scenario
from hftpc_bench.model.references import reference_value
from hftpc_bench.model.switching import ModeSelector
from hftpc_bench.model.systems import uncontrollable_modes, unobservable_modes

AT_TARGET_NORM = 1e-9  # below this deviation norm the last gain is kept (nothing to solve)
# Options tried in turn for one solver before the configured fallback solver. Clarabel first
# without chordal decomposition (these small dense LMIs do not decompose; it only costs) and
# without its Ruiz equilibration: a PSD cone can only be scaled as a whole, which undoes the
# scaling lmi_problem applies inside the cones (measured on the pendulum's L-K problem: with
# equilibration NumericalError after 11-13 iterations, without it solved in ~20). The data
# are then updated in place from step to step. The duality gap is asked to 1e-7 (relative
# and absolute; Clarabel's default 1e-8): gamma is then within 1e-7 of its optimum and the
# pendulum's solves take 23 instead of 25 iterations (median, 25 captured steps); feasibility
# keeps Clarabel's 1e-8. No iterative refinement of the KKT solves: same iteration counts,
# gammas and certificates on every shipped problem, 15-45 % less time per solve (its
# accuracy is what the numpy certificate checks). If that attempt fails, once more with
# Clarabel's defaults (equilibration, refinement, chordal decomposition) from a fresh object.
CLARABEL_FIRST = {"chordal_decomposition_enable": False, "equilibrate_enable": False,
                  "tol_gap_rel": 1e-7, "tol_gap_abs": 1e-7,
                  "iterative_refinement_enable": False}
SOLVER_ATTEMPTS: dict[str, tuple[dict, ...]] = {"clarabel": (CLARABEL_FIRST, {})}


# ----------------------------------------------------------------------------------------
# weights and the parametrised problem
# ----------------------------------------------------------------------------------------


def weight_factor(M: np.ndarray, rel_tol: float = 1e-12) -> np.ndarray:
    """A factor L (r x n) with L'L = M, zero rows dropped; for singular weights like C'C.

    An all-zero weight gives one zero row, so the LMI keeps its shape.
    """
    M = 0.5 * (np.asarray(M, float) + np.asarray(M, float).T)
    lam, V = np.linalg.eigh(M)
    keep = lam > rel_tol * max(float(lam.max(initial=0.0)), 0.0)
    if not np.any(keep):
        return np.zeros((1, M.shape[0]))
    return (np.sqrt(lam[keep])[:, None] * V[:, keep].T)


def lmi_state_weight(model: ControllerModel, vset: VertexSet) -> np.ndarray:
    """Factor of the state weight on the LMI's state (Q0 on x, zero on delayed copies)."""
    Wh = weight_factor(model.Q0)
    if vset.method == "augmented":
        Wh = np.hstack([Wh, np.zeros((Wh.shape[0], vset.nz - Wh.shape[1]))])
    return Wh


def lmi_structure(model: ControllerModel, vset: VertexSet, nested: bool = False) -> LMIStructure:
    b = model.bounds
    u_rows = tuple(int(i) for i in np.flatnonzero(np.isfinite(b.u_min) | np.isfinite(b.u_max)))
    y_rows = tuple(int(i) for i in np.flatnonzero(np.isfinite(b.y_min) | np.isfinite(b.y_max)))
    if vset.method == "lk" and y_rows and vset.d_min == 0:
        raise DesignError("output bounds with the Lyapunov-Krasovskii delay method need "
                          "d_min >= 1 (the delayed state must be one of the stored past "
                          "states); use delay_method 'augmented'")
    return LMIStructure(vset, lmi_state_weight(model, vset), weight_factor(model.R0), u_rows,
                        y_rows, nested)


def solver_attempts(solver: str, fallback: str | None = None,
                    extra: dict[str, dict] | None = None) -> list[tuple[str, dict, bool, bool]]:
    """(solver, options, warm start, is the fallback) in the order they are tried."""
    names = [solver] + ([fallback] if fallback and fallback != solver else [])
    out = []
    for k, name in enumerate(names):
        for i, opts in enumerate(SOLVER_ATTEMPTS.get(name, ({},))):
            out.append((name, {**opts, **(extra or {}).get(name, {})}, i == 0, k > 0))
    return out


@dataclass
class CertifiedSolve:
    """The result of `certified_solve`: the outcome used, its certificate, and how."""

    outcome: SolveOutcome
    cert: Certificate | None
    accepted: bool  # a certified solve that may be applied
    fell_back: bool  # it came from the fallback solver
    tried: list[str]  # "solver:status" of every attempt
    certify_s: float = 0.0  # time spent in the numpy certificate (all attempts)

    @property
    def inaccurate(self) -> bool:
        """Accepted although the solver said "optimal_inaccurate" (the certificate holds)."""
        return self.accepted and self.outcome.status != "optimal"


def acceptable(out: SolveOutcome, cert: Certificate | None, accept_inaccurate: bool) -> bool:
    """Status "optimal" (or, if allowed, "optimal_inaccurate") AND the certificate holds."""
    ok_status = out.status == "optimal" or (accept_inaccurate and
                                            out.status == "optimal_inaccurate")
    return bool(ok_status and out.solution is not None and cert is not None and cert.certified)


def certified_solve(prob: KothareProblem, data: LMIData,
                    attempts: list[tuple[str, dict, bool, bool]], tol: float,
                    time_limit_s: float | None = None, accept_inaccurate: bool = False,
                    backend: str = "auto") -> CertifiedSolve:
    """Try each attempt until one is acceptable (solver status AND numpy certificate).

    The outcome's times and iterations add up every attempt. Without an acceptable solve,
    the first attempt's outcome is returned (the configured solver's own answer).
    `time_limit_s` is the budget of the whole step: each attempt gets what is left of it,
    and none is started once it is spent (a real-time step has one deadline, not one per
    attempt).
    """
    first: tuple[SolveOutcome, Certificate | None] | None = None
    spent = [0.0, 0.0, 0]
    tried: list[str] = []
    chosen, fell_back = None, False
    t_start = time.perf_counter()
    certify_s = 0.0
    for name, opts, warm, is_fallback in attempts:
        budget = None
        if time_limit_s is not None:
            budget = time_limit_s - (time.perf_counter() - t_start)
            if budget <= 0 and first is not None:
                tried.append(f"{name}:skipped_no_time_left")
                break
            budget = max(budget, 1e-4)
        out = prob.solve(data, name, budget, opts, warm_start=warm, backend=backend)
        t_cert = time.perf_counter()
        cert = certify(prob.struct, out.solution, data, tol, radii="rejected") \
            if out.solution else None
        certify_s += time.perf_counter() - t_cert
        spent[0] += out.solve_time_s
        spent[1] += out.wall_s
        spent[2] += max(out.iterations, 0)
        tried.append(f"{name}:{out.status}")
        if first is None:
            first = (out, cert)
        if acceptable(out, cert, accept_inaccurate):
            chosen, fell_back = (out, cert), is_fallback
            break
    out, cert = chosen or first  # type: ignore[misc]
    out.solve_time_s, out.wall_s, out.iterations = spent[0], spent[1], spent[2]
    return CertifiedSolve(out, cert, chosen is not None, fell_back, tried, certify_s)


# ----------------------------------------------------------------------------------------
# data of one step (scaling, deviation coordinates)
# ----------------------------------------------------------------------------------------


def lk_weights(d_min: int, d_max: int) -> np.ndarray:
    """n_j = 1 + max(0, d_max - max(j, d_min)), j = 1..d_max: how often x(k-j) enters V."""
    return np.array([1 + max(0, d_max - max(j, d_min)) for j in range(1, d_max + 1)], float)


def scaled_data(struct: LMIStructure, dev_hist: np.ndarray, v_max: np.ndarray,
                w_max: np.ndarray, Q_prev: np.ndarray | None = None
                ) -> tuple[LMIData, float]:
    """The problem data at a deviation history (rows x(k), x(k-1), ...), scaled by its norm.

    Returns (data, s). v_max / w_max: bounds of the bounded inputs / outputs (deviation).
    """
    vs = struct.vset
    hist = np.asarray(dev_hist, float)
    x = lmi_state(vs, hist)
    if vs.method == "lk":
        nj = lk_weights(vs.d_min, vs.d_max)
        G = (hist[1:vs.d_max + 1] * np.sqrt(nj)[:, None]).T  # (n, d_max)
        s = float(np.linalg.norm(np.concatenate([x, G.ravel()])))
    else:
        G = None
        s = math.sqrt(float(x.dot(x)))  # = np.linalg.norm(x), without its dispatch
    sd = max(s, 1e-300)
    u_inv = sd / np.asarray(v_max, float)
    y_inv = sd / np.asarray(w_max, float)
    data = LMIData(x / sd, u_inv, y_inv, None if G is None else G / sd,
                   None if Q_prev is None else Q_prev / sd ** 2)
    return data, s


def initial_operating_point(scenario: Scenario) -> tuple[np.ndarray, Mode, np.ndarray,
                                                         np.ndarray, np.ndarray]:
    """(mode weights, mode, reference, x_ss, u_ss) at t = 0 from the observer's x_hat(0)."""
    model = scenario.model
    x0 = np.asarray(scenario.x0_hat, float)
    sel = ModeSelector(model.switching, len(model.modes))
    weights = sel.weights(0.0, x0, model.modes[0].C @ x0)
    mode = current_mode(model, weights)
    r0 = np.array([reference_value(rs, 0.0, scenario.model.switching)
                   for rs in scenario.references], float)
    x_ss, u_ss = tracking_target(model, mode, r0, None)
    return weights, mode, r0, x_ss, u_ss


def deviation_bounds(model: ControllerModel, struct: LMIStructure, mode: Mode, center_u: np.ndarray,
                     x_ss: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Symmetric bounds of the bounded inputs / outputs around the operating point."""
    b = model.bounds
    ur, yr = struct.u_index, struct.y_index
    cu = center_u[ur]
    v = np.minimum(b.u_max[ur] - cu, cu - b.u_min[ur])
    if not yr.size:
        return v, np.zeros(0)
    y_ss = mode.C[yr] @ x_ss
    w = np.minimum(b.y_max[yr] - y_ss, y_ss - b.y_min[yr])
    return v, w


class TargetCache:
    """tracking_target(mode, r) without a least-squares solve per step.

    The target is affine in r for a given mode, so for the model's own modes (switched
    systems) it is probed once and checked at a random point; a map that is not affine is
    evaluated every step. Also caches pinv(B) of each mode for the fault compensation.

    T-S models: `mode_for(weights)` blends the rules, and keeps that blend while no
    membership has moved by more than `reblend_tolerance` since it was made (0: a new blend
    every step), as qp-mpc keeps its blended prediction; the target of the kept blend at the
    last reference, and its pinv(B), are reused with it.
    """

    def __init__(self, model: ControllerModel, reblend_tolerance: float = 0.0) -> None:
        self.model = model
        self._maps: dict[int, tuple | bool] = {}
        self._pinv: dict[int, np.ndarray] = {}
        self._index = {id(md): i for i, md in enumerate(model.modes)}
        self._keeper = BlendKeeper(model, reblend_tolerance)
        self._blend: Mode | None = None  # the kept blend the two caches below belong to
        self._blend_target: tuple[bytes, tuple[np.ndarray, np.ndarray]] | None = None
        self._blend_pinv: np.ndarray | None = None

    @property
    def reblend_tolerance(self) -> float:
        return self._keeper.tolerance

    @property
    def blends(self) -> int:
        """Blended models made (for describe)."""
        return self._keeper.blends

    def mode_for(self, weights: np.ndarray) -> Mode:
        """current_mode(model, weights), with the blend kept within the tolerance."""
        mode, _ = self._keeper.mode_for(weights)
        if mode is not self._blend and self._key(mode) is None:  # a new blend
            self._blend = mode
            self._blend_target = self._blend_pinv = None
        return mode

    def _key(self, mode: Mode) -> int | None:
        i = self._index.get(id(mode))  # identity, not equality: a blend is never cached
        return i if i is not None and self.model.modes[i] is mode else None

    def __call__(self, mode: Mode, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = self._key(mode)
        if key is None:
            if mode is not self._blend:
                return tracking_target(self.model, mode, r, None)
            rb = np.asarray(r, float).tobytes()
            got = self._blend_target
            if got is None or got[0] != rb:
                got = self._blend_target = (rb, tracking_target(self.model, mode, r, None))
            x_ss, u_ss = got[1]
            return x_ss.copy(), u_ss.copy()
        aff = self._maps.get(key)
        if aff is None:
            q = len(self.model.tracked)
            x0, u0 = tracking_target(self.model, mode, np.zeros(q), None)
            cols = [tracking_target(self.model, mode, np.eye(q)[j], None) for j in range(q)]
            Lx = np.column_stack([c[0] - x0 for c in cols]) if q else np.zeros((len(x0), 0))
            Lu = np.column_stack([c[1] - u0 for c in cols]) if q else np.zeros((len(u0), 0))
            rt = np.random.default_rng(7).standard_normal(q)
            xt, ut = tracking_target(self.model, mode, rt, None)
            ok = np.allclose(x0 + Lx @ rt, xt, rtol=1e-9, atol=1e-12) and np.allclose(
                u0 + Lu @ rt, ut, rtol=1e-9, atol=1e-12)
            aff = self._maps[key] = (x0, Lx, u0, Lu) if ok else False
        if aff is False:
            return tracking_target(self.model, mode, r, None)
        x0, Lx, u0, Lu = aff
        return x0 + Lx @ r, u0 + Lu @ r

    def pinv_B(self, mode: Mode) -> np.ndarray:
        key = self._key(mode)
        if key is None:
            if mode is not self._blend:
                return np.linalg.pinv(mode.B)
            if self._blend_pinv is None:
                self._blend_pinv = np.linalg.pinv(mode.B)
            return self._blend_pinv
        if key not in self._pinv:
            self._pinv[key] = np.linalg.pinv(mode.B)
        return self._pinv[key]


class TrajectoryTargets:
    """(x_r(0), u_r(0)) of the fault-free reference trajectory (trajectory.py) of a mode for
    a preview: the map's x(0), u(0) rows are kept once per (mode, preview length,
    trajectory.TrajectoryMaps) and a step is one small product. Fault-free because hftpc
    adds u_comp = -B^+ E f_hat itself (counted once)."""

    MAX_MAPS = 16  # T-S blends come and go: keep the cache small

    def __init__(self, model: ControllerModel) -> None:
        self.model = model
        self._maps = TrajectoryMaps(model, with_fault=False, max_maps=self.MAX_MAPS,
                                    prepare=self._rows)

    @staticmethod
    def _rows(tm: TrajectoryMap, mode: Mode) -> tuple[np.ndarray, np.ndarray]:
        K, _, k0 = tm.rows(z_stages=(0,), u_stages=(0,))
        keep = np.r_[0:mode.n, tm.nz:tm.nz + mode.m]  # x(0) and u(0)
        return np.ascontiguousarray(K[keep]), k0[keep]

    @property
    def built(self) -> int:
        return self._maps.built

    def __call__(self, mode: Mode, preview: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        K, k0 = self._maps.get(mode, preview.shape[0])
        v = K @ preview.ravel()
        v += k0
        n = mode.n
        return v[:n], v[n:]


def _fmt_eig(lam: complex) -> str:
    if abs(lam.imag) < 1e-9:
        return str(round(lam.real, 4))
    return f"{lam.real:.4g}{lam.imag:+.4g}j"


# ----------------------------------------------------------------------------------------
# the controller
# ----------------------------------------------------------------------------------------


class HFTPC:
    """Online LMI min-max MPC with a fault-triggered switch of the vertex set."""

    name = "hftpc"

    def __init__(self, scenario: Scenario, design: bool = True) -> None:
        t0 = time.perf_counter()
        self.scenario = scenario
        self.model = scenario.model
        self.settings: HFTPCSettings = scenario.settings_of("hftpc")
        st = self.settings
        self.solver = check_sdp_solver(st.sdp_solver)
        self.fallback = check_sdp_solver(st.fallback_solver) if st.fallback_solver else None
        self.method = resolve_method(self.model, st.delay_method)
        self.use_fault_corners = bool(st.fault_corners and has_fault_corners(self.model))
        self.solver_options: dict[str, dict] = {}  # extra per-solver options (tests, tuning)
        self._problems: dict[tuple, KothareProblem] = {}
        self.operation = "all-modes"
        self.design_notes: list[str] = []
        self.uncertifiable_modes: dict[int, str] = {}
        self.design_gamma = float("nan")
        self.design_certified: bool | None = None
        self._F: np.ndarray | None = None  # last certified gain
        self._last_faulty = False  # Algorithm 3.2 starts on the healthy set
        self._design_at_x0 = True
        self.counts = {"steps": 0, "solves": 0, "failed": 0, "uncertified": 0, "fallback": 0,
                       "over_budget": 0}
        # the solver calls' largest overrun of time_limit_s in a step: a solver checks its limit
        # between iterations and a call cannot be interrupted, so the budget can be exceeded
        # by up to one iteration (docs/methods.md); the overrun is recorded, not hidden
        self.max_over_budget_s = 0.0
        self._design_out_of_time = False
        self._targets = TargetCache(self.model, st.reblend_tolerance)
        # "auto": the reference trajectory for smooth references, the static target otherwise
        self.target = resolve_target(st.target, scenario.references)
        self._trajectory = TrajectoryTargets(self.model) if self.target == "trajectory" else None
        self._ref_past: list[np.ndarray] = []  # x_r(0) of the last d_max steps, newest first
        self._one_hot = self.model.switching.kind != "fuzzy" or len(self.model.modes) == 1
        if design:
            self.design_check()
            settle_gc()
        self.design_s = time.perf_counter() - t0  # construction: problems, design solves

    # -- vertex sets and problems ------------------------------------------------------

    def problem(self, faulty: bool, modes: tuple[int, ...] | None) -> KothareProblem:
        """The (cached) problem of a vertex set; built on first use."""
        key = (bool(faulty), modes)
        if key not in self._problems:
            vs = build_vertex_set(self.model, modes, faulty=faulty, method=self.method,
                                  reduce_delay=self.settings.delay_reduce)
            self._problems[key] = KothareProblem(lmi_structure(self.model, vs))
        return self._problems[key]

    def _active_key(self, ctx: ControlContext) -> tuple[bool, tuple[int, ...] | None]:
        faulty = bool(ctx.fault_detected and self.use_fault_corners)
        modes = None if self.operation == "all-modes" else (ctx.mode,)
        return faulty, modes

    # -- one certified solve -------------------------------------------------------------

    def _attempts(self) -> list[tuple[str, dict, bool, bool]]:
        return solver_attempts(self.solver, self.fallback, self.solver_options)

    def solve_certified(self, prob: KothareProblem, data: LMIData) -> CertifiedSolve:
        """One certified solve with this controller's solvers and settings."""
        return certified_solve(prob, data, self._attempts(), self.settings.certificate_tol,
                               self.settings.time_limit_s,
                               self.settings.accept_certified_inaccurate,
                               self.settings.backend)

    # -- design time -------------------------------------------------------------------

    def _design_history(self, struct: LMIStructure) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        _, mode, _, x_ss, u_ss = initial_operating_point(self.scenario)
        dev = np.asarray(self.scenario.x0_hat, float) - x_ss
        self._design_at_x0 = bool(np.linalg.norm(dev) >= AT_TARGET_NORM)
        if not self._design_at_x0:
            dev = np.eye(self.model.n)[0]
        hist = np.tile(dev, (self.model.delay.d_max + 1, 1))
        v, w = deviation_bounds(self.model, struct, mode, u_ss, x_ss)
        return hist, v, w

    def _design_solve(self, faulty: bool, modes: tuple[int, ...] | None
                      ) -> tuple[bool, str, float]:
        prob = self.problem(faulty, modes)
        hist, v, w = self._design_history(prob.struct)
        if (v <= 0).any() or (w <= 0).any():
            return False, "the target at t = 0 leaves no room inside the bounds", float("nan")
        data, s = scaled_data(prob.struct, hist, v, w)
        hint = prob.gamma_hint
        res = self.solve_certified(prob, data)
        if not res.accepted and prob.gamma_hint != hint:
            # the cold start scales the cost rows for gamma ~ 1 (no earlier solve to take
            # the scale from); once a solve has found gamma's size, solve again with the
            # rows scaled by it, as every online step is (measured on the Cuzzola
            # spring-mass case: a cold point at gamma 275.39 that the certificate rejects,
            # then 279.65, certified)
            res = self.solve_certified(prob, data)
        out, cert = res.outcome, res.cert
        if res.accepted:
            return True, "certified", out.solution.gamma * s ** 2
        if cert is not None and not cert.certified:
            return False, f"no certified solution ({cert.reason})", float("nan")
        if self.out_of_time(out):
            return False, self.out_of_time_words(out), float("nan")
        return False, f"{out.solver} returned '{out.status}'", float("nan")

    def out_of_time(self, out: SolveOutcome) -> bool:
        """The solver stopped at the step's time_limit_s (not an infeasible problem)."""
        lim = self.settings.time_limit_s
        return lim is not None and out.status == "user_limit" and out.wall_s >= lim

    def out_of_time_words(self, out: SolveOutcome) -> str:
        """Why a solve ran out of time, in the terms that tell a user what to change."""
        lim = float(self.settings.time_limit_s or math.nan)
        it = max(out.iterations, 0)
        setup = out.setup_s if math.isfinite(out.setup_s) else 0.0
        per = (out.solve_time_s - setup) / it if it else math.nan
        words = (f"{out.solver} ran out of the step's time_limit_s of {lim:g} s after {it} "
                 f"interior-point iteration(s) in {out.wall_s:.3g} s")
        if per > lim:
            return words + (f" ({per:.3g} s per iteration: the solver checks its limit between "
                            "iterations, and one iteration takes longer than the budget, so "
                            "no step can finish in time; raise time_limit_s or make the "
                            "problem smaller)")
        return words

    def _structural_problems(self) -> dict[int, tuple[str, bool]]:
        """Modes with an uncontrollable eigenvalue |lambda| >= 1: (plain words, weighted).

        weighted: the state weight sees the mode (it is observable through Wx^1/2), so the
        cost bound of any min-max over a set containing this mode is infinite.
        """
        found: dict[int, tuple[str, bool]] = {}
        for i, md in enumerate(self.model.modes):
            vs = build_vertex_set(self.model, (i,), faulty=False, method=self.method,
                                  reduce_delay=self.settings.delay_reduce)
            Wh = lmi_state_weight(self.model, vs)
            for j in range(vs.size):
                A = vs.A[j] + (vs.Ad[j] if vs.method == "lk" else 0.0)
                bad = [lam for lam in uncontrollable_modes(A, vs.B[j]) if abs(lam) >= 1 - 1e-9]
                if not bad:
                    continue
                hidden = unobservable_modes(A, Wh)
                weighted = [lam for lam in bad if not any(abs(lam - h) < 1e-6 for h in hidden)]
                lam = (weighted or bad)[0]
                msg = (f"mode {i + 1} ({md.name}) is not stabilizable: eigenvalue "
                       f"{_fmt_eig(lam)} is uncontrollable")
                msg += (" and carries a positive state weight" if weighted else
                        " (it carries no state weight, so the cost can stay finite)")
                found[i] = (msg, bool(weighted))
                break
        return found

    def design_check(self) -> None:
        """Design-time feasibility: stabilizability per mode and one solve at x_hat(0).

        Chooses all-modes or per-mode operation (Algorithm 3.1) and writes plain-words
        design notes; raises DesignError when infeasible and the per-mode remedy is off.
        """
        model = self.model
        n_modes = len(model.modes)
        structural = self._structural_problems()
        weighted = {i: msg for i, (msg, w) in structural.items() if w}
        self.design_notes += [msg for msg, w in structural.values() if not w]
        ok, why, gam = self._design_solve(False, None)
        self._design_out_of_time = why.startswith(f"{self.solver} ran out of")
        self.design_certified, self.design_gamma = ok, gam
        if not ok:
            what = ("both modes" if n_modes == 2 else f"all {n_modes} modes") if n_modes > 1 \
                else "the model"
            parts = list(weighted.values())
            where = "x̂(0)" if self._design_at_x0 else "a unit state (x̂(0) is at the target)"
            parts.append(f"the LMI over {what} is not solved at {where}: {why}"
                         if self._design_out_of_time else
                         f"the LMI over {what} is infeasible at {where}: {why}")
            if not self.settings.per_mode_remedy:
                raise DesignError("; ".join(parts) + "; per_mode_remedy is off, so hftpc "
                                  "cannot be designed for this scenario")
            if n_modes > 1:
                self.operation = "per-mode"
                parts.append("remedy: per-mode solve (Algorithm 3.1): each step solves the "
                             "min-max over the vertices of the active mode only")
                for i in range(n_modes):
                    label = f"mode {i + 1} ({model.modes[i].name})"
                    if i in weighted:
                        self.uncertifiable_modes[i] = weighted[i]
                        parts.append(f"{label} cannot be certified at all: its steps are "
                                     "counted as uncertified and keep the previous certified "
                                     "gain")
                        continue
                    ok_i, why_i, _ = self._design_solve(False, (i,))
                    if not ok_i:
                        parts.append(f"{label} alone is not certified at x̂(0) ({why_i}); it "
                                     "is retried every step")
            else:
                parts.append("steps without a certified solution keep the previous certified "
                             "gain (or apply the saturated steady-state input)")
            self.design_notes.append("; ".join(parts))
        if self.use_fault_corners:
            subsets: list[tuple[int, ...] | None] = (
                [None] if self.operation == "all-modes"
                else [(i,) for i in range(n_modes) if i not in self.uncertifiable_modes])
            for modes in subsets:
                ok_f, why_f, _ = self._design_solve(True, modes)
                if not ok_f:
                    vs = self.problem(True, modes).struct.vset
                    self.design_notes.append(
                        f"the faulty vertex set '{vs.name}' ({vs.size} vertices, with the LOE "
                        f"corners) is not certified at x̂(0) ({why_f}); after a detected "
                        "fault, steps without a certified solution keep the previous "
                        "certified gain")

    # -- per step ----------------------------------------------------------------------

    def _compensation(self, mode: Mode, ctx: ControlContext) -> np.ndarray:
        if not self.settings.compensate:
            return np.zeros(self.model.m)
        fa = np.asarray(ctx.fa_hat, float).reshape(-1)
        if fa.size == 0 or not fa.any():
            return np.zeros(self.model.m)
        return -self._targets.pinv_B(mode) @ (mode.E @ fa)

    def _deviation_history(self, ctx: ControlContext, x_ss: np.ndarray) -> np.ndarray:
        """Rows x_hat(k-j) - target(k-j), j = 0..d_max: a static target is the same for
        every row; a trajectory's is x_r(0) of step k-j (its past, as it was followed)."""
        d = self.model.delay.d_max
        hist = np.asarray(ctx.x_hist, float).reshape(-1, self.model.n)
        if hist.shape[0] < d + 1:  # pad with the oldest known estimate
            base = hist if hist.size else np.asarray(ctx.x_hat, float)[None]
            hist = np.vstack([base, np.repeat(base[-1:], d + 1 - base.shape[0], axis=0)])
        if self._trajectory is None:
            return hist[:d + 1] - x_ss
        past = [x_ss] + self._ref_past
        past += [past[-1]] * (d + 1 - len(past))  # before the first step: held at x_r(0)
        self._ref_past = past[:d]
        return hist[:d + 1] - np.array(past[:d + 1])

    @staticmethod
    def _preview(ctx: ControlContext) -> np.ndarray:
        preview = ctx.reference_preview
        if preview is None or len(preview) == 0:
            return np.atleast_2d(np.asarray(ctx.reference, float))
        return np.asarray(preview, float)

    def _apply(self, F: np.ndarray | None, vs: VertexSet, dev_hist: np.ndarray,
               center: np.ndarray) -> np.ndarray:
        u = center if F is None else center + F @ lmi_state(vs, dev_hist)
        b = self.model.bounds
        return np.minimum(np.maximum(u, b.u_min), b.u_max)  # np.clip, without its overhead

    def step(self, ctx: ControlContext) -> ControlResult:
        t_start = time.perf_counter()
        self.counts["steps"] += 1
        faulty, modes = self._active_key(ctx)
        prob = self.problem(faulty, modes)
        vs = prob.struct.vset
        info: dict[str, Any] = {}
        if faulty != self._last_faulty:
            info["event"] = "switched_to_faulty_set" if faulty else "switched_to_healthy_set"
        self._last_faulty = faulty
        mode_i = ctx.mode
        # switched systems: one-hot weights name the mode (what blend_modes would return)
        mode = (self.model.modes[mode_i] if self._one_hot
                else self._targets.mode_for(ctx.mode_weights))
        if self._trajectory is None:
            x_ss, u_ss = self._targets(mode, np.asarray(ctx.reference, float))
        else:  # x_ss, u_ss: the trajectory's x_r(0), u_r(0) from here on
            x_ss, u_ss = self._trajectory(mode, self._preview(ctx))
        u_comp = self._compensation(mode, ctx)
        center = u_ss + u_comp
        info["u_comp"] = u_comp.tolist()
        dev = self._deviation_history(ctx, x_ss)

        def result(u, status, *, certified, failed, gamma=float("nan"), solve_time=float("nan"),
                   iterations=-1, F=None):
            if failed:
                self.counts["failed"] += 1
            if certified is False:
                self.counts["uncertified"] += 1
            info.setdefault("F", None if F is None else np.asarray(F).ravel().tolist())
            info.setdefault("min_eig_rel", float("nan"))
            info.setdefault("spectral_radius_max", float("nan"))
            info["step_s"] = time.perf_counter() - t_start
            return ControlResult(np.asarray(u, float), status, solve_time, iterations, certified,
                                 gamma, failed, vs.name, info, event=info.get("event"),
                                 error=info.get("error"), gain=F,
                                 solver_status=info.get("solver_status") or None)

        v, w = deviation_bounds(self.model, prob.struct, mode, center, x_ss)
        if (v <= 0).any() or (w <= 0).any():
            return result(self._apply(None, vs, dev, center), "target_infeasible",
                          certified=False, failed=True)
        data, s = scaled_data(prob.struct, dev, v, w)
        if s < AT_TARGET_NORM:
            return result(self._apply(self._F, vs, dev, center), "at_target",
                          certified=True if self._F is not None else None, failed=False,
                          F=self._F)
        if self.operation == "per-mode" and mode_i in self.uncertifiable_modes:
            info["reason"] = self.uncertifiable_modes[mode_i]
            status = ("uncertified_kept_previous" if self._F is not None else "failed_no_gain")
            return result(self._apply(self._F, vs, dev, center), status, certified=False,
                          failed=True, F=self._F)
        self.counts["solves"] += 1
        res = self.solve_certified(prob, data)
        out, cert = res.outcome, res.cert
        info.update(solver=out.solver, solver_status=out.status, compile_s=out.compile_s,
                    setup_s=out.setup_s, solve_wall_s=out.wall_s, scale=s, attempts=res.tried,
                    certify_s=res.certify_s)
        if out.error:
            info["error"] = out.error
        lim = self.settings.time_limit_s
        if lim is not None and out.wall_s > lim:
            info["over_budget_s"] = out.wall_s - lim
            self.counts["over_budget"] += 1
            self.max_over_budget_s = max(self.max_over_budget_s, out.wall_s - lim)
        if cert is not None:
            info["min_eig_rel"] = cert.min_eig_rel
            info["spectral_radius_max"] = cert.spectral_radius_max
            if not cert.certified:
                info["certificate"] = cert.reason
        if res.accepted:
            F = out.solution.F
            self._F = F
            if res.fell_back:
                self.counts["fallback"] += 1
            status = ("fallback" if res.fell_back else "inaccurate_certified" if res.inaccurate
                      else "optimal")
            return result(self._apply(F, vs, dev, center), status, certified=True, failed=False,
                          gamma=out.solution.gamma * s ** 2, solve_time=out.solve_time_s,
                          iterations=out.iterations, F=F)
        if out.solution is not None and cert is not None and cert.q_min_eig > 0:
            info["rejected_F"] = out.solution.F.ravel().tolist()
        if self._F is None:
            status = "failed_no_gain"
        elif cert is not None and not cert.certified:
            status = "uncertified_kept_previous"
        else:
            status = "failed_kept_previous"
        return result(self._apply(self._F, vs, dev, center), status, certified=False, failed=True,
                      solve_time=out.solve_time_s, iterations=out.iterations, F=self._F)

    def _delay_state(self) -> str:
        vs = next(iter(self._problems.values())).struct.vset if self._problems else \
            build_vertex_set(self.model, None, method=self.method,
                             reduce_delay=self.settings.delay_reduce)
        if vs.method == "none":
            return "x(k) (no delay)"
        if vs.method == "lk":
            return (f"x(k); delays {vs.d_min}..{vs.d_max} through the Lyapunov-Krasovskii "
                    "functional")
        if vs.delay_keep is None:
            return f"full history [x(k); ...; x(k-{vs.d_max})] (nz = {vs.nz})"
        return (f"x(k) and components {list(vs.delay_keep)} of x(k-1)..x(k-{vs.d_max}) (the "
                f"ones Ad reads; nz = {vs.nz})")

    def describe(self) -> dict:
        sets = {p.struct.vset.name: p.struct.vset.size for p in self._problems.values()}
        return {
            "name": self.name,
            "settings": self.settings.model_dump(),
            "sdp_solver": self.solver,
            "fallback_solver": self.fallback,
            "backend": KothareProblem.backend_for(self.solver, self.settings.backend),
            "delay_method": self.method,
            "delay_state": self._delay_state(),
            "fault_corners_used": self.use_fault_corners,
            "operation": self.operation,
            "design_notes": list(self.design_notes),
            "design_gamma": self.design_gamma,
            "design_certified": self.design_certified,
            "uncertifiable_modes": sorted(i + 1 for i in self.uncertifiable_modes),
            "vertex_sets": sets,
            "design_s": self.design_s,
            "counts": dict(self.counts),
            "time_limit_s": self.settings.time_limit_s,
            "max_over_budget_s": self.max_over_budget_s,
            "reblend_tolerance": self._targets.reblend_tolerance,
            "blended_models": self._targets.blends,
            "target": self.target,
            "target_setting": self.settings.target,
            "trajectory_maps_built": 0 if self._trajectory is None else self._trajectory.built,
        }


@register("hftpc", settings=HFTPCSettings)
def build(scenario: Scenario) -> HFTPC:
    """Factory for the registry: design-time checks run here (may raise DesignError)."""
    return HFTPC(scenario)


__all__ = ["CLARABEL_FIRST", "HFTPC", "SOLVER_ATTEMPTS", "SOLVER_TIME_LIMIT_KEY",
           "CertifiedSolve",
           "KothareProblem", "SolveOutcome", "TargetCache", "TrajectoryTargets", "acceptable",
           "build",
           "certified_solve", "deviation_bounds", "initial_operating_point", "lk_weights",
           "lmi_state_weight", "lmi_structure", "scaled_data", "solver_attempts",
           "weight_factor"]
