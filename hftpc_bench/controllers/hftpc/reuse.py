"""Event-triggered hftpc (`resolve: when_needed`): keep the last certified (Q, Y, gamma) while
Kothare's invariance argument says it still holds, re-solve otherwise (docs/formulations.md
section 2b).

Kothare (1996), Theorem 2: a feasible (Q, Y, gamma) at x(k) makes the ellipsoid
{z : z' Q^-1 z <= 1} invariant for every vertex of the set under F = Y Q^-1, with the input
and output bounds met at every state inside it. So at a later step the same F is still a
certified robust gain, with the same bound gamma on the cost from there on, as long as

* the state of the LMI (the deviation from the target, with its delayed copies) is inside
  the ellipsoid: z(k)' Q^-1 z(k) <= 1 (Q in absolute units: s^2 Q_scaled);
* the problem is the same: the same vertex set (fault corners or not, the same modes), the
  same mode (its target map) and the same target (x_ss, u_ss: the reference has not moved);
* the fault estimate has not moved by more than FA_TOL (relative, infinity norm), and the
  bound room around the target (deviation_bounds) is at least what the solve was certified
  with, channel by channel (a looser bound keeps every certified constraint).

With the Lyapunov-Krasovskii delay method the certified region is V(k) / gamma <= 1 with
V / gamma = x' Q^-1 x + tr(G' W^-1 G) (G: the columns sqrt(n_j) x(k-j); the initial and
history LMIs [1 - tr T, x'; x, Q] >= 0 and [T, G'; G, W] >= 0 by Schur complements), which
the vertex LMIs make non-increasing: the same test with that value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from hftpc_bench.model.records import Mode

#: fault estimate moved by at most FA_TOL * (1 + |fa at the solve|_inf): "unchanged"
FA_TOL = 1e-6
#: target moved by at most TARGET_TOL * (1 + |target at the solve|_inf): "not moved"
TARGET_TOL = 1e-12

RESOLVE_CHOICES = ("every_step", "when_needed")


def _same(a: np.ndarray, b: np.ndarray, tol: float) -> bool:
    if a.shape != b.shape:
        return False
    scale = 1.0 + (float(np.abs(b).max()) if b.size else 0.0)
    return a.size == 0 or float(np.abs(a - b).max()) <= tol * scale


@dataclass(frozen=True)
class CertifiedGain:
    """The last certified solve and the conditions it was certified under."""

    key: tuple  # HFTPC._active_key: fault corners, modes
    mode: Mode
    chol: np.ndarray  # lower Cholesky factor of Q in absolute units (s^2 Q_scaled)
    chol_w: np.ndarray | None  # of W (LK only), absolute units (s^2 W_scaled)
    F: np.ndarray
    gamma: float  # the certified bound at the solve's state (absolute units)
    x_ss: np.ndarray
    u_ss: np.ndarray
    fa_hat: np.ndarray
    v: np.ndarray  # input bound room the solve used
    w: np.ndarray  # output bound room

    @classmethod
    def of(cls, key: tuple, mode: Mode, Q_scaled: np.ndarray, W_scaled: np.ndarray | None,
           s: float, F: np.ndarray, gamma: float, x_ss: np.ndarray, u_ss: np.ndarray,
           fa_hat: np.ndarray, v: np.ndarray, w: np.ndarray) -> CertifiedGain | None:
        """The record of an accepted solve; None if Q (or W) is not numerically positive
        definite (then nothing is reused)."""
        try:
            chol = np.linalg.cholesky((s * s) * 0.5 * (Q_scaled + Q_scaled.T))
            chol_w = (None if W_scaled is None else
                      np.linalg.cholesky((s * s) * 0.5 * (W_scaled + W_scaled.T)))
        except np.linalg.LinAlgError:
            return None
        return cls(key, mode, chol, chol_w, np.array(F), float(gamma), np.array(x_ss),
                   np.array(u_ss), np.array(fa_hat, float).reshape(-1), np.array(v),
                   np.array(w))

    def region_value(self, z: np.ndarray, G: np.ndarray | None = None) -> float:
        """z' Q^-1 z (+ tr(G' W^-1 G) with LK), by the Cholesky factors: <= 1 inside."""
        y = sla.solve_triangular(self.chol, z, lower=True, check_finite=False)
        value = float(y @ y)
        if self.chol_w is not None:
            if G is None:
                return float("inf")
            g = sla.solve_triangular(self.chol_w, G, lower=True, check_finite=False)
            value += float(np.sum(g * g))
        return value

    def holds(self, key: tuple, mode: Mode, z: np.ndarray, G: np.ndarray | None,
              x_ss: np.ndarray, u_ss: np.ndarray, fa_hat: np.ndarray, v: np.ndarray,
              w: np.ndarray) -> bool:
        """Whether this certified gain may be applied at LMI state z (module docstring)."""
        if key != self.key or mode is not self.mode:
            return False
        if not (_same(x_ss, self.x_ss, TARGET_TOL) and _same(u_ss, self.u_ss, TARGET_TOL)):
            return False
        if not _same(np.asarray(fa_hat, float).reshape(-1), self.fa_hat, FA_TOL):
            return False
        if v.shape != self.v.shape or w.shape != self.w.shape:
            return False
        if np.any(v < self.v) or np.any(w < self.w):
            return False
        return self.region_value(z, G) <= 1.0  # NaN fails too
