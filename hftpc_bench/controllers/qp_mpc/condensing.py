"""The condensed prediction of `qp-mpc` (docs/formulations.md section 7), state-independent part.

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
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property, lru_cache, partial

import numpy as np
import qpsolvers
import scipy.linalg as sla
import scipy.sparse as spa

from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.controllers.trajectory import (
    NO_STATIC_TARGET,
    StaticTargetMap,
    TrajectoryMap,
    static_target_map,
    trajectory_map,
)
from hftpc_bench.model.records import ControllerModel, Mode
from hftpc_bench.model.systems import augment_cols, delay_augment

__all__ = ["Prediction", "StepMaps", "prediction_matrices", "stage_rows", "steady_tile",
           "terminal_weight"]


@dataclass(frozen=True, eq=False)
class StepMaps:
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
    Xw: np.ndarray | None  # output rows no input can move: Xw [z; fa_hat] + x0 >= 0
    x0: np.ndarray | None
    target: StaticTargetMap
    # target "trajectory": L -> the trajectory map of this model for a preview of L rows
    trajectory: Callable[[int], TrajectoryMap] | None = None
    maps: dict[int, StepMaps] = field(default_factory=dict, repr=False)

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

    def boxes_violation(self, U: np.ndarray) -> float:
        """`max_violation` of an output-unbounded QP with finite lb, ub (any number of
        inputs), in one numpy expression; NaN if U holds a NaN."""
        v = float(np.maximum(self.lb - U, U - self.ub).max())
        return max(v, 0.0) if v == v else math.nan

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
            return self.box_violation if self.m == 1 else self.boxes_violation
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

    def maps_for(self, L: int) -> StepMaps:
        got = self.maps.get(L)
        if got is None:
            got = self.maps[L] = _build_maps(self, L)
        return got


def terminal_weight(Abar: np.ndarray, Bbar: np.ndarray, Qt: np.ndarray, R0: np.ndarray,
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


def stage_rows(L: int, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Preview row of x_1..x_N and of u_0..u_{N-1} (the last row repeated past the preview)."""
    return np.minimum(np.arange(1, N + 1), L - 1), np.minimum(np.arange(N), L - 1)


def steady_tile(nz: int, n: int) -> np.ndarray:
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
    ix, iu = stage_rows(L, N)
    T = steady_tile(nz, n)
    ones = np.ones((N, 1))
    ZR = np.zeros((nz * N, L * q))
    UR = np.zeros((m * N, L * q))
    TL = T @ t.Lxr
    for i in range(N):
        ZR[i * nz:(i + 1) * nz, ix[i] * q:(ix[i] + 1) * q] = TL
        UR[i * m:(i + 1) * m, iu[i] * q:(iu[i] + 1) * q] = t.Lur
    return (ZR, np.kron(ones, T @ t.Lxf), np.kron(ones, T @ t.x0[:, None]).ravel(), UR,
            np.kron(ones, t.Luf), np.tile(t.u0, N))


def _build_maps(pred: Prediction, L: int) -> StepMaps:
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
    return StepMaps(np.ascontiguousarray(np.vstack(blocks)), np.concatenate(offs), c0, nU, nw,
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
    P, terminal, note = terminal_weight(Abar, Bbar, Qt, R0, settings.terminal)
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
        Xw=np.concatenate(xw_rows) if n_fixed else None, x0=x0,
        target=static_target_map(model, mode) if probe_target else NO_STATIC_TARGET,
        trajectory=(partial(_trajectory_of, model, mode) if settings.target == "trajectory"
                    else None))
    return pred


def _trajectory_of(model: ControllerModel, mode: Mode, L: int) -> TrajectoryMap:
    """qp-mpc's reference trajectory: the fault estimate in its dynamics, as in the
    prediction (counted once: u_r then carries the accommodation)."""
    return trajectory_map(model, mode, L, with_fault=True)

