"""The data of the LMI problem at one step: weights, structure, scaling, deviation bounds.

docs/formulations.md sections 2 and 5. hftpc and hftpc-offline solve the min-max LMI in
deviation coordinates around the tracking target, scaled by the deviation's norm s so that
the problem stays conditioned near the target (the LMIs are homogeneous: F is unchanged and
gamma = s^2 gamma_scaled).
"""

from __future__ import annotations

import math

import numpy as np

from hftpc_bench.controllers.common import current_mode, tracking_target
from hftpc_bench.controllers.hftpc.lmi_records import LMIData, LMIStructure
from hftpc_bench.controllers.hftpc.polytope import VertexSet, lmi_state
from hftpc_bench.errors import DesignError
from hftpc_bench.model.records import ControllerModel, Mode, Scenario
from hftpc_bench.model.references import reference_value
from hftpc_bench.model.switching import ModeSelector

AT_TARGET_NORM = 1e-9  # below this deviation norm the last gain is kept (nothing to solve)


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


__all__ = ["AT_TARGET_NORM", "deviation_bounds", "initial_operating_point", "lk_weights",
           "lmi_state_weight", "lmi_structure", "scaled_data", "weight_factor"]
