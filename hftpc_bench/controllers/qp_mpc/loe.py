"""The QP-MPCs under an estimated loss of effectiveness (docs/formulations.md §7c).

While fault_targets.py estimates a loss alpha_hat, qp-mpc predicts with the faulty input
matrix B (I - diag(alpha_hat)) and the rest of the estimate f_add = fa_hat + alpha_hat u(k-1)
held over the horizon (the additive part the loss explains is not added again as E fa_hat),
and tracks fault_targets.py's stage targets (in the delivered inputs, inside
(1 - alpha_hat)[u_min, u_max], as hftpc's). The target trajectory then satisfies the
prediction exactly: z_r(i+1) = Abar z_r(i) + B (1 - alpha_hat) u_r(i) + c + E f_add.

The condensed matrices depend on B, so `LOEPredictions` keeps one per (mode, alpha_hat):
fault_targets.py moves the kept alpha_hat only when its fit leaves it by more than
`ALPHA_TOLERANCE` (0.02), so they are re-made only then (and per kept T-S blend).
`loe_stage_targets` assembles the stage targets both QP-MPCs read.
"""

from __future__ import annotations

import numpy as np

from hftpc_bench.controllers.fault_targets import FaultTargets, faulty_mode
from hftpc_bench.controllers.qp_mpc.condensing import (
    Prediction,
    prediction_matrices,
    stage_rows,
)
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.model.records import ControllerModel, Mode

__all__ = ["LOEPredictions", "loe_stage_targets"]


class LOEPredictions:
    """qp-mpc's condensed predictions with B (I - diag(alpha)), one per (mode, alpha), kept
    (bounded: T-S blends and alpha values come and go). `built` counts them."""

    MAX_KEPT = 8

    def __init__(self, model: ControllerModel, settings: QPMPCSettings) -> None:
        self.model = model
        # the stage targets come from fault_targets.py: no target map of its own
        self.settings = settings.model_copy(update={"target": "static"})
        self._kept: dict[tuple[int, bytes], tuple[Mode, Prediction]] = {}
        self.built = 0
        self.dare_failures = 0

    def get(self, mode: Mode, alpha: np.ndarray) -> Prediction:
        key = (id(mode), np.asarray(alpha, float).tobytes())
        got = self._kept.get(key)
        if got is None or got[0] is not mode:
            if len(self._kept) >= self.MAX_KEPT:
                self._kept.clear()
            pred = prediction_matrices(self.model, faulty_mode(mode, alpha), self.settings,
                                       probe_target=False)
            got = self._kept[key] = (mode, pred)
            self.built += 1
            if pred.terminal_note is not None and self.settings.terminal == "dare":
                self.dare_failures += 1
        return got[1]


def loe_stage_targets(loe: FaultTargets, model: ControllerModel, mode: Mode,
                      preview: np.ndarray, z: np.ndarray, N: int, nz: int, trajectory: bool
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zs (N nz,), Us (N m,), Zr (N, nz): fault_targets.py's targets of the states
    z_1..z_N, of the commands u_0..u_{N-1} and of the states at the inputs' stages.

    `trajectory`: its reference trajectory for the preview r(k..k+N) (a shorter preview
    holds its last row; the delayed copies are its own past when its augmented state is
    the prediction's, else x_r repeated); else its static targets at the preview rows of
    each stage (the last row repeated past the preview), x_ss in every delayed copy."""
    preview = np.atleast_2d(preview)
    if trajectory:
        if preview.shape[0] < N + 1:
            preview = np.vstack([preview, np.repeat(preview[-1:], N + 1 - preview.shape[0], 0)])
        tr = loe.trajectory(mode, preview, z)
        Z = tr.z[:N + 1] if tr.z.shape[1] == nz else np.tile(tr.x[:N + 1], (1, nz // tr.n))
        return Z[1:].ravel(), tr.u[:N].ravel(), Z[:N]
    ix, iu = stage_rows(preview.shape[0], N)
    got: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
    rows = []
    for r in preview:
        key = r.tobytes()
        if key not in got:
            got[key] = loe.static(mode, r)
        rows.append(got[key])
    reps = nz // model.n
    Xs = np.array([rows[j][0] for j in ix])
    return (np.tile(Xs, (1, reps)).ravel(), np.concatenate([rows[j][1] for j in iu]),
            np.tile(np.array([rows[j][0] for j in iu]), (1, reps)))
