"""Pieces both controllers share: the current nominal model and the tracking target."""

from __future__ import annotations

import numpy as np

from ..models import ControllerModel, Mode
from ..systems import blend_modes, steady_state_target
from .base import ControlContext


def current_mode(model: ControllerModel, weights: np.ndarray) -> Mode:
    """The active mode, or the membership-blended model for T-S systems."""
    return blend_modes(model.modes, weights)


def tracking_target(model: ControllerModel, mode: Mode, reference: np.ndarray,
                    fa_hat: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(x_ss, u_ss) at which the tracked outputs equal `reference` for this mode.

    The estimated additive actuator fault enters as a known disturbance E f_hat, so that
    u_ss already contains its accommodation; at rest the delayed state equals the state,
    hence A + Ad.
    """
    C_t = mode.C[list(model.tracked)]
    dist = None if fa_hat is None else mode.E @ fa_hat
    return steady_state_target(mode.A + mode.Ad, mode.B, C_t, reference, mode.c, dist,
                               R=model.R0)


def reference_now(ctx: ControlContext) -> np.ndarray:
    return ctx.reference
