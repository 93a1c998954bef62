"""Small MPC problems with known structure, and an independent cvxpy model of the QP-MPC.

The cvxpy model is *not* condensed: states are variables tied by the delayed dynamics
x+ = A x + Ad x(k-d) + B u + E fa + c written out step by step, so it checks the condensing,
the delay augmentation, the offsets and the target stacking of `qp_mpc` all at once.
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
from pathlib import Path

import cvxpy as cp
import numpy as np
import qpsolvers
import scipy.linalg as sla

from hftpc_bench.backends.qp_solve import solve_qp
from hftpc_bench.controllers.base import ControlContext
from hftpc_bench.controllers.common import tracking_target
from hftpc_bench.controllers.qp_mpc.problem import build_qp
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.errors import InputError
from hftpc_bench.model.records import (
    Bounds,
    ControllerModel,
    DelayBounds,
    Mode,
    Scenario,
    Switching,
    Vertex,
    frozen_array,
    with_settings,
)
from hftpc_bench.model.systems import blend_modes, delay_augment
from hftpc_bench.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[3]
KOTHARE = ROOT / "scenarios" / "validation" / "kothare1996_constrained.yaml"
INF = float("inf")


def base_scenario() -> Scenario:
    return load_scenario(KOTHARE)


def make_mode(A, B, C, Ad=None, E=None, c=None, name: str = "m") -> Mode:
    A = np.atleast_2d(np.asarray(A, float))
    B = np.asarray(B, float).reshape(A.shape[0], -1)
    C = np.atleast_2d(np.asarray(C, float))
    n = A.shape[0]
    Ad = np.zeros((n, n)) if Ad is None else np.asarray(Ad, float)
    E = B.copy() if E is None else np.asarray(E, float).reshape(n, -1)
    c = np.zeros(n) if c is None else np.asarray(c, float)
    fa = [frozen_array(v) for v in (A, B, C, Ad, E, c)]
    return Mode(name, *fa, (Vertex(fa[0], fa[1], fa[3]),))


def make_model(modes, Q0, R0, u_min=None, u_max=None, y_min=None, y_max=None,
               delay: tuple[int, int] = (0, 0), tracked=(0,),
               switching: Switching | None = None) -> ControllerModel:
    modes = tuple(modes) if isinstance(modes, (list, tuple)) else (modes,)
    m, p = modes[0].m, modes[0].p

    def vec(v, size, default):
        return frozen_array(np.full(size, default) if v is None else np.asarray(v, float))

    bounds = Bounds(vec(u_min, m, -INF), vec(u_max, m, INF), vec(y_min, p, -INF),
                    vec(y_max, p, INF))
    return ControllerModel(0.1, modes, DelayBounds(*delay), frozen_array(np.zeros(m)),
                           frozen_array(np.atleast_2d(Q0)), frozen_array(np.atleast_2d(R0)),
                           bounds, tuple(tracked), switching or Switching())


def scenario_with(model: ControllerModel, **settings) -> Scenario:
    """The kothare scenario carrying another controller model and QP-MPC settings."""
    base = base_scenario()
    return with_settings(dataclasses.replace(base, model=model), "qp-mpc",
                         **QPMPCSettings(**settings).model_dump())


def context(model: ControllerModel, x_hist, u_prev=None, preview=None, fa_hat=None,
            weights=None, k: int = 0) -> ControlContext:
    x_hist = np.atleast_2d(np.asarray(x_hist, float))
    m, q = model.m, len(model.tracked)
    preview = np.zeros((1, q)) if preview is None else np.atleast_2d(np.asarray(preview, float))
    if weights is None:
        weights = np.zeros(len(model.modes))
        weights[0] = 1.0
    return ControlContext(
        k=k, t=k * model.Ts, x_hat=x_hist[0].copy(), x_hist=x_hist,
        fa_hat=np.zeros(m) if fa_hat is None else np.asarray(fa_hat, float),
        fs_hat=np.zeros(model.p), mode_weights=np.asarray(weights, float),
        reference=preview[0].copy(), reference_preview=preview, fault_detected=False,
        u_prev=np.zeros(m) if u_prev is None else np.asarray(u_prev, float))


# ----------------------------------------------------------------------------- cvxpy


@dataclasses.dataclass
class Reference:
    U: np.ndarray  # (N, m)
    cost: float
    status: str


def cvxpy_mpc(model: ControllerModel, mode: Mode, x_hist, fa_hat, preview, u_prev,
              settings: QPMPCSettings) -> Reference:
    """The QP-MPC of docs/formulations.md section 7 written out in cvxpy, solved by Clarabel."""
    N, n, m = settings.horizon, mode.n, mode.m
    d_max = model.delay.d_max
    d = model.delay.nominal if d_max > 0 else 0
    x_hist = np.atleast_2d(np.asarray(x_hist, float))
    preview = np.atleast_2d(np.asarray(preview, float))
    fa_hat = np.asarray(fa_hat, float)
    A, Ad, B, C = (np.asarray(v, float) for v in (mode.A, mode.Ad, mode.B, mode.C))
    e = np.asarray(mode.E, float) @ fa_hat + np.asarray(mode.c, float)
    Q0, R0 = np.asarray(model.Q0, float), np.asarray(model.R0, float)

    X = cp.Variable((N, n))  # x_1 .. x_N
    U = cp.Variable((N, m))

    def x(i: int):
        return X[i - 1] if i >= 1 else x_hist[-i]

    L = preview.shape[0]
    targets = [tracking_target(model, mode, preview[min(i, L - 1)], fa_hat) for i in range(N + 1)]
    cons = []
    for i in range(N):
        cons.append(X[i] == A @ x(i) + Ad @ x(i - d) + B @ U[i] + e)
    b = model.bounds
    for j in range(m):
        if np.isfinite(b.u_max[j]):
            cons.append(U[:, j] <= b.u_max[j])
        if np.isfinite(b.u_min[j]):
            cons.append(U[:, j] >= b.u_min[j])
    for r in range(mode.p):
        if np.isfinite(b.y_max[r]):
            cons.append(X @ C[r] <= b.y_max[r])
        if np.isfinite(b.y_min[r]):
            cons.append(X @ C[r] >= b.y_min[r])

    cost = 0
    for i in range(1, N):
        cost += cp.quad_form(x(i) - targets[i][0], cp.psd_wrap(Q0))
    for i in range(N):
        cost += cp.quad_form(U[i] - targets[i][1], cp.psd_wrap(R0))
    if settings.du_weight > 0:
        prev = u_prev
        for i in range(N):
            cost += settings.du_weight * cp.sum_squares(U[i] - prev)
            prev = U[i]
    # terminal: the augmented state [x_N; ...; x_{N-d_max}] against its steady copy
    Abar, Bbar = delay_augment(A, Ad, B, d, d_max)
    Qt = np.zeros_like(Abar)
    Qt[:n, :n] = Q0
    P = Qt
    if settings.terminal == "dare":
        try:
            P = sla.solve_discrete_are(Abar, Bbar, Qt, R0)
        except (np.linalg.LinAlgError, ValueError):
            P = Qt
    zN = cp.hstack([x(N - j) for j in range(d_max + 1)])
    zs = np.tile(targets[N][0], d_max + 1)
    cost += cp.quad_form(zN - zs, cp.psd_wrap(0.5 * (P + P.T)))

    prob = cp.Problem(cp.Minimize(cost), cons)
    prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-11, tol_gap_rel=1e-11, tol_feas=1e-11,
               tol_ktratio=1e-9, max_iter=400)
    U_val = None if U.value is None else np.asarray(U.value)
    return Reference(U_val, float(prob.value) if prob.value is not None else np.nan,
                     prob.status)


def dlqr(A, B, Q, R) -> np.ndarray:
    P = sla.solve_discrete_are(A, B, Q, R)
    return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)


RTOL = 1e-5


def close_inputs(u, u_ref, scale: float) -> bool:
    """Relative agreement with an absolute floor of 1e-3 of the input scale."""
    return bool(np.all(np.abs(u - u_ref) <= RTOL * np.maximum(np.abs(u_ref), 1e-3 * scale)))


def feasibility(problem: qpsolvers.Problem, x: np.ndarray) -> float:
    """Max violation of lb <= x <= ub and G x <= h, by numpy only (not the module's helper)."""
    v = [0.0]
    if problem.lb is not None:
        v.append(np.max(problem.lb - x))
    if problem.ub is not None:
        v.append(np.max(x - problem.ub))
    if problem.G is not None:
        v.append(np.max(np.asarray(problem.G @ x) - problem.h))
    return float(max(v))


# ------------------------------------------------------------------ the QP cases


@dataclasses.dataclass
class Case:
    name: str
    model: object
    mode: object
    x_hist: np.ndarray
    fa_hat: np.ndarray
    preview: np.ndarray
    u_prev: np.ndarray
    settings: QPMPCSettings
    saturate: bool = False  # scale the state until an input bound is active


def _model_key(sc) -> str:
    md = sc.model
    parts = [np.asarray(v).tobytes() for mode in md.modes
             for v in (mode.A, mode.B, mode.C, mode.Ad, mode.E, mode.c)]
    parts += [np.asarray(v).tobytes() for v in (md.Q0, md.R0, md.bounds.u_max, md.bounds.y_max)]
    parts.append(repr((md.delay, sc.settings_of("qp-mpc"))).encode())
    return hashlib.sha256(b"".join(parts)).hexdigest()


def _reference_scale(sc) -> float:
    r = sc.references[0]
    vals = [r.value, r.final, 2 * r.amplitude, r.offset, *r.phase_values]
    return max([abs(v) for v in vals] + [0.1])


def saturating(case: Case) -> Case:
    """Scale the state up until an input bound is active at the optimum (if feasible)."""
    b = case.model.bounds
    for alpha in (1.2, 1.4, 2.0, 3.0, 5.0, 10.0, 20.0, 50.0):
        trial = dataclasses.replace(case, x_hist=alpha * case.x_hist)
        out = solve_qp(build_qp(trial.model, trial.mode, trial.x_hist, trial.fa_hat,
                                    trial.preview, trial.u_prev, trial.settings), "daqp")
        if out.x is None:  # e.g. an output bound that this state already breaks
            continue
        U = out.x.reshape(-1, case.mode.m)
        if np.any(np.isclose(U, b.u_max, atol=1e-9) | np.isclose(U, b.u_min, atol=1e-9)):
            return trial
    return case


def scenario_cases() -> list[Case]:
    """A few steps' QPs of every shipped scenario (one per distinct model and mode)."""
    files = [str(ROOT / "scenarios" / "validation" / "kothare1996_constrained.yaml")]
    files += sorted(glob.glob(str(ROOT / "scenarios" / "*.yaml")))
    cases, seen = [], set()
    rng = np.random.default_rng(7)
    for f in files:
        try:
            sc = load_scenario(f)
        except InputError:  # a scenario being edited elsewhere; its own tests say why
            continue
        key = _model_key(sc)
        if key in seen:
            continue
        seen.add(key)
        md, st = sc.model, sc.settings_of("qp-mpc")
        name = f.rsplit("/", 1)[-1].removesuffix(".yaml")
        modes = list(md.modes)
        if md.switching.kind == "fuzzy":
            modes = [blend_modes(md.modes, np.array([0.4, 0.6])), md.modes[0]]
        x0 = np.asarray(sc.x0, float)
        if not np.any(x0):
            x0 = rng.standard_normal(md.n)
        scale = max(1.0, float(np.abs(x0).max()))
        ub = np.where(np.isfinite(md.bounds.u_max), md.bounds.u_max, 1.0)
        q, d1, N = len(md.tracked), md.delay.d_max + 1, st.horizon
        r = _reference_scale(sc)
        previews = (np.full((N, q), r), r * np.outer(np.linspace(0, 1, N // 2), np.ones(q)),
                    np.zeros((N, q)))
        for i, mode in enumerate(modes):
            for j, preview in enumerate(previews):
                x = x0 if j != 1 else 0.5 * x0 + 0.05 * scale * rng.standard_normal(md.n)
                x_hist = np.vstack([x] + [x + 0.01 * scale * rng.standard_normal(md.n)
                                          for _ in range(d1 - 1)])
                fa = np.zeros(md.m) if j == 0 else 0.05 * ub * rng.standard_normal(md.m)
                case = Case(f"{name}:{mode.name}:{j}", md, mode, x_hist, fa, preview,
                            0.3 * ub * rng.uniform(-1, 1, md.m), st)
                cases.append(dataclasses.replace(case, saturate=j == 2))
                if i > 0 and j == 1:  # later modes: two QPs each
                    break
    return cases


def handmade_cases() -> list[Case]:
    """Delay, offsets and fault, du weight, output bounds, mixed input bounds."""
    A = [[1.0, 0.1], [0.0, 0.95]]
    Ad = [[0.0, 0.0], [0.05, -0.02]]
    B = [[0.0], [0.1]]
    m1 = make_mode(A, B, [[1.0, 0.0], [0.0, 1.0]], Ad=Ad, c=[0.002, -0.01], name="delayed")
    delayed = make_model(m1, np.diag([1.0, 0.1]), 0.05, u_min=[-1.0], u_max=[1.0],
                         y_min=[-np.inf, -0.4], y_max=[np.inf, 0.4], delay=(2, 2))
    m2 = make_mode([[1.1, 0.2], [0.0, 0.9]], [[0.1, 0.0], [0.05, 0.1]], [[1.0, 0.0]], name="mimo")
    mixed = make_model(m2, np.eye(2), np.diag([0.1, 0.2]), u_min=[-np.inf, -np.inf],
                       u_max=[0.5, np.inf], y_min=[-0.8], y_max=[0.8])
    kot = base_scenario().model
    kot_y = dataclasses.replace(kot, bounds=dataclasses.replace(
        kot.bounds, y_min=np.array([-np.inf, -0.3]), y_max=np.array([np.inf, 0.3])))
    ramp = np.linspace(0.0, 0.5, 12)[:, None]
    return [
        Case("delayed", delayed, m1, np.array([[1.5, 0.3], [1.45, 0.2], [1.4, 0.1]]),
             np.array([0.1]), ramp, np.array([0.2]), QPMPCSettings(horizon=15, du_weight=0.2)),
        Case("mixed-bounds", mixed, m2, np.array([[-0.7, 0.4]]), np.array([0.05, -0.02]),
             np.array([[0.3]]), np.zeros(2), QPMPCSettings(horizon=10)),
        Case("kothare-velocity", kot_y, kot.modes[0], np.array([[1.0, 0.0]]), np.zeros(1),
             np.zeros((20, 1)), np.zeros(1), QPMPCSettings(horizon=20)),
        Case("kothare-no-terminal", kot, kot.modes[0], np.array([[0.3, -0.2]]), np.zeros(1),
             np.full((20, 1), 0.1), np.zeros(1), QPMPCSettings(horizon=12, terminal="none")),
    ]


def run_loop(ctl, model, mode, x0, steps: int, preview=None, fa=None,
             plant_fault=None):
    """Plant x+ = A x + Ad x(k-d) + B u + E f + c with the controller's own model."""
    m = mode.m
    d_max = model.delay.d_max
    d = model.delay.nominal if d_max else 0
    hist = [np.asarray(x0, float)] * (d_max + 1)
    u = np.zeros(m)
    xs, us, results = [], [], []
    f_true = np.zeros(m) if plant_fault is None else np.asarray(plant_fault, float)
    for k in range(steps):
        ctx = context(model, np.array(hist[:d_max + 1]), u, preview, fa, k=k)
        res = ctl.step(ctx)
        u = res.u
        x = hist[0]
        x_next = mode.A @ x + mode.Ad @ hist[d] + mode.B @ u + mode.E @ f_true + mode.c
        hist = [x_next] + hist[:d_max]
        xs.append(x)
        us.append(u)
        results.append(res)
    return np.array(xs), np.array(us), results
