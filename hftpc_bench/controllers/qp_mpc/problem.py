"""One step's QP of `qp-mpc`: the vectors f, h from the state, preview and fault estimate.

`step_vectors` forms them from a `Prediction` (condensing.py) by one product of its
precomputed affine maps where the target allows, else through `tracking_target` per
preview row; `build_qp` is the exact QP of a step for tests and cross-checks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import qpsolvers

from hftpc_bench.controllers.common import tracking_target
from hftpc_bench.controllers.qp_mpc.condensing import (
    Prediction,
    prediction_matrices,
    stage_rows,
    steady_tile,
)
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.model.records import ControllerModel, Mode

__all__ = ["StepQP", "build_qp", "plan_cost", "step_vectors", "targeted_step_vectors"]


@dataclass(slots=True)
class StepQP:
    """The vectors of one step's QP and what is needed to judge and price its solution."""

    f: np.ndarray
    h: np.ndarray | None
    fixed_violation: float  # > 0: an output bound that no input can satisfy
    scale_rhs: float  # of the constant bounds; solve_qp adds |h| when it matters
    const: float  # J = (U'HU + 2 f'U) / scale + const


def _slow_targets(pred: Prediction, model: ControllerModel, mode: Mode, preview: np.ndarray,
                  fa_hat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Xs (N, n) and Us (m N,) by calling `tracking_target` once per distinct preview row."""
    ix, iu = stage_rows(preview.shape[0], pred.N)
    by_row: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
    target = []
    for r in preview:
        key = r.tobytes()
        if key not in by_row:
            by_row[key] = tracking_target(model, mode, r, fa_hat)
        target.append(by_row[key])
    return (np.array([target[j][0] for j in ix]),
            np.concatenate([target[j][1] for j in iu]))


def step_vectors(pred: Prediction, model: ControllerModel, mode: Mode, z: np.ndarray,
                 fa_hat: np.ndarray, preview: np.ndarray, u_prev: np.ndarray) -> StepQP:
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
        Xs, Us = _slow_targets(pred, model, mode, preview, fa_hat)
        Zs = (Xs @ steady_tile(pred.nz, pred.n).T).ravel()
        f, const, h, slack = _target_vectors(pred, z, fa_hat, Zs, Us)
    return _finish(pred, f, const, h, slack, u_prev)


def _target_vectors(pred: Prediction, z: np.ndarray, fa_hat: np.ndarray, Zs: np.ndarray,
                    Us: np.ndarray) -> tuple[np.ndarray, float, np.ndarray | None,
                                             np.ndarray | None]:
    """f, const, h and the fixed rows' slack for the stage targets Zs (N nz,), Us (N m,)."""
    zf = np.concatenate((z, fa_hat))
    e_free = pred.Phi @ z + pred.Gamma_o @ (pred.E @ fa_hat + pred.c) - Zs
    f = pred.GQ @ e_free - pred.Rs @ Us
    const = float(e_free @ pred.qbar_times(e_free) + Us @ (pred.Rbar @ Us))
    h = None if pred.Hw is None else pred.Hw @ zf + pred.h0
    slack = None if pred.Xw is None else pred.Xw @ zf + pred.x0
    return f, const, h, slack


def _finish(pred: Prediction, f: np.ndarray, const: float, h: np.ndarray | None,
            slack: np.ndarray | None, u_prev: np.ndarray) -> StepQP:
    if pred.du_weight > 0:
        f[:pred.m] -= (pred.scale * pred.du_weight) * u_prev
        const += pred.du_weight * float(u_prev @ u_prev)
    fixed_violation = 0.0 if slack is None else max(0.0, -float(slack.min()))
    return StepQP(f, h, fixed_violation, pred.rhs_scale, const)


def targeted_step_vectors(pred: Prediction, z: np.ndarray, fa_hat: np.ndarray,
                          Zs: np.ndarray, Us: np.ndarray, u_prev: np.ndarray) -> StepQP:
    """A step's vectors with the stage targets given (fault_targets.py's, qp_mpc/loe.py):
    e = E fa_hat + c held over the horizon, Zs the targets of z_1..z_N stacked, Us of
    u_0..u_{N-1}."""
    f, const, h, slack = _target_vectors(pred, z, np.asarray(fa_hat, float),
                                         np.asarray(Zs, float), np.asarray(Us, float))
    return _finish(pred, f, const, h, slack, u_prev)


def _augmented_state(model: ControllerModel, x_hist: np.ndarray) -> np.ndarray:
    """z = [x(k); ...; x(k - d_max)] from the estimate history (rows newest first)."""
    if model.delay.d_max > 0:
        return np.ravel(x_hist)
    return x_hist[0] if x_hist.ndim > 1 else x_hist


def plan_cost(pred: Prediction, sq: StepQP, U: np.ndarray) -> float:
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
    sq = step_vectors(pred, model, mode, z, np.asarray(fa_hat, float), preview,
                      np.asarray(u_prev, float))
    return qpsolvers.Problem(pred.H, sq.f, pred.G, sq.h, None, None, pred.lb, pred.ub)

