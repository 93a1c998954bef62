"""The tracking target of a step, cached: static (x_ss, u_ss) or the reference trajectory's
(x_r(0), u_r(0)), and pinv(B) of the fault compensation.

docs/methods.md, "Tracking targets". Both are affine in the reference for a fixed mode, so
they are probed (or mapped) once per mode and a step is one small product.
"""

from __future__ import annotations

import numpy as np

from hftpc_bench.controllers.common import BlendKeeper, tracking_target
from hftpc_bench.controllers.trajectory import TrajectoryMap, TrajectoryMaps
from hftpc_bench.model.records import ControllerModel, Mode


class TargetCache:
    """tracking_target(mode, r) without a least-squares solve per step.

    The target is affine in r for a given mode, so for the model's own modes (switched
    systems) it is probed once and checked at a random point; a map that is not affine is
    evaluated every step. Also caches pinv(B) of each mode for the fault compensation.

    T-S models: `mode_for(weights)` blends the rules, and keeps that blend while no
    membership has moved by more than `reblend_tolerance` since it was made (0: a new blend
    every step), as qp-mpc keeps its blended prediction; the target of the kept blend at the
    last reference, and its pinv(B), are reused with it.
    """

    def __init__(self, model: ControllerModel, reblend_tolerance: float = 0.0) -> None:
        self.model = model
        self._maps: dict[int, tuple | bool] = {}
        self._pinv: dict[int, np.ndarray] = {}
        self._index = {id(md): i for i, md in enumerate(model.modes)}
        self._keeper = BlendKeeper(model, reblend_tolerance)
        self._blend: Mode | None = None  # the kept blend the two caches below belong to
        self._blend_target: tuple[bytes, tuple[np.ndarray, np.ndarray]] | None = None
        self._blend_pinv: np.ndarray | None = None

    @property
    def reblend_tolerance(self) -> float:
        return self._keeper.tolerance

    @property
    def blends(self) -> int:
        """Blended models made (for describe)."""
        return self._keeper.blends

    def mode_for(self, weights: np.ndarray) -> Mode:
        """current_mode(model, weights), with the blend kept within the tolerance."""
        mode, _ = self._keeper.mode_for(weights)
        if mode is not self._blend and self._key(mode) is None:  # a new blend
            self._blend = mode
            self._blend_target = self._blend_pinv = None
        return mode

    def _key(self, mode: Mode) -> int | None:
        i = self._index.get(id(mode))  # identity, not equality: a blend is never cached
        return i if i is not None and self.model.modes[i] is mode else None

    def __call__(self, mode: Mode, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = self._key(mode)
        if key is None:
            if mode is not self._blend:
                return tracking_target(self.model, mode, r, None)
            rb = np.asarray(r, float).tobytes()
            got = self._blend_target
            if got is None or got[0] != rb:
                got = self._blend_target = (rb, tracking_target(self.model, mode, r, None))
            x_ss, u_ss = got[1]
            return x_ss.copy(), u_ss.copy()
        aff = self._maps.get(key)
        if aff is None:
            q = len(self.model.tracked)
            x0, u0 = tracking_target(self.model, mode, np.zeros(q), None)
            cols = [tracking_target(self.model, mode, np.eye(q)[j], None) for j in range(q)]
            Lx = np.column_stack([c[0] - x0 for c in cols]) if q else np.zeros((len(x0), 0))
            Lu = np.column_stack([c[1] - u0 for c in cols]) if q else np.zeros((len(u0), 0))
            rt = np.random.default_rng(7).standard_normal(q)
            xt, ut = tracking_target(self.model, mode, rt, None)
            ok = np.allclose(x0 + Lx @ rt, xt, rtol=1e-9, atol=1e-12) and np.allclose(
                u0 + Lu @ rt, ut, rtol=1e-9, atol=1e-12)
            aff = self._maps[key] = (x0, Lx, u0, Lu) if ok else False
        if aff is False:
            return tracking_target(self.model, mode, r, None)
        x0, Lx, u0, Lu = aff
        return x0 + Lx @ r, u0 + Lu @ r

    def pinv_B(self, mode: Mode) -> np.ndarray:
        key = self._key(mode)
        if key is None:
            if mode is not self._blend:
                return np.linalg.pinv(mode.B)
            if self._blend_pinv is None:
                self._blend_pinv = np.linalg.pinv(mode.B)
            return self._blend_pinv
        if key not in self._pinv:
            self._pinv[key] = np.linalg.pinv(mode.B)
        return self._pinv[key]


class TrajectoryTargets:
    """(x_r(0), u_r(0)) of the fault-free reference trajectory (trajectory.py) of a mode for
    a preview: the map's x(0), u(0) rows are kept once per (mode, preview length,
    trajectory.TrajectoryMaps) and a step is one small product. Fault-free because hftpc
    adds u_comp = -B^+ E f_hat itself (counted once)."""

    MAX_MAPS = 16  # T-S blends come and go: keep the cache small

    def __init__(self, model: ControllerModel) -> None:
        self.model = model
        self._maps = TrajectoryMaps(model, with_fault=False, max_maps=self.MAX_MAPS,
                                    prepare=self._rows)

    @staticmethod
    def _rows(tm: TrajectoryMap, mode: Mode) -> tuple[np.ndarray, np.ndarray]:
        K, _, k0 = tm.rows(z_stages=(0,), u_stages=(0,))
        keep = np.r_[0:mode.n, tm.nz:tm.nz + mode.m]  # x(0) and u(0)
        return np.ascontiguousarray(K[keep]), k0[keep]

    @property
    def built(self) -> int:
        return self._maps.built

    def __call__(self, mode: Mode, preview: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        K, k0 = self._maps.get(mode, preview.shape[0])
        v = K @ preview.ravel()
        v += k0
        n = mode.n
        return v[:n], v[n:]


__all__ = ["TargetCache", "TrajectoryTargets"]
