"""Classical condensed QP-MPC (docs/formulations.md section 7): the comparison controller `qp-mpc`.

Prediction over N steps with the *nominal* model of the current mode (the membership-blended
model for T-S systems), the exact delay-augmented state when the model has a state delay,
and the constant offset c plus the estimated additive actuator fault held over the horizon:

    Z = Phi z + Gamma U + Gamma_o e,    e = E fa_hat + c,    z = [x(k); x(k-1); ...; x(k-d_max)]

Cost (x_0 is fixed, so its stage term is dropped):

    J = sum_{i=1}^{N-1} |x_i - xs_i|^2_Q0 + |z_N - zs_N|^2_P + sum_{i=0}^{N-1} |u_i - us_i|^2_R0
        + du sum_{i=0}^{N-1} |u_i - u_{i-1}|^2,            u_{-1} = u_prev

with P the DARE solution of the (augmented) nominal model (or Q0), and (xs_i, us_i) the stage
targets: with `target: trajectory` z_r(i), u_r(i) of the reference trajectory (trajectory.py)
from the preview r(k..k+N); with `static`, `tracking_target` at the preview reference r(k+i)
of stage i (the last preview row repeated past the preview). `prediction_matrices` and
`build_qp` do not see the references: there "auto" is the static target (the controller
resolves it first).
The QP handed to the backend is  min 1/2 U'HU + f'U  s.t. lb <= U <= ub, G U <= h, scaled
by s = 1/max diag(H) (the minimizer is unchanged; absolute solver tolerances then mean the
same thing for every model) and with the rows of G normalised.

For switched (one-hot) modes every matrix is built once per mode at construction; a step
only forms the vectors f and h. For blended T-S models they are rebuilt (block by block, the
DARE included) when a membership has moved by more than `reblend_tolerance` since the last
rebuild, and reused as a whole otherwise (0: rebuilt every step).

Warm start (solvers.QP_WARM_START), checked with qpsolvers 4.13 by iteration counts with and
without `initvals`: daqp (primal_start), osqp and proxqp use it; piqp, clarabel and quadprog
drop it; highs drops it with a warning; scs receives x without y, s and runs the same
iterations. qpsolvers does not pass on the iteration counts of daqp, clarabel or highs (-1).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache, partial
from typing import Any

import numpy as np
import qpsolvers
import scipy.linalg as sla
import scipy.sparse as spa

from hftpc_bench.backends.solvers import QP_WARM_START, check_qp_solver
from hftpc_bench.controllers.base import ControlContext, ControlResult
from hftpc_bench.controllers.common import BlendKeeper, tracking_target
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.controllers.registry import register
from hftpc_bench.controllers.trajectory import (
    NO_STATIC_TARGET,
    StaticTargetMap,
    TrajectoryMap,
    resolve_target,
    static_target_map,
    trajectory_map,
)
from hftpc_bench.model.records import ControllerModel, Mode, Scenario
from hftpc_bench.model.systems import augment_cols, delay_augment

__all__ = ["DEFAULT_OPTIONS", "Prediction", "QPMPC", "QPOutcome", "as_sparse", "build",
           "build_qp", "max_violation", "plan_cost", "prediction_matrices", "solve_qp"]

# Accurate defaults: a comparison between controllers is meaningless if one backend stops at
# 1e-3 (OSQP's default gives first inputs off by ~1e-3 on kothare1996, HiGHS' default
# Hessian regularisation 1e-7 shifts the optimum by ~3e-3 there).
DEFAULT_OPTIONS: dict[str, dict[str, Any]] = {
    # no polishing: OSQP 1.1 prints "Polishing not needed" even when not verbose; 1e-9
    # without it keeps first inputs within 2e-7 (relative) of DAQP on the shipped scenarios
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": False, "max_iter": 100000,
             "raise_error": False},
    "scs": {"eps_abs": 1e-8, "eps_rel": 1e-8},
    # proxqp: with its own (Ruiz) preconditioner it reports feasible kothare1996 QPs with
    # output bounds as primal infeasible; our scaling (unit diag H, unit rows of G) stands in.
    # Without the duality-gap test it stops with gaps ~1e-3 (first inputs off by 1e-4).
    "proxqp": {"eps_abs": 1e-9, "eps_rel": 0.0, "compute_preconditioner": False,
               "check_duality_gap": True, "eps_duality_gap_abs": 1e-10,
               "eps_duality_gap_rel": 0.0},
    "piqp": {"eps_abs": 1e-9, "eps_rel": 1e-9},
    "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
    "highs": {"qp_regularization_value": 1e-12},
}
# name of each backend's wall-clock limit (seconds); the others have none
TIME_LIMIT_OPTION: dict[str, str] = {"daqp": "time_limit", "osqp": "time_limit",
                                     "clarabel": "time_limit", "highs": "time_limit",
                                     "scs": "time_limit_secs"}
# backends whose qpsolvers wrapper converts dense matrices to CSC (with a warning) anyway
SPARSE_BACKENDS = frozenset({"osqp", "clarabel", "highs", "scs", "qpalm", "qtqp"})
FEAS_TOL = 1e-6  # independent feasibility check: max violation <= FEAS_TOL * scale
# backends whose Solution.obj is 1/2 x'Px + q'x at the returned x (saves a product per step)
OBJ_REPORTED = frozenset({"daqp", "quadprog"})


# ----------------------------------------------------------------------------------------
# Prediction and QP matrices of one nominal model
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Maps:
    """One affine map y = K w + k0 of w = [z; fa_hat; vec(preview)] for preview length L.

    y stacks f (the du term on u_prev added apart), Mw w and mw'w with
    e_free'Qbar e_free + Us'Rbar Us = w'Mw w + 2 mw'w + c0 (e_free = Z(U=0) - Zs), then h
    and the slack of the output rows no input moves: one matrix-vector product per step.
    """

    K: np.ndarray
    k0: np.ndarray
    c0: float
    nU: int
    nw: int
    h_end: int
    has_h: bool = False  # rows h follow y[nU + nw]
    has_slack: bool = False  # rows of the slack follow h


@dataclass(frozen=True, eq=False)
class Prediction:
    """Everything of the condensed QP that does not depend on the state, reference or fault.

    H, f, G, h are those of the *scaled* QP (cost times `scale`, rows of G normalised); the
    prediction matrices Phi, Gamma, Gamma_o and the weights Qbar (kept as its diagonal
    blocks Qb), Rbar are unscaled.
    """

    mode_name: str
    N: int
    n: int
    m: int
    q: int  # tracked outputs
    nz: int  # augmented state size n (d_max + 1)
    d_nom: int
    d_max: int
    Abar: np.ndarray
    Bbar: np.ndarray
    E: np.ndarray
    c: np.ndarray
    Phi: np.ndarray  # (nz N, nz): block i is Abar^(i+1)
    Gamma: np.ndarray  # (nz N, m N)
    Gamma_o: np.ndarray  # (nz N, n): response to a constant offset e on x+
    Qb: np.ndarray  # (N, nz, nz) diagonal blocks of Qbar: weights of z_1..z_N (P at N)
    Rbar: np.ndarray  # (m N, m N)
    du_weight: float
    terminal: str  # "dare" | "Q0" (DARE failed or not asked)
    terminal_note: str | None
    scale: float
    H: np.ndarray  # scaled Hessian (dense)
    GQ: np.ndarray  # scale * Gamma' Qbar
    Rs: np.ndarray  # scale * Rbar
    lb: np.ndarray | None
    ub: np.ndarray | None
    rhs_scale: float  # max(1, |finite input bounds|, |fixed output rows|)
    G: np.ndarray | None  # normalised rows: input bounds that lb/ub cannot carry, outputs
    Hw: np.ndarray | None  # h = Hw [z; fa_hat] + h0
    h0: np.ndarray | None
    n_output_rows: int
    Xw: np.ndarray | None  # output rows no input can move: Xw [z; fa_hat] + x0 >= 0
    x0: np.ndarray | None
    target: StaticTargetMap
    # target "trajectory": L -> the trajectory map of this model for a preview of L rows
    trajectory: Callable[[int], TrajectoryMap] | None = None
    maps: dict[int, _Maps] = field(default_factory=dict, repr=False)

    @cached_property
    def Qbar(self) -> np.ndarray:
        """(nz N, nz N) block-diagonal state weight, dense (for checks; not used per step)."""
        return sla.block_diag(*self.Qb)

    def qbar_times(self, M: np.ndarray) -> np.ndarray:
        """Qbar @ M block by block (M with nz N rows, or a vector of that length)."""
        return np.matmul(self.Qb, M.reshape(self.N, self.nz, -1)).reshape(M.shape)

    @cached_property
    def H_csc(self) -> spa.csc_matrix:
        return spa.csc_matrix(self.H)

    @cached_property
    def G_csc(self) -> spa.csc_matrix | None:
        return None if self.G is None else spa.csc_matrix(self.G)

    @cached_property
    def _box(self) -> tuple[float, float]:
        return float(self.lb[0]), float(self.ub[0])

    def box_violation(self, U: np.ndarray) -> float:
        """Largest violation of the input bounds of a single-input, output-unbounded QP.

        max(lb - min U, max U - ub) instead of the general `max_violation`, on Python floats
        (N ~ 20 values: faster than numpy's reductions); NaN if U holds a NaN.
        """
        lo, hi = self._box
        vals = U.tolist()
        total = sum(vals)
        if total == total:  # no NaN: Python's min/max are exact (they may skip a NaN)
            return max(lo - min(vals), max(vals) - hi)
        v = max(lo - float(U.min()), float(U.max()) - hi)  # NaN, or +inf and -inf
        return v if v == v else math.nan

    @cached_property
    def _all_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """[G; I; -I] and a buffer for [h; ub; -lb]: every constraint as one product."""
        nG, nU = self.G.shape
        return (np.vstack([self.G, np.eye(nU), -np.eye(nU)]),
                np.concatenate([np.zeros(nG), self.ub, -self.lb]))

    def rows_violation(self, U: np.ndarray, h: np.ndarray) -> float:
        """`max_violation` of a QP with finite lb, ub and rows G U <= h, in one product."""
        Gx, hx = self._all_rows
        hx[:len(h)] = h
        v = float((Gx @ U - hx).max())
        if v == v:
            return max(v, 0.0)
        # NaN: in U or h (0 * inf in the identity rows too): the part by part check decides
        rows = float((self.G @ U - h).max())
        v = max(0.0, float((self.lb - U).max()), float((U - self.ub).max()), rows)
        return v if v == v and rows == rows else math.nan

    def step_check(self, h: np.ndarray | None) -> Callable[[np.ndarray], float] | None:
        """A cheaper equivalent of `max_violation` for this step's QP, if there is one."""
        if self.lb is None or self.ub is None:
            return None
        if self.G is None:
            return self.box_violation if self.m == 1 else None
        return partial(self.rows_violation, h=h)

    @cached_property
    def _qp_objects(self) -> dict[bool, qpsolvers.Problem]:
        return {}

    def step_problem(self, f: np.ndarray, h: np.ndarray | None,
                     sparse: bool) -> qpsolvers.Problem:
        """This prediction's QP with this step's q = f and h: one object per prediction,
        its vectors replaced each step (the controller's own; `build_qp` makes new ones)."""
        qp = self._qp_objects.get(sparse)
        if qp is None:
            qp = self._qp_objects[sparse] = qpsolvers.Problem(
                self.H_csc if sparse else self.H, f,
                None if self.G is None else (self.G_csc if sparse else self.G), h,
                None, None, self.lb, self.ub)
        qp.q = f
        qp.h = h
        return qp

    def predict(self, z: np.ndarray, U: np.ndarray, e: np.ndarray) -> np.ndarray:
        """Predicted augmented states z_1..z_N as rows (N, nz), e = E fa_hat + c."""
        return (self.Phi @ z + self.Gamma_o @ e + self.Gamma @ U).reshape(self.N, self.nz)

    @property
    def affine(self) -> bool:
        """A step is one product of the precomputed maps (else the slow static target)."""
        return self.trajectory is not None or self.target.affine

    def maps_for(self, L: int) -> _Maps:
        got = self.maps.get(L)
        if got is None:
            got = self.maps[L] = _build_maps(self, L)
        return got


def _terminal_weight(Abar: np.ndarray, Bbar: np.ndarray, Qt: np.ndarray, R0: np.ndarray,
                     wanted: str) -> tuple[np.ndarray, str, str | None]:
    if wanted != "dare":
        return Qt, "Q0", None
    try:
        P = sla.solve_discrete_are(Abar, Bbar, Qt, R0)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return Qt, "Q0", f"DARE failed ({exc}); terminal weight Q0"
    if not np.all(np.isfinite(P)):
        return Qt, "Q0", "DARE returned non-finite values; terminal weight Q0"
    return 0.5 * (P + P.T), "dare", None


def _stage_rows(L: int, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Preview row of x_1..x_N and of u_0..u_{N-1} (the last row repeated past the preview)."""
    return np.minimum(np.arange(1, N + 1), L - 1), np.minimum(np.arange(N), L - 1)


def _tile(nz: int, n: int) -> np.ndarray:
    """(nz, n): a steady x repeated in every delayed copy (at rest x(k-j) = x(k))."""
    return np.tile(np.eye(n), (nz // n, 1))


def _stage_targets(pred: Prediction, L: int) -> tuple[np.ndarray, ...]:
    """The stage targets as affine maps of the preview and the fault estimate:
    Zs = ZR vec(r) + ZF fa_hat + z0 (z_1..z_N stacked), Us = UR vec(r) + UF fa_hat + u0.

    Static target: (x_ss, u_ss) of the preview row of each stage, x_ss repeated in the
    delayed copies. Trajectory: z_r(1..N) and u_r(0..N-1) of `trajectory.trajectory_map`
    (the fault in its dynamics, as in the prediction), for a preview of at least N + 1 rows.
    """
    N, n, m, q, nz = pred.N, pred.n, pred.m, pred.q, pred.nz
    if pred.trajectory is not None:
        tm = pred.trajectory(L)
        ZR, ZF, z0 = tm.rows(z_stages=range(1, N + 1))
        UR, UF, u0 = tm.rows(u_stages=range(N))
        return ZR, ZF, z0, UR, UF, u0
    t = pred.target
    ix, iu = _stage_rows(L, N)
    T = _tile(nz, n)
    ones = np.ones((N, 1))
    ZR = np.zeros((nz * N, L * q))
    UR = np.zeros((m * N, L * q))
    TL = T @ t.Lxr
    for i in range(N):
        ZR[i * nz:(i + 1) * nz, ix[i] * q:(ix[i] + 1) * q] = TL
        UR[i * m:(i + 1) * m, iu[i] * q:(iu[i] + 1) * q] = t.Lur
    return (ZR, np.kron(ones, T @ t.Lxf), np.kron(ones, T @ t.x0[:, None]).ravel(), UR,
            np.kron(ones, t.Luf), np.tile(t.u0, N))


def _build_maps(pred: Prediction, L: int) -> _Maps:
    N, m, q, nz = pred.N, pred.m, pred.q, pred.nz
    ZR, ZF, zs0, UR, UF, us0 = _stage_targets(pred, L)
    Ef = pred.Gamma_o @ pred.E - ZF
    e0 = pred.Gamma_o @ pred.c - zs0
    EP = -ZR
    Uw = np.hstack([np.zeros((m * N, nz)), UF, UR])
    u0 = us0
    Ew = np.hstack([pred.Phi, Ef, EP])
    Fw = pred.GQ @ Ew - pred.Rs @ Uw
    f0 = pred.GQ @ e0 - pred.Rs @ u0
    QE, RU = pred.qbar_times(Ew), pred.Rbar @ Uw
    Mw = Ew.T @ QE + Uw.T @ RU
    mw = QE.T @ e0 + RU.T @ u0
    c0 = float(e0 @ pred.qbar_times(e0) + u0 @ (pred.Rbar @ u0))
    nw = Ew.shape[1]
    blocks = [Fw, 0.5 * (Mw + Mw.T), mw[None, :]]
    offs = [f0, np.zeros(nw), np.zeros(1)]
    for Wz, w0 in ((pred.Hw, pred.h0), (pred.Xw, pred.x0)):
        if Wz is not None:
            pad = np.zeros((Wz.shape[0], L * q))
            blocks.append(np.hstack([Wz, pad]))
            offs.append(w0)
    h_rows = 0 if pred.Hw is None else pred.Hw.shape[0]
    nU = m * N
    return _Maps(np.ascontiguousarray(np.vstack(blocks)), np.concatenate(offs), c0, nU, nw,
                 nU + nw + 1 + h_rows, pred.Hw is not None, pred.Xw is not None)


@lru_cache(maxsize=8)
def _toeplitz_lags(N: int) -> np.ndarray:
    """(N, N) block index i - j of a lower block-Toeplitz matrix, N above the diagonal."""
    row, col = np.indices((N, N))
    lags = np.where(row >= col, row - col, N)
    lags.flags.writeable = False
    return lags


def prediction_matrices(model: ControllerModel, mode: Mode, settings: QPMPCSettings,
                        probe_target: bool = True) -> Prediction:
    """Build the constant part of the condensed QP for one nominal model (formulations §7).

    Block by block: the powers of Abar once, Gamma gathered from them by one fancy index,
    Gamma'Qbar and Gamma'Qbar Gamma from the N diagonal blocks of Qbar (never the dense
    (nz N)^2 matrix). `probe_target=False` (blended T-S models, built while the memberships
    move) skips the affine probe of `tracking_target`: the step then calls it once per
    distinct preview row.
    """
    N, n, m = int(settings.horizon), mode.n, mode.m
    d_max = int(model.delay.d_max)
    d_nom = int(model.delay.nominal) if d_max > 0 else 0
    Abar, Bbar = delay_augment(np.asarray(mode.A), np.asarray(mode.Ad), np.asarray(mode.B),
                               d_nom, d_max)
    nz = Abar.shape[0]
    powers = np.empty((N + 1, nz, nz))  # Abar^0 .. Abar^N
    powers[0] = np.eye(nz)
    for i in range(N):
        np.matmul(Abar, powers[i], out=powers[i + 1])
    Phi = powers[1:].reshape(N * nz, nz)
    AB = np.zeros((N + 1, nz, m))  # block i: Abar^i Bbar; block N: zero (upper triangle)
    np.matmul(powers[:N], Bbar, out=AB[:N])
    # block (i, j): u_j reaches z_{i+1} through Abar^(i-j) Bbar (lower block Toeplitz)
    Gamma = AB[_toeplitz_lags(N)].transpose(0, 2, 1, 3).reshape(N * nz, N * m)
    Gamma_o = np.cumsum(powers[:N, :, :n], axis=0).reshape(N * nz, n)

    Q0 = np.asarray(model.Q0, float)
    R0 = np.asarray(model.R0, float)
    Qt = np.zeros((nz, nz))
    Qt[:n, :n] = Q0
    P, terminal, note = _terminal_weight(Abar, Bbar, Qt, R0, settings.terminal)
    Qb = np.empty((N, nz, nz))  # the diagonal blocks of Qbar
    Qb[:] = Qt
    Qb[-1] = P
    # Gamma'Qbar = (Qbar'Gamma)', one block row of Gamma per block of Qbar
    GQ = np.matmul(Qb.transpose(0, 2, 1), Gamma.reshape(N, nz, N * m)).reshape(N * nz, N * m).T
    Rbar = np.zeros((N, m, N, m))  # I_N kron R0
    Rbar[np.arange(N), :, np.arange(N), :] = R0
    Rbar = Rbar.reshape(N * m, N * m)
    du = float(settings.du_weight)
    H = GQ @ Gamma + Rbar
    if du > 0:
        D = np.eye(m * N) - np.eye(m * N, k=-m)
        H = H + du * D.T @ D
    H = 0.5 * (H + H.T)
    scale = 1.0 / float(np.max(np.diag(H)))
    Hs = H * scale

    # --- constraints: rows act on w' = [z; fa_hat] through e = E fa_hat + c -----------
    E, c = np.asarray(mode.E, float), np.asarray(mode.c, float)
    b = model.bounds
    lb_full = np.tile(np.asarray(b.u_min, float), N)
    ub_full = np.tile(np.asarray(b.u_max, float), N)
    lb = lb_full if np.all(np.isfinite(lb_full)) else None
    ub = ub_full if np.all(np.isfinite(ub_full)) else None
    finite = np.concatenate([lb_full[np.isfinite(lb_full)], ub_full[np.isfinite(ub_full)]])
    box_scale = max(1.0, float(np.abs(finite).max())) if finite.size else 1.0
    # blocks of rows of G, Hw, h0 (in this order: box rows, then output rows) and of the
    # output rows no input moves (Xw, x0)
    g_rows: list[np.ndarray] = []
    hw_rows: list[np.ndarray] = []
    h0_rows: list[np.ndarray] = []
    xw_rows: list[np.ndarray] = []
    x0_rows: list[np.ndarray] = []
    for full, sign, used in ((lb_full, -1.0, lb), (ub_full, 1.0, ub)):
        if used is None:  # mixed finite/infinite input bounds: the finite ones as rows
            idx = np.flatnonzero(np.isfinite(full))
            g_rows.append(sign * np.eye(m * N)[idx])
            hw_rows.append(np.zeros((len(idx), nz + m)))
            h0_rows.append(sign * full[idx])
    n_box_rows = sum(len(g) for g in g_rows)
    if b.has_output_bounds:
        Cbar = augment_cols(np.asarray(mode.C, float), d_max)
        p = Cbar.shape[0]

        def stack(M: np.ndarray) -> np.ndarray:  # (I_N kron Cbar) M, block by block
            return np.matmul(Cbar, M.reshape(N, nz, -1)).reshape(N * p, -1)

        # all output rows at once: y <= y_max (sign +1) first, then y >= y_min (sign -1)
        y_max = np.tile(np.asarray(b.y_max, float), N)
        y_min = np.tile(np.asarray(b.y_min, float), N)
        i_max, i_min = np.flatnonzero(np.isfinite(y_max)), np.flatnonzero(np.isfinite(y_min))
        idx = np.concatenate([i_max, i_min])
        sign = np.concatenate([np.ones(len(i_max)), -np.ones(len(i_min))])[:, None]
        bound = np.concatenate([y_max[i_max], y_min[i_min]])
        CG = stack(Gamma)
        row_tol = 1e-12 * max(1.0, float(np.abs(CG).max()) if CG.size else 1.0)
        g = sign * CG[idx]
        CO = stack(Gamma_o)[idx]
        wrow = -sign * np.hstack([stack(Phi)[idx], CO @ E])
        r0 = sign[:, 0] * (bound - CO @ c)
        norm = np.linalg.norm(g, axis=1)
        fixed = norm <= row_tol  # the output is fixed by z and e: checked, not solved for
        xw_rows.append(wrow[fixed])
        x0_rows.append(r0[fixed])
        keep = ~fixed
        g_rows.append(g[keep] / norm[keep, None])
        hw_rows.append(wrow[keep] / norm[keep, None])
        h0_rows.append(r0[keep] / norm[keep])
    n_rows = sum(len(g) for g in g_rows)
    n_fixed = sum(len(x) for x in x0_rows)
    x0 = np.concatenate(x0_rows) if n_fixed else None
    pred = Prediction(
        mode_name=mode.name, N=N, n=n, m=m, q=len(model.tracked), nz=nz, d_nom=d_nom,
        d_max=d_max, Abar=Abar, Bbar=Bbar, E=E, c=c, Phi=Phi, Gamma=Gamma, Gamma_o=Gamma_o,
        Qb=Qb, Rbar=Rbar, du_weight=du, terminal=terminal, terminal_note=note,
        scale=scale, H=Hs, GQ=scale * GQ,
        Rs=scale * Rbar, lb=lb, ub=ub, G=np.concatenate(g_rows) if n_rows else None,
        rhs_scale=max(box_scale, float(np.abs(x0).max()) if n_fixed else 1.0),
        Hw=np.concatenate(hw_rows) if n_rows else None,
        h0=np.concatenate(h0_rows) if n_rows else None,
        n_output_rows=n_rows - n_box_rows,
        Xw=np.concatenate(xw_rows) if n_fixed else None, x0=x0,
        target=static_target_map(model, mode) if probe_target else NO_STATIC_TARGET,
        trajectory=(partial(_trajectory_of, model, mode) if settings.target == "trajectory"
                    else None))
    return pred


def _trajectory_of(model: ControllerModel, mode: Mode, L: int) -> TrajectoryMap:
    """qp-mpc's reference trajectory: the fault estimate in its dynamics, as in the
    prediction (counted once: u_r then carries the accommodation)."""
    return trajectory_map(model, mode, L, with_fault=True)


# ----------------------------------------------------------------------------------------
# Per-step vectors
# ----------------------------------------------------------------------------------------


@dataclass(slots=True)
class _StepQP:
    """The vectors of one step's QP and what is needed to judge and price its solution."""

    f: np.ndarray
    h: np.ndarray | None
    fixed_violation: float  # > 0: an output bound that no input can satisfy
    scale_rhs: float  # of the constant bounds; solve_qp adds |h| when it matters
    const: float  # J = (U'HU + 2 f'U) / scale + const


def _slow_targets(pred: Prediction, model: ControllerModel, mode: Mode, preview: np.ndarray,
                  fa_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Xs (N, n) and Us (m N,) by calling `tracking_target` once per distinct preview row."""
    ix, iu = _stage_rows(preview.shape[0], pred.N)
    by_row: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
    target = []
    for r in preview:
        key = r.tobytes()
        if key not in by_row:
            by_row[key] = tracking_target(model, mode, r, fa_hat)
        target.append(by_row[key])
    return (np.array([target[j][0] for j in ix]),
            np.concatenate([target[j][1] for j in iu]))


def _step_vectors(pred: Prediction, model: ControllerModel, mode: Mode, z: np.ndarray,
                  fa_hat: np.ndarray, preview: np.ndarray, u_prev: np.ndarray) -> _StepQP:
    if pred.trajectory is not None and preview.shape[0] < pred.N + 1:
        # the trajectory needs r(k..k+N): a shorter preview holds its last row
        pad = np.repeat(preview[-1:], pred.N + 1 - preview.shape[0], axis=0)
        preview = np.vstack([preview, pad])
    if pred.affine:
        mp = pred.maps_for(preview.shape[0])
        w = np.concatenate((z, fa_hat, preview.ravel()))
        y = mp.K @ w
        y += mp.k0
        nU = mp.nU
        j = nU + mp.nw
        f = y[:nU]
        const = float(w @ y[nU:j]) + 2.0 * float(y[j]) + mp.c0
        h = y[j + 1:mp.h_end] if mp.has_h else None
        slack = y[mp.h_end:] if mp.has_slack else None
    else:
        zf = np.concatenate((z, fa_hat))
        Xs, Us = _slow_targets(pred, model, mode, preview, fa_hat)
        Zs = (Xs @ _tile(pred.nz, pred.n).T).ravel()
        e_free = pred.Phi @ z + pred.Gamma_o @ (pred.E @ fa_hat + pred.c) - Zs
        f = pred.GQ @ e_free - pred.Rs @ Us
        const = float(e_free @ pred.qbar_times(e_free) + Us @ (pred.Rbar @ Us))
        h = None if pred.Hw is None else pred.Hw @ zf + pred.h0
        slack = None if pred.Xw is None else pred.Xw @ zf + pred.x0
    if pred.du_weight > 0:
        f[:pred.m] -= (pred.scale * pred.du_weight) * u_prev
        const += pred.du_weight * float(u_prev @ u_prev)
    fixed_violation = 0.0 if slack is None else max(0.0, -float(slack.min()))
    return _StepQP(f, h, fixed_violation, pred.rhs_scale, const)


def _augmented_state(model: ControllerModel, x_hist: np.ndarray) -> np.ndarray:
    """z = [x(k); ...; x(k - d_max)] from the estimate history (rows newest first)."""
    if model.delay.d_max > 0:
        return np.ravel(x_hist)
    return x_hist[0] if x_hist.ndim > 1 else x_hist


def _problem(pred: Prediction, sq: _StepQP, sparse: bool) -> qpsolvers.Problem:
    P = pred.H_csc if sparse else pred.H
    G = None if pred.G is None else (pred.G_csc if sparse else pred.G)
    return qpsolvers.Problem(P, sq.f, G, sq.h, None, None, pred.lb, pred.ub)


def plan_cost(pred: Prediction, sq: _StepQP, U: np.ndarray) -> float:
    """The MPC cost J of the plan U (unscaled, constants included)."""
    return float(U @ (pred.H @ U) + 2.0 * (sq.f @ U)) / pred.scale + sq.const


def build_qp(model: ControllerModel, mode: Mode, x_hist: np.ndarray, fa_hat: np.ndarray,
             reference_preview: np.ndarray, u_prev: np.ndarray,
             settings: QPMPCSettings) -> qpsolvers.Problem:
    """The exact (scaled, dense) QP a `QPMPC` step solves, for tests and cross-checks.

    `x_hist` rows are [x(k), ..., x(k - d_max)] (a plain x(k) is accepted when d_max = 0).
    The decision variable is U = [u(k); ...; u(k+N-1)]; the minimizer is the MPC plan.
    """
    pred = prediction_matrices(model, mode, settings)
    preview = np.atleast_2d(np.asarray(reference_preview, float))
    z = _augmented_state(model, np.asarray(x_hist, float))
    sq = _step_vectors(pred, model, mode, z, np.asarray(fa_hat, float), preview,
                       np.asarray(u_prev, float))
    return _problem(pred, sq, sparse=False)


# ----------------------------------------------------------------------------------------
# Calling a backend
# ----------------------------------------------------------------------------------------


@dataclass(slots=True)
class QPOutcome:
    """What one backend call produced, judged by us and not only by the backend."""

    x: np.ndarray | None
    # "optimal"; "infeasible" when the backend says so (or an output bound no input can
    # meet); "failed" otherwise: exception, no solution, or a solution our check rejects
    status: str
    solve_time_s: float
    iterations: int = -1
    backend_status: str | None = None
    error: str | None = None
    violation: float = float("nan")
    obj: float = float("nan")  # 1/2 x'Px + q'x as the backend reports it (trusted ones only)


def _iterations(backend: str, extras: Mapping) -> int:
    """Iteration count where qpsolvers passes it on (not for daqp, clarabel, highs)."""
    try:
        if backend == "scs":
            return int(extras["iter"])
        if backend == "quadprog":
            return int(np.ravel(extras["iterations"])[0])
        info = extras.get("info")
        if info is not None and hasattr(info, "iter"):
            return int(info.iter)
    except (KeyError, TypeError, ValueError, IndexError):
        pass
    return -1


def _backend_status(extras: Mapping) -> str | None:
    if "status" in extras:
        return str(extras["status"])
    info = extras.get("info")
    return None if info is None or not hasattr(info, "status") else str(info.status)


def max_violation(problem: qpsolvers.Problem, x: np.ndarray) -> float:
    """Largest violation of lb <= x <= ub and G x <= h, computed by numpy."""
    parts = [0.0]
    if problem.lb is not None:
        parts.append(float((problem.lb - x).max()))
    if problem.ub is not None:
        parts.append(float((x - problem.ub).max()))
    if problem.G is not None:
        parts.append(float((problem.G @ x - problem.h).max()))
    if len(parts) == 1:
        parts.append(0.0 if math.isfinite(float(x.sum())) else math.nan)
    return math.nan if any(p != p for p in parts) else max(parts)


def as_sparse(problem: qpsolvers.Problem) -> qpsolvers.Problem:
    """The same QP with CSC matrices (what the sparse backends convert to anyway)."""
    G = None if problem.G is None else spa.csc_matrix(problem.G)
    A = None if problem.A is None else spa.csc_matrix(problem.A)
    return qpsolvers.Problem(spa.csc_matrix(problem.P), problem.q, G, problem.h, A,
                             problem.b, problem.lb, problem.ub)


def solve_qp(problem: qpsolvers.Problem, backend: str, initvals: np.ndarray | None = None,
             options: Mapping[str, Any] | None = None, scale_rhs: float = 1.0,
             check: Callable[[np.ndarray], float] | None = None) -> QPOutcome:
    """One qpsolvers call, timed alone, never raising; the result is checked independently.

    `check(x)` returns the largest constraint violation (NaN if x is not finite); the
    default is `max_violation` on the problem's own data.
    """
    opts = DEFAULT_OPTIONS.get(backend, {}) if options is None else options
    if backend in SPARSE_BACKENDS and isinstance(problem.P, np.ndarray):
        problem = as_sparse(problem)  # the controller hands them over as CSC already
    if backend not in QP_WARM_START:
        initvals = None  # e.g. HiGHS warns on every call otherwise
    t0 = time.perf_counter()
    try:
        sol = qpsolvers.solve_problem(problem, solver=backend, initvals=initvals, **opts)
    except Exception as exc:  # a solver problem is a result, not a crash
        return QPOutcome(None, "failed", time.perf_counter() - t0,
                         error=f"{type(exc).__name__}: {exc}")
    dt = time.perf_counter() - t0
    extras = sol.extras or {}
    iters = _iterations(backend, extras) if extras else -1
    x = sol.x
    if not sol.found or x is None:
        bstatus = _backend_status(extras)  # daqp, highs: qpsolvers passes no status on
        word = "infeasible" if bstatus is not None and "infeas" in bstatus.lower() else "failed"
        return QPOutcome(None, word, dt, iters, bstatus, "backend returned no solution")
    x = np.asarray(x, float)
    if x.shape != problem.q.shape:
        viol = math.nan
    else:
        viol = max_violation(problem, x) if check is None else check(x)
    if viol != viol:
        return QPOutcome(None, "failed", dt, iters, _backend_status(extras),
                         "non-finite or misshaped solution")
    if viol > FEAS_TOL * scale_rhs and problem.h is not None:  # relative to |h| as well
        scale_rhs = max(scale_rhs, float(np.abs(problem.h).max()))
    if viol > FEAS_TOL * scale_rhs:
        return QPOutcome(None, "failed", dt, iters, _backend_status(extras),
                         f"independent check: constraint violation {viol:.3g}", viol)
    obj = float(sol.obj) if backend in OBJ_REPORTED and sol.obj is not None else float("nan")
    return QPOutcome(x, "optimal", dt, iters, None, None, viol, obj)


# ----------------------------------------------------------------------------------------
# The controller
# ----------------------------------------------------------------------------------------


@dataclass
class _PlanState:
    U: np.ndarray | None = None  # last plan (fresh or shifted)
    age: int = 0  # shifts since it was fresh


@dataclass(slots=True)
class _Blend:
    """The T-S prediction built for the memberships `weights`, reused while they stay close."""

    mode: Mode  # the kept mode (BlendKeeper): the blended model, or one rule's own
    pred: Prediction
    probed: bool  # the affine probe of the target was tried (at the first reuse)
    blended: bool  # False: one rule's constant prediction (weights at a vertex)


@lru_cache(maxsize=1)
def _silence_highs_banner() -> None:
    """HiGHS prints its banner from C++ on the process's first Highs(), past any Python-level
    redirect; create that first instance with file descriptor 1 pointed at /dev/null, so
    `run --json` and the benchmarks keep stdout for their own output."""
    import os
    import sys

    try:
        import highspy
    except ImportError:  # pragma: no cover - highs is not installed
        return
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
            highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class QPMPC:
    """Condensed QP-MPC with the nominal model of the current mode (docs/formulations.md §7)."""

    name = "qp-mpc"

    def __init__(self, scenario: Scenario, solver_options: Mapping[str, Any] | None = None,
                 settings: QPMPCSettings | None = None) -> None:
        self.scenario = scenario
        self.model: ControllerModel = scenario.model
        settings = settings or scenario.settings_of("qp-mpc")
        # "auto" resolved against the scenario's references (trajectory for smooth ones)
        self.target_setting = settings.target
        self.target = resolve_target(settings.target, scenario.references)
        self.settings: QPMPCSettings = settings.model_copy(update={"target": self.target})
        if int(self.settings.horizon) < 1:
            raise ValueError(f"qp-mpc horizon must be >= 1; found {self.settings.horizon}")
        self.backend = check_qp_solver(self.settings.qp_solver)
        if self.backend == "highs":
            _silence_highs_banner()
        self.sparse = self.backend in SPARSE_BACKENDS
        opts = dict(DEFAULT_OPTIONS.get(self.backend, {}))
        if solver_options:
            opts.update(solver_options)
        self.time_limit_option = TIME_LIMIT_OPTION.get(self.backend)
        if self.settings.time_limit_s is not None and self.time_limit_option:
            opts[self.time_limit_option] = float(self.settings.time_limit_s)
        self.options = opts
        self.warm_start = bool(self.settings.warm_start) and self.backend in QP_WARM_START
        self._preds = tuple(prediction_matrices(self.model, md, self.settings)
                            for md in self.model.modes)
        self._one_hot = self.model.switching.kind != "fuzzy"
        self._delayed = self.model.delay.d_max > 0
        self._n_modes = len(self.model.modes)
        self._warm = np.empty(self.model.m * int(self.settings.horizon))  # solvers copy it
        self._plan = _PlanState()
        self._cond: dict[str, float] | None = None
        self._blended_dare_failures = 0
        self._blended_steps = 0  # steps on a blended T-S model (rebuilt or reused)
        self._blended_rebuilds = 0  # blended predictions built
        self._keeper = BlendKeeper(self.model, self.settings.reblend_tolerance)
        self._reblend_tol = self._keeper.tolerance
        self._blend: _Blend | None = None  # the prediction of the keeper's mode
        b = self.model.bounds
        self._u_lo, self._u_hi = np.asarray(b.u_min, float), np.asarray(b.u_max, float)

    # -- helpers ------------------------------------------------------------------------

    def _blended_prediction(self, weights: np.ndarray) -> tuple[_Blend, bool]:
        """The T-S prediction for memberships `weights` and whether an earlier one was
        reused: the one of the mode BlendKeeper keeps, as a whole (matrices, offsets,
        target). At its first reuse the target is probed for its affine map, so later
        reuses are one product.
        """
        mode, kept = self._keeper.mode_for(weights)
        b = self._blend
        if kept and b is not None and b.mode is mode:
            if not b.probed:
                b.probed = True
                target = static_target_map(self.model, b.mode)
                if target.affine:
                    b.pred = replace(b.pred, target=target, maps={})
            self._blended_steps += b.blended
            return b, True
        for md, pred in zip(self.model.modes, self._preds, strict=True):
            if mode is md:
                b = _Blend(md, pred, True, False)
                break
        else:
            pred = prediction_matrices(self.model, mode, self.settings, probe_target=False)
            self._blended_steps += 1
            self._blended_rebuilds += 1
            if pred.terminal_note is not None and self.settings.terminal == "dare":
                self._blended_dare_failures += 1
            b = _Blend(mode, pred, False, True)
        self._blend = b
        return b, False

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(u, self._u_lo), self._u_hi)

    def _fallback(self, ctx: ControlContext, m: int) -> tuple[np.ndarray, str]:
        plan = self._plan
        N = int(self.settings.horizon)
        if plan.U is not None and plan.age < N - 1:
            plan.U = np.concatenate([plan.U[m:], plan.U[-m:]])
            plan.age += 1
            return self._clip(plan.U[:m]), "shifted_plan"
        plan.U = None
        return self._clip(np.asarray(ctx.u_prev, float)), "saturated_previous"

    # -- interface ----------------------------------------------------------------------

    def step(self, ctx: ControlContext) -> ControlResult:
        """Solve this step's QP; on any solver problem apply the documented fallback."""
        model = self.model
        if self._one_hot:  # switched: weights are one-hot, current_mode would pick modes[k]
            idx = int(ctx.mode_weights.argmax()) if self._n_modes > 1 else 0  # = ctx.mode
            mode, pred = model.modes[idx], self._preds[idx]
            reused = False
        else:
            blend, reused = self._blended_prediction(ctx.mode_weights)
            mode, pred = blend.mode, blend.pred
        m = pred.m
        preview = ctx.reference_preview
        if preview is None or len(preview) == 0:
            preview = np.atleast_2d(ctx.reference)
        z = ctx.x_hist.ravel() if self._delayed else ctx.x_hat
        sq = _step_vectors(pred, model, mode, z, ctx.fa_hat, preview, ctx.u_prev)
        problem = pred.step_problem(sq.f, sq.h, self.sparse)
        check = pred.step_check(sq.h)
        plan = self._plan
        initvals = None
        if self.warm_start and plan.U is not None:  # the shifted previous plan
            initvals = self._warm
            initvals[:-m] = plan.U[m:]
            initvals[-m:] = plan.U[-m:]
        if sq.fixed_violation > FEAS_TOL * sq.scale_rhs:
            out = QPOutcome(None, "infeasible", float("nan"),  # no solver was called
                            error=f"output bound violated whatever the input "
                                  f"(by {sq.fixed_violation:.3g})")
        else:
            out = solve_qp(problem, self.backend, initvals, self.options, sq.scale_rhs, check)
        if out.x is not None:
            U = out.x
            plan.U, plan.age = U, 0
            J = (2.0 * out.obj / pred.scale + sq.const if math.isfinite(out.obj)
                 else plan_cost(pred, sq, U))
            return ControlResult(self._clip(U[:m]), "optimal", out.solve_time_s,
                                 out.iterations, None, failed=False, vertex_set=pred.mode_name,
                                 info={"objective": J, "fallback": None,
                                       "warm_started": initvals is not None,
                                       "prediction_reused": reused})
        u, how = self._fallback(ctx, m)
        info = {"objective": float("nan"), "fallback": how, "error": out.error,
                "backend_status": out.backend_status, "warm_started": initvals is not None,
                "prediction_reused": reused}
        return ControlResult(u, out.status, out.solve_time_s, out.iterations, None,
                             failed=True, vertex_set=pred.mode_name, info=info)

    def reset(self) -> None:
        """Forget the previous plan and the last blended prediction (a new run)."""
        self._plan = _PlanState()
        self._blend = None
        self._keeper.reset()

    def _model_update_text(self) -> str:
        tol = self._reblend_tol
        if tol == 0:
            return "blended T-S model rebuilt each step (reblend_tolerance 0: exact)"
        return (f"blended T-S model rebuilt when a membership has moved by more than {tol:g} "
                "since the last rebuild, reused as a whole (matrices, offsets, target) "
                "otherwise")

    def _conditions(self) -> dict[str, float]:
        """cond(H) per mode: fixed after construction, computed once (describe is called
        again after the run for the counters)."""
        if self._cond is None:
            self._cond = {pr.mode_name: float(np.linalg.cond(pr.H)) for pr in self._preds}
        return self._cond

    def describe(self) -> dict:
        s = self.settings
        d_max = int(self.model.delay.d_max)
        p0 = self._preds[0]
        return {
            "controller": self.name,
            "formulation": "condensed QP over the nominal model of the current mode "
                           "(docs/formulations.md section 7)",
            "backend": self.backend,
            "backend_matrices": "scipy.sparse.csc_matrix" if self.sparse else "dense ndarray",
            "solver_options": dict(self.options),
            "horizon": int(s.horizon),
            "target": self.target,
            "target_setting": self.target_setting,
            "du_weight": float(s.du_weight),
            "terminal": s.terminal,
            "terminal_per_mode": {pr.mode_name: pr.terminal for pr in self._preds},
            "terminal_fallbacks": {pr.mode_name: pr.terminal_note for pr in self._preds
                                   if pr.terminal_note},
            "blended_dare_failures": self._blended_dare_failures,
            "blended_steps": self._blended_steps,
            "blended_rebuilds": self._blended_rebuilds,
            "reblend_tolerance": self._reblend_tol,
            "warm_start_requested": bool(s.warm_start),
            "warm_start": self.warm_start,
            "warm_start_note": None if self.warm_start or not s.warm_start else
            f"{self.backend} ignores initial guesses through qpsolvers",
            "time_limit_s": s.time_limit_s,
            "time_limit_option": self.time_limit_option if s.time_limit_s is not None else None,
            "time_limit_supported": self.time_limit_option is not None,
            "delay_model": ({"kind": "augmented (exact)", "d_nom": p0.d_nom, "d_max": d_max,
                             "state_dim": p0.nz} if d_max > 0 else {"kind": "none"}),
            "fault_in_prediction": "E fa_hat + c held constant over the horizon",
            "model_update": (self._model_update_text() if self.model.switching.kind == "fuzzy"
                             else "matrices built once per mode"),
            "cost_scale_per_mode": {pr.mode_name: pr.scale for pr in self._preds},
            # condensing an unstable model over a long horizon is ill-conditioned
            "hessian_condition_per_mode": self._conditions(),
            "n_variables": p0.m * p0.N,
            "n_inequalities_per_mode": {pr.mode_name: 0 if pr.G is None else pr.G.shape[0]
                                        for pr in self._preds},
            "input_bounds_as": "lb/ub" if p0.lb is not None or p0.ub is not None else
            ("rows of G" if self.model.bounds.has_input_bounds else "none"),
            "failure_fallback": "previous plan shifted by one step, else previous input "
                                "saturated to the bounds",
        }


@register("qp-mpc", settings=QPMPCSettings, aliases=("qp_mpc",))
def build(scenario: Scenario) -> QPMPC:
    """Registry factory."""
    return QPMPC(scenario)
