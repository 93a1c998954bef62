"""A dynamically consistent reference trajectory, shared by both controllers (methods.md,
"Tracking targets").

A static target (x_ss(r), u_ss(r)) has zero velocity, so a cost on every state fights the
motion a moving reference needs. From the preview r(0..L-1) and a fault estimate f this
module computes a state/input trajectory that satisfies the model's dynamics exactly,

    z(i+1) = Abar z(i) + Bbar u(i) + [c + E f; 0],   z(i) = [x(i); x(i-1); ...; x(i-d_max)]

(the delay at the model's nominal value, as qp-mpc's prediction takes it), and whose tracked
outputs follow r, as the least-squares solution of

    sum_{i=0}^{L-1} W |C_t x(i) - r(i)|^2 + |u(i) - u_ss(r(i))|^2_R0 + rho |x(i) - x_ss(r(i))|^2
    + sum_{j=1}^{d_max} W |x(-j) - x(0)|^2

over the initial history z(0) and the inputs u(0..L-1); (x_ss, u_ss) is the static target of
the same model and fault. The last term holds the past of the initial history at x(0): left
free, the least squares would pick a past (through the delayed term) that no real motion
had, only to shape the first samples. The solution is affine in (r, f), so it is computed once
per mode (`trajectory_map`) and a step is one matrix-vector product (`TrajectoryMap.at`).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import scipy.linalg as sla

from hftpc_bench.model.records import ControllerModel, Mode, ReferenceSpec
from hftpc_bench.model.systems import delay_augment, steady_state_target

__all__ = ["RHO", "SMOOTH_KINDS", "TRACKING_WEIGHT", "Trajectory", "TrajectoryLS", "TrajectoryMap",
           "resolve_target", "trajectory_ls", "trajectory_map"]

#: weight of the tracked outputs against the reference (the input term has weight R0). The
#: initial state is free, so a weight too small lets the trajectory start with whatever
#: velocity saves input and coast: measured with W = 1e4 on a test system (A = [[1, .1],
#: [0, .9]], R0 = 1, 0.2 Hz sine of 0.5) the closed loop of qp-mpc on the exact model kept a
#: 0.18 error, 0.0099 with 1e6, 0.0004 with 1e8; the 0.25 Hz arm, IAE qp-mpc 0.015 / 0.011 /
#: 0.013, hftpc 0.0098 / 0.0083 / 0.0062 (with the arm's measurement_cov [2.5e-7, 2.5e-5])
TRACKING_WEIGHT = 1e6
#: small weight of the states against their static targets: makes the solution unique and
#: holds the states the tracked output does not pin. Measured on the pendulum's model (a
#: 0.05 rad, 0.5 Hz sine of the angle): with 1e-6 the trajectory started the cart at -30 m
#: and 102 m/s (hftpc then found no feasible target), with 1e-4 at -3 m, with 1e-2 at
#: -0.016 m for an angle error of 2.3e-4 rad; the arm's IAE moved by < 5 % (0.0085 -> 0.0083)
RHO = 1e-2
#: reference kinds that move smoothly; the others are piecewise constant (static target)
SMOOTH_KINDS = frozenset({"sine", "raised_cosine"})


def resolve_target(setting: str, references: Sequence[ReferenceSpec]
                   ) -> Literal["trajectory", "static"]:
    """`auto`: the trajectory when every reference moves smoothly (sine, raised cosine),
    the static target when any is piecewise constant (constant, step, phases)."""
    if setting in ("trajectory", "static"):
        return setting  # type: ignore[return-value]
    if setting != "auto":
        raise ValueError(f"target must be trajectory, static or auto; found {setting!r}")
    smooth = bool(references) and all(r.kind in SMOOTH_KINDS for r in references)
    return "trajectory" if smooth else "static"


@dataclass(frozen=True)
class Trajectory:
    """One evaluated trajectory: z(0..L) as rows (L+1, nz), u(0..L-1) as rows (L, m)."""

    z: np.ndarray
    u: np.ndarray
    n: int

    @property
    def x(self) -> np.ndarray:
        """x(0..L) as rows (L+1, n)."""
        return self.z[:, :self.n]


@dataclass(frozen=True, eq=False)
class TrajectoryMap:
    """vec([z(0..L); u(0..L-1)]) = Kr vec(r) + Kf f + k0 for one mode and preview length L.

    `with_fault`: f enters the dynamics (c + E f) and the static targets; without it the
    trajectory is the fault-free one (f is ignored, Kf = 0).
    """

    L: int
    n: int
    m: int
    q: int
    nz: int
    d_nom: int
    with_fault: bool
    Abar: np.ndarray
    Bbar: np.ndarray
    ebar0: np.ndarray  # [c; 0]
    Ebar: np.ndarray  # [E; 0]
    Kr: np.ndarray  # ((L+1) nz + L m, L q)
    Kf: np.ndarray  # ((L+1) nz + L m, m)
    k0: np.ndarray  # ((L+1) nz + L m,)

    @property
    def n_z(self) -> int:
        """Rows of the stacked z(0..L)."""
        return (self.L + 1) * self.nz

    def rows(self, z_stages: Sequence[int] = (), u_stages: Sequence[int] = ()
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Kr, Kf, k0) restricted to the given stages of z and of u, in that order."""
        idx = [np.arange(i * self.nz, (i + 1) * self.nz) for i in z_stages]
        idx += [self.n_z + np.arange(i * self.m, (i + 1) * self.m) for i in u_stages]
        sel = np.concatenate(idx) if idx else np.zeros(0, int)
        return self.Kr[sel], self.Kf[sel], self.k0[sel]

    def at(self, preview: np.ndarray, f: np.ndarray | None = None) -> Trajectory:
        """The trajectory for this preview (L, q) and fault estimate (m,)."""
        r = np.asarray(preview, float).reshape(self.L * self.q)
        v = self.Kr @ r + self.k0
        if self.with_fault and f is not None:
            v += self.Kf @ np.asarray(f, float)
        z = v[:self.n_z].reshape(self.L + 1, self.nz)
        u = v[self.n_z:].reshape(self.L, self.m)
        return Trajectory(z, u, self.n)


