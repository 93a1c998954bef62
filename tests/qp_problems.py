"""Small MPC problems with known structure, and an independent cvxpy model of the QP-MPC.

The cvxpy model is *not* condensed: states are variables tied by the delayed dynamics
x+ = A x + Ad x(k-d) + B u + E fa + c written out step by step, so it checks the condensing,
the delay augmentation, the offsets and the target stacking of `qp_mpc` all at once.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from hftpc_bench.controllers.base import ControlContext
from hftpc_bench.controllers.common import tracking_target
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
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
from hftpc_bench.model.systems import delay_augment
from hftpc_bench.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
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
