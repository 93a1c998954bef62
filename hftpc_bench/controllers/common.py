"""Pieces both controllers share: the current nominal model and the tracking target."""

from __future__ import annotations

import numpy as np

from hftpc_bench.controllers.trajectory import static_target
from hftpc_bench.model.records import ControllerModel, Mode
from hftpc_bench.model.systems import blend_modes


def current_mode(model: ControllerModel, weights: np.ndarray) -> Mode:
    """The active mode, or the membership-blended model for T-S systems."""
    return blend_modes(model.modes, weights)


def _close(a: list[float], b: list[float], tol: float) -> bool:
    """max_i |a_i - b_i| <= tol (False if any is NaN); floats: ~5x faster than numpy here."""
    for x, y in zip(a, b, strict=True):
        if not abs(x - y) <= tol:
            return False
    return True


class BlendKeeper:
    """`current_mode` for T-S memberships, kept while no membership has moved by more than
    `tolerance` since it was made (0: made anew every step). What a controller computes
    from the kept mode (a prediction, a target) can be kept with it, by identity."""

    def __init__(self, model: ControllerModel, tolerance: float) -> None:
        tolerance = float(tolerance)
        if not tolerance >= 0:
            raise ValueError(f"reblend_tolerance must be >= 0; found {tolerance}")
        self.model = model
        self.tolerance = tolerance
        self.mode: Mode | None = None
        self._weights: list[float] | None = None
        self.blends = 0  # blended models made (a rule's own mode is not counted)

    def mode_for(self, weights: np.ndarray) -> tuple[Mode, bool]:
        """(mode, kept): the kept mode, or a new one (a blend, or a rule at a vertex)."""
        w = np.asarray(weights, float)
        wl = w.tolist()
        if (self._weights is not None and self.tolerance > 0
                and _close(wl, self._weights, self.tolerance)):
            return self.mode, True  # type: ignore[return-value]
        mode = current_mode(self.model, w)
        self.mode, self._weights = mode, wl
        if not any(mode is md for md in self.model.modes):
            self.blends += 1
        return mode, False

    def reset(self) -> None:
        self.mode = self._weights = None


def tracking_target(model: ControllerModel, mode: Mode, reference: np.ndarray,
                    fa_hat: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(x_ss, u_ss) at which the tracked outputs equal `reference` for this mode.

    The estimated additive actuator fault enters as a known disturbance E f_hat, so that
    u_ss already contains its accommodation; at rest the delayed state equals the state,
    hence A + Ad.
    """
    return static_target(model, mode, reference, fa_hat)