@dataclass(frozen=True, eq=False)
class StaticTargetMap:
    """(x_ss, u_ss) as an affine map of (r, f): x_ss = x0 + Lxr r + Lxf f, u_ss likewise.

    The steady-state target (`systems.steady_state_target`: the least-input-effort
    equilibrium with the tracked outputs at r, the fault E f a known disturbance, the delayed
    state equal to the state at rest) is a least-squares (minimum-norm) solve, hence affine;
    probing it once per mode keeps ~20 lstsq calls per step out of the loop. `affine` says
    whether the probe's check at a random point held (if not, callers solve per step).
    """

    affine: bool
    x0: np.ndarray
    u0: np.ndarray
    Lxr: np.ndarray  # (n, q)
    Lur: np.ndarray  # (m, q)
    Lxf: np.ndarray  # (n, m)
    Luf: np.ndarray  # (m, m)


NO_STATIC_TARGET = StaticTargetMap(False, *(np.zeros((0, 0)),) * 6)


def static_target(model: ControllerModel, mode: Mode, r: np.ndarray,
                  f: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(x_ss, u_ss) at which the tracked outputs equal r for this mode, with the estimated
    additive actuator fault f as a known disturbance E f (so u_ss holds its accommodation)."""
    C_t = mode.C[list(model.tracked)]
    dist = None if f is None else mode.E @ f
    return steady_state_target(mode.A + mode.Ad, mode.B, C_t, r, mode.c, dist, R=model.R0)


def static_target_map(model: ControllerModel, mode: Mode) -> StaticTargetMap:
    """Probe `static_target` at r = 0, f = 0 and the unit vectors; check it at a random
    (seeded) point."""
    q, m = len(model.tracked), mode.m
    zr, zf = np.zeros(q), np.zeros(m)
    x0, u0 = static_target(model, mode, zr, zf)
    cols = [static_target(model, mode, np.eye(q)[j], zf) for j in range(q)]
    Lxr = np.column_stack([c[0] - x0 for c in cols]) if q else np.zeros((mode.n, 0))
    Lur = np.column_stack([c[1] - u0 for c in cols]) if q else np.zeros((m, 0))
    cols = [static_target(model, mode, zr, np.eye(m)[j]) for j in range(m)]
    Lxf = np.column_stack([c[0] - x0 for c in cols])
    Luf = np.column_stack([c[1] - u0 for c in cols])
    rng = np.random.default_rng(12345)
    r, f = rng.standard_normal(q), rng.standard_normal(m)
    xt, ut = static_target(model, mode, r, f)
    xa, ua = x0 + Lxr @ r + Lxf @ f, u0 + Lur @ r + Luf @ f
    scale = 1.0 + np.abs(np.concatenate([xt, ut])).max()
    affine = bool(np.abs(np.concatenate([xt - xa, ut - ua])).max() <= 1e-9 * scale)
    return StaticTargetMap(affine, x0, u0, Lxr, Lur, Lxf, Luf)


@dataclass(frozen=True, eq=False)
class TrajectoryLS:
    """The least-squares problem of the module docstring for one mode and preview length:
    min |M theta - (Pr r + Pf f + p0)|^2 over theta = [z(0); u(0..L-1)], and how theta
    gives the trajectory: z(0..L) = Sz theta + Se e, e = ebar0 + Ebar f (f only with the
    fault), u(0..L-1) = Su theta. fault_targets.py adds the input bounds to it."""

    L: int
    n: int
    m: int
    q: int
    nz: int
    d_nom: int
    with_fault: bool
    Abar: np.ndarray
    Bbar: np.ndarray
    ebar0: np.ndarray
    Ebar: np.ndarray
    M: np.ndarray
    Pr: np.ndarray
    Pf: np.ndarray
    p0: np.ndarray
    Sz: np.ndarray
    Se: np.ndarray
    Su: np.ndarray


def trajectory_ls(model: ControllerModel, mode: Mode, L: int, *, with_fault: bool,
                  weight: float = TRACKING_WEIGHT, rho: float = RHO) -> TrajectoryLS:
    """The least-squares problem whose solution `trajectory_map` maps (one mode)."""
    L = int(L)
    if L < 1:
        raise ValueError(f"the preview needs at least one sample; found L = {L}")
    n, m, q = mode.n, mode.m, len(model.tracked)
    d_max = int(model.delay.d_max)
    d_nom = int(model.delay.nominal) if d_max > 0 else 0
    Abar, Bbar = delay_augment(np.asarray(mode.A, float), np.asarray(mode.Ad, float),
                               np.asarray(mode.B, float), d_nom, d_max)
    nz = Abar.shape[0]
    ebar0 = np.zeros(nz)
    ebar0[:n] = mode.c
    Ebar = np.zeros((nz, m))
    Ebar[:n] = mode.E
    C_t = np.asarray(mode.C, float)[list(model.tracked)]
    st = static_target_map(model, mode)
    x0s, Xr, u0s, Ur = st.x0, st.Lxr, st.u0, st.Lur
    # without the fault the trajectory is the fault-free one (f is ignored)
    Xf, Uf = (st.Lxf, st.Luf) if with_fault else (np.zeros((n, m)), np.zeros((m, m)))

    # z(0..L) stacked = Sz theta + Se e, theta = [z(0); u(0..L-1)], e = ebar0 + Ebar f
    n_th = nz + L * m
    Sz = np.zeros(((L + 1) * nz, n_th))
    Se = np.zeros(((L + 1) * nz, nz))
    Sz[:nz, :nz] = np.eye(nz)
    for i in range(L):
        blk, nxt = slice(i * nz, (i + 1) * nz), slice((i + 1) * nz, (i + 2) * nz)
        Sz[nxt] = Abar @ Sz[blk]
        Sz[nxt, nz + i * m:nz + (i + 1) * m] += Bbar
        Se[nxt] = Abar @ Se[blk] + np.eye(nz)
    Su = np.hstack([np.zeros((L * m, nz)), np.eye(L * m)])  # u(0..L-1) from theta

    # residual rows: M theta + Me e - (Pr r + Pf f + p0)
    sw, sr = np.sqrt(float(weight)), np.sqrt(float(rho))
    Rh = sla.sqrtm(np.asarray(model.R0, float)).real
    rows_M, rows_Me, rows_r, rows_f, rows_0 = [], [], [], [], []

    def add(M, Me, Pr, Pf, p0):
        rows_M.append(M)
        rows_Me.append(Me)
        rows_r.append(Pr)
        rows_f.append(Pf)
        rows_0.append(p0)

    for i in range(L):
        Sxi, Sei = Sz[i * nz:i * nz + n], Se[i * nz:i * nz + n]
        pick = np.zeros((q, L * q))
        pick[:, i * q:(i + 1) * q] = np.eye(q)
        add(sw * C_t @ Sxi, sw * C_t @ Sei, sw * pick, np.zeros((q, m)), np.zeros(q))
        add(Rh @ Su[i * m:(i + 1) * m], np.zeros((m, nz)), Rh @ Ur @ pick, Rh @ Uf,
            Rh @ u0s)
        add(sr * Sxi, sr * Sei, sr * Xr @ pick, sr * Xf, sr * x0s)
    for j in range(1, d_max + 1):  # the past x(-j) of the initial history: held at x(0)
        rows = np.zeros((n, n_th))
        rows[:, j * n:(j + 1) * n] = np.eye(n)
        rows[:, :n] -= np.eye(n)
        add(sw * rows, np.zeros((n, nz)), np.zeros((n, L * q)), np.zeros((n, m)), np.zeros(n))
    M = np.vstack(rows_M)
    Me = np.vstack(rows_Me)
    # e = ebar0 + Ebar f (f only if with_fault): move Me e to the right-hand side
    Pr = np.vstack(rows_r)
    Pf = np.vstack(rows_f) - (Me @ Ebar if with_fault else 0.0)
    p0 = np.concatenate(rows_0) - Me @ ebar0
    return TrajectoryLS(L, n, m, q, nz, d_nom, with_fault, Abar, Bbar, ebar0, Ebar, M, Pr,
                        Pf, p0, Sz, Se, Su)


def trajectory_map(model: ControllerModel, mode: Mode, L: int, *, with_fault: bool,
                   weight: float = TRACKING_WEIGHT, rho: float = RHO) -> TrajectoryMap:
    """The least-squares trajectory of the module docstring as an affine map (one mode)."""
    ls = trajectory_ls(model, mode, L, with_fault=with_fault, weight=weight, rho=rho)
    L, m, q = ls.L, ls.m, ls.q
    sol, *_ = sla.lstsq(ls.M, np.hstack([ls.Pr, ls.Pf, ls.p0[:, None]]))
    Tr, Tf, t0 = sol[:, :L * q], sol[:, L * q:L * q + m], sol[:, -1]
    Sz, Se, Su, Ebar = ls.Sz, ls.Se, ls.Su, ls.Ebar
    Kr = np.vstack([Sz @ Tr, Su @ Tr])
    Kf = np.vstack([Sz @ Tf + (Se @ Ebar if with_fault else 0.0), Su @ Tf])
    if not with_fault:
        Kf = np.zeros_like(Kf)
    k0 = np.concatenate([Sz @ t0 + Se @ ls.ebar0, Su @ t0])
    return TrajectoryMap(L, ls.n, m, q, ls.nz, ls.d_nom, with_fault, ls.Abar, ls.Bbar,
                         ls.ebar0, Ebar, Kr, Kf, k0)


class TrajectoryMaps:
    """The trajectory maps of one model, built once per (mode, preview length) and kept:
    the modes of a switched model persist, a T-S blend is a new mode object whenever it is
    re-blended, so the cache is bounded. `prepare(map, mode)` turns a new map into what the
    caller keeps (e.g. only the rows it reads); `built` counts the maps built."""

    def __init__(self, model: ControllerModel, *, with_fault: bool, max_maps: int = 16,
                 prepare: Callable[[TrajectoryMap, Mode], Any] | None = None) -> None:
        self.model = model
        self.with_fault = with_fault
        self.max_maps = int(max_maps)
        self.prepare = prepare
        self._maps: dict[tuple[int, int], tuple[Mode, Any]] = {}  # holds the mode: its id
        self.built = 0                                             # stays its own

    def get(self, mode: Mode, L: int) -> Any:
        key = (id(mode), int(L))
        got = self._maps.get(key)
        if got is None or got[0] is not mode:
            tm = trajectory_map(self.model, mode, L, with_fault=self.with_fault)
            if len(self._maps) >= self.max_maps:
                self._maps.clear()
            got = self._maps[key] = (mode, tm if self.prepare is None else self.prepare(tm, mode))
            self.built += 1
        return got[1]

