"""Fault-aware, bounded tracking targets for a loss of effectiveness (docs/formulations.md §7c).

The observer estimates a loss of effectiveness (LOE) of actuator j as its additive
equivalent: with E = B, B diag(1 - alpha) u = B u + E f, so f_j = -alpha_j u_j. Compensating
it by commanding *more* of the failed actuator (u_comp = -B^+ E f) fails as soon as that
actuator saturates; the sound version re-allocates the load to the healthy actuators:

* `LOEEstimate`: alpha_j from the estimate the controller receives and the input applied
  at k-1 (the estimate at k follows f(k-1) = -alpha u(k-1)), on the channels the model
  declares able to lose effectiveness (loe_max_j > 0, E_j = B_j), as a least-squares fit
  with forgetting, alpha_j = sum_i lam^i (-f_j u_j)(k-i) / sum_i lam^i u_j(k-i)^2 over the
  steps where |u_j| is at least `U_FLOOR` of its bound: there the ratio says nothing, so at
  u ~ 0 the last estimate is held. It is clipped to [0, `ALPHA_CAP`]: a total loss cannot be
  told from an actuator that is not used, and an estimate of 1 would never use it again, so
  never measure it again. The value used (`alpha`) is kept while the fit stays within
  `ALPHA_TOLERANCE` of it (the target does not follow the fit's noise); 0 until a loss is
  seen.
* `FaultTargets`: the reference trajectory (trajectory.py) or the static target in the
  *delivered* inputs v = (I - diag(alpha)) u, with the rest of the estimate,
  f_add = f + alpha u_prev (what the loss does not explain), in its dynamics: B_f u = B v,
  so the model, its least squares and their factorisation are the fault-free ones, built once
  per mode, and the load is split between the actuators as the fault-free target splits it
  (the cost weighs the torque delivered, not the command). The loss enters through the
  bounds: (1 - alpha) u_min <= v <= (1 - alpha) u_max, shrunk by `TARGET_MARGIN` of each
  half-range (a target on a bound leaves the feedback no room), and the command is
  u = v / (1 - alpha). Where the unconstrained trajectory stays inside them it is the one
  used (its start z(0) free, as trajectory.py's). Where it does not, the load has to move: the
  least squares |M theta - b|^2 is solved with the start given, z(0) = the previous
  trajectory's z(1) (the estimate's history at the first such step), as the least-distance
  problem min |w - w0|^2 s.t. the bounds on R^-1 w (M_u = QR, v = R^-1 w, w0 = Q'(b - M_z z0);
  unit Hessian, so DAQP is well conditioned), a QP solved only when the bounds bind. A free
  start there would begin from a state the faulty inputs cannot reach (measured on the arm
  at a 95 % loss: a muscle torque the muscle could no longer make, carrying the load the
  motor then did not). The fault enters the target once: the controller drops u_comp.
* For the QP-MPCs (`FaultTargets.for_qp`) the margin is 0 and that start is the estimate at
  every such step: their QP holds the bounds itself and predicts from the estimate, so the
  margin only takes away torque the plant has, and a start of the target's own making runs
  ahead of the plant when the plant lags the model (measured on the arm at a 97 % loss at
  3.0 s: the target at 0.244 rad with the arm at 0.104; docs/formulations.md §7c). hftpc
  keeps both: its LMI needs room around the target, and regulates x_hat - x_r itself.

The LMI's fault corners (alpha in [0, loe_max]) and its certificate are unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import qpsolvers
import scipy.linalg as sla

from hftpc_bench.backends.qp_solve import solve_qp
from hftpc_bench.controllers.trajectory import (
    RHO,
    TRACKING_WEIGHT,
    Trajectory,
    static_target,
    trajectory_ls,
)
from hftpc_bench.model.records import ControllerModel, Mode

__all__ = ["ALPHA_CAP", "ALPHA_TOLERANCE", "FORGET", "TARGET_MARGIN", "U_FLOOR", "FaultTargets",
           "LOEEstimate", "faulty_mode"]

#: below this fraction of max(|u_min|, |u_max|) an input is "near zero": -f/u is not used
U_FLOOR = 0.05
#: forgetting factor of the fit (a memory of ~1 / (1 - lam) = 5 steps)
FORGET = 0.8
#: the largest loss estimated (docs above)
ALPHA_CAP = 0.99
#: the kept alpha moves only when the raw estimate differs from it by more than this
ALPHA_TOLERANCE = 0.02
#: the target's inputs stay this fraction of each half-range inside the bounds
TARGET_MARGIN = 0.05
QP_BACKEND = "daqp"  # the project's default active-set QP solver (backends/qp.py)


def faulty_mode(mode: Mode, alpha: np.ndarray) -> Mode:
    """The mode with B_f = B (I - diag(alpha)); E (the additive fault's entry) unchanged."""
    return replace(mode, B=np.asarray(mode.B, float) * (1.0 - np.asarray(alpha, float)))


class LOEEstimate:
    """alpha_hat from the additive-equivalent estimate (module docstring)."""

    def __init__(self, model: ControllerModel, tolerance: float = ALPHA_TOLERANCE) -> None:
        loe = np.asarray(model.loe_max, float).reshape(-1)
        md = model.modes[0]
        same = np.array([all(np.allclose(m.E[:, j], m.B[:, j]) for m in model.modes)
                         if j < md.E.shape[1] else False for j in range(model.m)])
        self.channels = np.flatnonzero((loe > 0) & same)
        self.loe_max = loe
        b = model.bounds
        span = np.maximum(np.abs(np.asarray(b.u_min, float)), np.abs(np.asarray(b.u_max, float)))
        self.floor = np.where(np.isfinite(span), U_FLOOR * span, 0.0)
        self.tolerance = float(tolerance)
        self.m = model.m
        self.reset()

    def reset(self) -> None:
        self.raw = np.zeros(self.m)  # last estimate where the input was away from zero
        self._num = np.zeros(self.m)  # sum lam^i (-f u)
        self._den = np.zeros(self.m)  # sum lam^i u^2
        self.alpha = np.zeros(self.m)  # the kept value the targets use
        self._beyond = np.zeros(self.m, bool)

    @property
    def active(self) -> bool:
        return bool(self.alpha.any())

    def update(self, fa_hat: np.ndarray, u_prev: np.ndarray) -> tuple[bool, str | None]:
        """(alpha changed, event): update from this step's estimate and the input at k-1."""
        if not self.channels.size:
            return False, None
        f = np.asarray(fa_hat, float).reshape(-1)
        u = np.asarray(u_prev, float).reshape(-1)
        if f.size != self.m or u.size != self.m:
            return False, None
        for j in self.channels:
            if abs(u[j]) >= self.floor[j] and abs(u[j]) > 0:
                self._num[j] = FORGET * self._num[j] - f[j] * u[j]
                self._den[j] = FORGET * self._den[j] + u[j] * u[j]
                self.raw[j] = min(max(self._num[j] / self._den[j], 0.0), ALPHA_CAP)
        changed = bool(np.any(np.abs(self.raw - self.alpha) > self.tolerance))
        if changed:
            self.alpha = self.raw.copy()
            self.alpha[self.alpha <= self.tolerance] = 0.0  # noise around no loss is no loss
        beyond = self.alpha > self.loe_max + self.tolerance
        event = None
        if np.any(beyond & ~self._beyond):
            j = int(np.flatnonzero(beyond & ~self._beyond)[0])
            event = (f"loe_beyond_design: actuator {j + 1} loss {self.alpha[j]:.2f} > designed "
                     f"loe_max {self.loe_max[j]:.2f}")
        self._beyond = beyond
        return changed, event

    def additive_rest(self, fa_hat: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """f_add = f + alpha u_prev: the part of the estimate the kept loss does not explain."""
        return np.asarray(fa_hat, float).reshape(-1) + self.alpha * np.asarray(u_prev, float)


@dataclass(frozen=True, eq=False)
class _BoundedLS:
    """One mode's trajectory least squares, factorised for bounded solves (module docstring)."""

    nz: int
    n: int
    m: int
    L: int
    QtP: np.ndarray  # w0 = QtP [vec(r); f; 1] - QtMz z0
    QtMz: np.ndarray
    Rinv: np.ndarray  # v(0..L-1) = Rinv w
    free: np.ndarray  # theta = [z(0); v(0..L-1)] = free [vec(r); f; 1] with z(0) free
    Sz: np.ndarray
    Se: np.ndarray
    e0: np.ndarray  # ebar0
    Ebar: np.ndarray


def _input_box(model: ControllerModel, margin: float, scale: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """The delivered inputs' bounds: scale * [u_min, u_max] shrunk by margin * half-range."""
    b = model.bounds
    lo, hi = np.asarray(b.u_min, float), np.asarray(b.u_max, float)
    both = np.isfinite(lo) & np.isfinite(hi)
    half = np.where(both, 0.5 * (hi - lo), 0.0)
    lo = np.where(both, lo + margin * half, lo)
    hi = np.where(both, hi - margin * half, hi)
    return scale * lo, scale * hi


def _bounded_ls(model: ControllerModel, mode: Mode, L: int) -> _BoundedLS:
    """The trajectory's least squares with its start z(0) = z0 given, factorised."""
    ls = trajectory_ls(model, mode, L, with_fault=True, weight=TRACKING_WEIGHT, rho=RHO)
    Mz, Mu = ls.M[:, :ls.nz], ls.M[:, ls.nz:]
    Q, R = np.linalg.qr(Mu)
    Rinv = sla.solve_triangular(R, np.eye(R.shape[0]))
    P = np.hstack([ls.Pr, ls.Pf, ls.p0[:, None]])
    free, *_ = sla.lstsq(ls.M, P)
    return _BoundedLS(ls.nz, ls.n, ls.m, L, Q.T @ P, Q.T @ Mz, Rinv, free, ls.Sz, ls.Se,
                      ls.ebar0, ls.Ebar)


def _rows(Rinv: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """G w <= h for lo <= Rinv w <= hi (finite bounds only), rows normalised."""
    rows, rhs = [], []
    for sign, bound in ((1.0, hi), (-1.0, lo)):
        idx = np.flatnonzero(np.isfinite(bound))
        g = sign * Rinv[idx]
        nrm = np.linalg.norm(g, axis=1)
        keep = nrm > 0
        rows.append(g[keep] / nrm[keep, None])
        rhs.append(sign * bound[idx][keep] / nrm[keep])
    return np.vstack(rows), np.concatenate(rhs)


def _outside(v: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    tol = 1e-9 * (1.0 + float(np.abs(v).max(initial=0.0)))
    return bool(np.any(v > hi + tol) or np.any(v < lo - tol))


class FaultTargets:
    """The fault-aware, bounded targets of one controller (module docstring).

    `update(fa_hat, u_prev)` each step; while `active` (a loss is estimated) the controller
    takes its target from `trajectory(mode, preview, z_hat)` or `static(mode, r)` and drops
    u_comp.
    `qp_solves` / `qp_failures` count the bounded solves (a failed one keeps the
    unconstrained target and is counted)."""

    MAX_PROBLEMS = 16

    def __init__(self, model: ControllerModel, margin: float = TARGET_MARGIN,
                 tolerance: float = ALPHA_TOLERANCE, start: str = "previous") -> None:
        if start not in ("previous", "estimate"):
            raise ValueError(f"start must be 'previous' or 'estimate'; found {start!r}")
        self.model = model
        self.margin = float(margin)
        self.start = start  # the given start where the bounds bind (module docstring)
        self.loe = LOEEstimate(model, tolerance)
        self._problems: dict[tuple[int, int], tuple[Mode, _BoundedLS]] = {}
        self.f_add = np.zeros(model.m)
        self._z_next: np.ndarray | None = None  # z_r(1) of the last trajectory
        self._G: tuple[_BoundedLS, bytes, np.ndarray, np.ndarray] | None = None  # rows kept
        self.qp_solves = self.qp_failures = self.rebuilds = self.pinned = 0

    @classmethod
    def for_qp(cls, model: ControllerModel) -> FaultTargets:
        """The QP-MPCs' targets: no margin, the estimate as the start (module docstring)."""
        return cls(model, margin=0.0, start="estimate")

    def reset(self) -> None:
        self.loe.reset()
        self._z_next = None
        self.qp_solves = self.qp_failures = self.pinned = 0

    @property
    def active(self) -> bool:
        return self.loe.active

    @property
    def alpha(self) -> np.ndarray:
        return self.loe.alpha

    @property
    def _scale(self) -> np.ndarray:
        return 1.0 - self.loe.alpha

    def update(self, fa_hat: np.ndarray, u_prev: np.ndarray) -> str | None:
        """Update alpha_hat and f_add from this step's estimate; returns an event or None."""
        _, event = self.loe.update(fa_hat, u_prev)
        if self.loe.active:
            self.f_add = self.loe.additive_rest(fa_hat, u_prev)
        else:
            self._z_next = None  # the next activation starts from the estimate
        return event

    def _problem(self, mode: Mode, L: int) -> _BoundedLS:
        key = (id(mode), int(L))
        got = self._problems.get(key)
        if got is None or got[0] is not mode:
            if len(self._problems) >= self.MAX_PROBLEMS:
                self._problems.clear()
            got = self._problems[key] = (mode, _bounded_ls(self.model, mode, L))
            self.rebuilds += 1
        return got[1]

    def _rows_for(self, bp: _BoundedLS, lo: np.ndarray, hi: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
        """`_rows` of this problem and bounds, kept while neither changes (alpha_hat moves
        only past its tolerance)."""
        key = lo.tobytes() + hi.tobytes()
        got = self._G
        if got is None or got[0] is not bp or got[1] != key:
            got = self._G = (bp, key, *_rows(bp.Rinv, lo, hi))
        return got[2], got[3]

    def trajectory(self, mode: Mode, preview: np.ndarray, z_hat: np.ndarray) -> Trajectory:
        """The fault-aware trajectory (module docstring): z(0..L) and the commands u(0..L-1);
        `z_hat` is the estimate's history [x(k); ...; x(k-d)], the start when the bounds
        first bind."""
        preview = np.atleast_2d(np.asarray(preview, float))
        bp = self._problem(mode, preview.shape[0])
        sc = self._scale
        lo, hi = _input_box(self.model, self.margin, sc)
        lo, hi = np.tile(lo, bp.L), np.tile(hi, bp.L)
        w = np.concatenate([preview.ravel(), self.f_add, [1.0]])
        theta = bp.free @ w  # z(0) free, as trajectory.py's, where it stays in bounds
        z0, v = theta[:bp.nz], theta[bp.nz:]
        if _outside(v, lo, hi):
            self.pinned += 1
            z0 = self._z_next if self.start == "previous" else None
            if z0 is None or z0.shape[0] != bp.nz:
                z0 = np.asarray(z_hat, float).ravel()[:bp.nz]
            w0 = bp.QtP @ w - bp.QtMz @ z0
            v = bp.Rinv @ w0
            if _outside(v, lo, hi):
                self.qp_solves += 1
                G, h = self._rows_for(bp, lo, hi)
                out = solve_qp(qpsolvers.Problem(np.eye(w0.size), -w0, G, h), QP_BACKEND)
                if out.x is not None:
                    v = bp.Rinv @ out.x
                else:
                    self.qp_failures += 1  # keep the unconstrained target, counted
        e = bp.e0 + bp.Ebar @ self.f_add
        z = (bp.Sz @ np.concatenate([z0, v]) + bp.Se @ e).reshape(bp.L + 1, bp.nz)
        self._z_next = z[1].copy()
        return Trajectory(z, v.reshape(bp.L, bp.m) / sc, bp.n)

    def trajectory0(self, mode: Mode, preview: np.ndarray, z_hat: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray]:
        """(x_r(0), u_r(0)) of `trajectory` (what hftpc regulates around)."""
        tr = self.trajectory(mode, preview, z_hat)
        return tr.z[0, :tr.n].copy(), tr.u[0].copy()

    def static(self, mode: Mode, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(x_ss, u_ss): the equilibrium with f_add whose tracked outputs are r, in the
        delivered inputs v (the fault-free target's), inside their bounds; where the
        least-effort one leaves them, the QP min W|C_t x - r|^2 + v'R0 v + rho |x|^2 s.t.
        equilibrium, bounds. The command is u = v / (1 - alpha)."""
        sc = self._scale
        x, v = static_target(self.model, mode, r, self.f_add)
        lo, hi = _input_box(self.model, self.margin, sc)
        if not _outside(v, lo, hi):
            return x, v / sc
        self.qp_solves += 1
        n, m = mode.n, mode.m
        C_t = np.asarray(mode.C, float)[list(self.model.tracked)]
        P = np.zeros((n + m, n + m))
        P[:n, :n] = TRACKING_WEIGHT * C_t.T @ C_t + RHO * np.eye(n)
        P[n:, n:] = np.asarray(self.model.R0, float)
        q = np.concatenate([-TRACKING_WEIGHT * C_t.T @ np.asarray(r, float), np.zeros(m)])
        A_eq = np.hstack([np.asarray(mode.A + mode.Ad, float) - np.eye(n),
                          np.asarray(mode.B, float)])
        b_eq = -(np.asarray(mode.c, float) + np.asarray(mode.E, float) @ self.f_add)
        sel = np.hstack([np.zeros((m, n)), np.eye(m)])
        fin_hi, fin_lo = np.isfinite(hi), np.isfinite(lo)
        G = np.vstack([sel[fin_hi], -sel[fin_lo]])
        h = np.concatenate([hi[fin_hi], -lo[fin_lo]])
        out = solve_qp(qpsolvers.Problem(P, q, G, h, A_eq, b_eq), QP_BACKEND)
        if out.x is None:
            self.qp_failures += 1
            return x, v / sc
        return out.x[:n], out.x[n:] / sc

    def describe(self) -> dict:
        return {"loe_channels": [int(j) + 1 for j in self.loe.channels],
                "alpha_hat_last": self.loe.alpha.tolist(), "target_margin": self.margin,
                "bounded_start": "previous z_r(1)" if self.start == "previous" else "estimate",
                "alpha_tolerance": self.loe.tolerance, "bounded_qp_solves": self.qp_solves,
                "bounded_qp_failures": self.qp_failures, "pinned_start_steps": self.pinned,
                "least_squares_built": self.rebuilds}
