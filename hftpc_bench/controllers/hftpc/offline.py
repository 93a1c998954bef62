"""hftpc-offline: Wan & Kothare (2003) offline robust MPC, a table of nested ellipsoids.

docs/formulations.md section 6. Offline, the min-max LMI of section 2 (with the input/output
constraints) is solved at points x_i = ratio^i x_0 along the initial deviation, adding
Q_i <= Q_{i-1} so the invariant ellipsoids E_i = {x : x'Q_i^-1 x <= 1} are nested; Q_i^-1 and
F_i are stored. Online a bisection finds the smallest ellipsoid holding x and the gain is
interpolated between F_i and F_{i+1}: microseconds instead of an SDP per step. The
guarantee of the interpolation needs condition (14) of the paper,
Q_i^-1 - (A_j + B_j F_{i+1})' Q_i^-1 (A_j + B_j F_{i+1}) > 0 for every i, j; it is checked and
reported, and the steps are certified only when it holds for the whole table.

While a loss of effectiveness is estimated (`loe_target`), the static target is the
fault-aware, bounded one of controllers/fault_targets.py (docs/formulations.md §7c) and
u_comp is dropped, as in hftpc; the table (designed around the target at t = 0) is unchanged.

The table is cached on disk (npz, written atomically) keyed by the scenario's content hash and
the settings, so a sweep or a second run does not solve the SDPs again.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from hftpc_bench.backends.sdp import check_sdp_solver
from hftpc_bench.controllers.base import ControlContext, ControllerInfo, ControlResult
from hftpc_bench.controllers.fault_targets import FaultTargets
from hftpc_bench.controllers.hftpc.lmi_problem import KothareProblem, settle_gc
from hftpc_bench.controllers.hftpc.polytope import build_vertex_set, lmi_state, resolve_method
from hftpc_bench.controllers.hftpc.settings import OfflineSettings
from hftpc_bench.controllers.hftpc.solve_attempts import certified_solve, solver_attempts
from hftpc_bench.controllers.hftpc.step_data import (
    AT_TARGET_NORM,
    deviation_bounds,
    initial_operating_point,
    lmi_structure,
    scaled_data,
)
from hftpc_bench.controllers.hftpc.targets import TargetCache
from hftpc_bench.controllers.registry import register
from hftpc_bench.errors import DesignError
from hftpc_bench.model.records import Scenario

TABLE_FORMAT = 1  # bump when the table's meaning changes (invalidates caches)
CERTIFICATE_TOL = 1e-6
LEVEL_TOL = 1e-6  # x on the boundary of E_i (each table point is) counts as inside
TABLE_BUILDS = {"count": 0}  # how many tables were solved in this process (tests, reports)


def cache_dir() -> Path:
    """${HFTPC_BENCH_CACHE:-~/.cache/hftpc-bench}/offline."""
    root = os.environ.get("HFTPC_BENCH_CACHE") or os.path.join(
        os.path.expanduser("~"), ".cache", "hftpc-bench")
    return Path(root) / "offline"


def _settings_hash(scenario: Scenario) -> str:
    st = scenario.settings_of("hftpc-offline")
    key = {"format": TABLE_FORMAT,
           "offline": st.model_dump(exclude={"compensate", "accept_certified_inaccurate",
                                             "loe_target"}),
           "delay": "augmented-reduced", "tol": CERTIFICATE_TOL,
           "accept_inaccurate": st.accept_certified_inaccurate}
    return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]


def cache_path(scenario: Scenario) -> Path:
    return cache_dir() / f"{scenario.content_hash}-{_settings_hash(scenario)}.npz"


def condition14(Qinv: np.ndarray, F: np.ndarray, A: tuple, B: tuple) -> np.ndarray:
    """(N-1, L) relative smallest eigenvalue of Q_i^-1 - Acl' Q_i^-1 Acl, Acl = A_j + B_j F_{i+1}.

    > 0 means the condition holds (strictly) for that (i, j).
    """
    N = Qinv.shape[0]
    out = np.full((max(N - 1, 0), len(A)), np.nan)
    for i in range(N - 1):
        P = Qinv[i]
        for j, (Aj, Bj) in enumerate(zip(A, B, strict=True)):
            Acl = Aj + Bj @ F[i + 1]
            M = P - Acl.T @ P @ Acl
            ev = np.linalg.eigvalsh(0.5 * (M + M.T))
            out[i, j] = ev[0] / max(float(np.linalg.norm(P, 2)), 1e-300)
    return out


class HFTPCOffline:
    """Offline ellipsoid table (healthy vertex set, all modes) with online interpolation."""

    name = "hftpc-offline"

    def __init__(self, scenario: Scenario, use_cache: bool = True) -> None:
        t_init = time.perf_counter()
        self.scenario = scenario
        self.model = scenario.model
        self.settings: OfflineSettings = scenario.settings_of("hftpc-offline")
        self.solver = check_sdp_solver(self.settings.sdp_solver)
        self.compensate = self.settings.compensate
        self.accept_inaccurate = self.settings.accept_certified_inaccurate
        method = resolve_method(self.model, "augmented")
        self.vset = build_vertex_set(self.model, None, faulty=False, method=method,
                                     reduce_delay=True)
        self.struct = lmi_structure(self.model, self.vset, nested=False)
        self.notes: list[str] = []
        self.table_source = "built"
        self.build_s = 0.0
        path = cache_path(scenario)
        table = self._load(path) if use_cache else None
        if table is None:
            t0 = time.perf_counter()
            table = self.build_table()
            self.build_s = time.perf_counter() - t0
            if use_cache:
                self._save(path, table)
        else:
            self.table_source = "cache"
        self.cache_file = str(path) if use_cache else None
        self._set_table(table)
        self._targets = TargetCache(self.model, self.settings.reblend_tolerance)
        self._u_min, self._u_max = self.model.bounds.u_min, self.model.bounds.u_max
        self._zero_u = np.zeros(self.model.m)
        self._zero_u.setflags(write=False)
        # §7c: a loss of effectiveness moves the target (inside the bounds), not u_comp
        self._loe = (FaultTargets(self.model) if self.settings.loe_target and self.compensate
                     else None)
        settle_gc()
        self.design_s = time.perf_counter() - t_init  # construction (table built or loaded)

    # -- offline ----------------------------------------------------------------------

    def build_table(self) -> dict[str, np.ndarray]:
        """Solve the nested sequence; stop at the first point without a certified solution."""
        TABLE_BUILDS["count"] += 1
        _, mode, _, x_ss, u_ss = initial_operating_point(self.scenario)
        dev0 = np.asarray(self.scenario.x0_hat, float) - x_ss
        if np.linalg.norm(dev0) < AT_TARGET_NORM:
            dev0 = np.eye(self.model.n)[0]
        hist0 = np.tile(dev0, (self.model.delay.d_max + 1, 1))
        v, w = deviation_bounds(self.model, self.struct, mode, u_ss, x_ss)
        if np.any(v <= 0) or np.any(w <= 0):
            raise DesignError("hftpc-offline: the tracking target at t = 0 leaves no room "
                              "inside the input/output bounds")
        plain = KothareProblem(self.struct)
        nested = KothareProblem(lmi_structure(self.model, self.vset, nested=True))
        attempts = solver_attempts(self.solver)
        Qs, Fs, gammas, points, solve_s = [], [], [], [], []
        for i in range(self.settings.n_ellipsoids):
            hist = (self.settings.ratio ** i) * hist0
            prob = plain if i == 0 else nested
            data, s = scaled_data(prob.struct, hist, v, w, None if i == 0 else Qs[-1])
            res = certified_solve(prob, data, attempts, CERTIFICATE_TOL,
                                  accept_inaccurate=self.accept_inaccurate)
            out, cert = res.outcome, res.cert
            if not res.accepted:
                why = cert.reason if (cert is not None and not cert.certified) else ", ".join(
                    res.tried)
                if i == 0:
                    raise DesignError(f"hftpc-offline: the LMI over the healthy vertex set "
                                      f"({self.vset.size} vertices) has no certified solution "
                                      f"at x̂(0) ({why})")
                self.notes.append(f"table stopped at {i} ellipsoids: point {i} has no "
                                  f"certified solution ({why})")
                break
            sol = out.solution
            Qs.append(sol.Q * s ** 2)
            Fs.append(sol.F)
            gammas.append(cert.gamma_certified * s ** 2)  # what (Q, Y) certify
            points.append(lmi_state(self.vset, hist))
            solve_s.append(out.solve_time_s)
        Q = np.array(Qs)
        Qinv = np.array([np.linalg.inv(0.5 * (q + q.T)) for q in Qs])
        Qinv = 0.5 * (Qinv + np.transpose(Qinv, (0, 2, 1)))
        F = np.array(Fs)
        c14 = condition14(Qinv, F, self.vset.A, self.vset.B)
        return {"Q": Q, "Qinv": Qinv, "F": F, "gamma": np.array(gammas),
                "points": np.array(points), "solve_s": np.array(solve_s), "cond14": c14,
                "format": np.array(TABLE_FORMAT), "nz": np.array(self.vset.nz)}

    def _set_table(self, table: dict[str, np.ndarray]) -> None:
        self.Q = table["Q"]
        self.Qinv = table["Qinv"]
        self.F = table["F"]
        self.gamma = table["gamma"]
        self.cond14 = table["cond14"]
        self.solve_s = table["solve_s"]
        self.n_table = int(self.Qinv.shape[0])
        self.cond14_ok = bool(np.all(self.cond14 > 0)) if self.cond14.size else True
        self.certified = self.cond14_ok

    def _load(self, path: Path) -> dict[str, np.ndarray] | None:
        """A cached table, or None when missing, unreadable or of another format."""
        try:
            with np.load(path) as z:
                table = {k: np.array(z[k]) for k in z.files}
        except Exception as exc:  # noqa: BLE001 - truncated (BadZipFile, EOFError), foreign
            if path.exists():
                self.notes.append(f"cached table {path} unreadable ({type(exc).__name__}); "
                                  "rebuilt")
            return None
        need = {"Q", "Qinv", "F", "gamma", "cond14", "solve_s", "format", "nz"}
        if not need <= set(table) or int(table["format"]) != TABLE_FORMAT \
                or int(table["nz"]) != self.vset.nz:
            return None
        return table

    def _save(self, path: Path, table: dict[str, np.ndarray]) -> None:
        """Write atomically: a temporary file in the same directory, then os.replace."""
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as fh:
                    np.savez(fh, **table)
                os.replace(tmp, path)
            except BaseException:
                if os.path.exists(tmp):
                    os.unlink(tmp)
                raise
        except OSError as exc:  # a read-only cache must not stop a run
            self.notes.append(f"table not cached ({exc})")

    # -- online -----------------------------------------------------------------------

    def lookup(self, z: np.ndarray) -> tuple[np.ndarray, int, float, int]:
        """(gain, index i, interpolation alpha, levels evaluated) for the LMI state z.

        i = -1 when z lies outside the largest ellipsoid (the outermost gain is used). The
        levels z'Q_i^-1 z of the whole table are computed at once (one einsum) and, the
        ellipsoids being nested, the largest i with level <= 1 is found by bisection on them.
        """
        N = self.n_table
        one = 1.0 + LEVEL_TOL
        lev = np.einsum("i,kij,j->k", z, self.Qinv, z)
        if lev[0] > one:
            return self.F[0], -1, 1.0, N
        if lev[-1] <= one:
            return self.F[-1], N - 1, 1.0, N
        lo, hi = 0, N - 1  # invariant: lev[lo] <= 1 < lev[hi]
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if lev[mid] <= one:
                lo = mid
            else:
                hi = mid
        a, b = float(lev[lo]), float(lev[lo + 1])
        alpha = (b - 1.0) / (b - a) if b - a > 1e-15 else 1.0
        alpha = min(max(alpha, 0.0), 1.0)
        return alpha * self.F[lo] + (1 - alpha) * self.F[lo + 1], lo, alpha, N

    def step(self, ctx: ControlContext) -> ControlResult:
        mode = self._targets.mode_for(ctx.mode_weights)
        loe, event = self._loe, None
        if loe is not None:
            event = loe.update(ctx.fa_hat, ctx.u_prev)
        fa = np.asarray(ctx.fa_hat, float).reshape(-1)
        u_comp = None
        if loe is not None and loe.active:  # §7c: the fault is in the target, counted once
            x_ss, u_ss = loe.static(mode, np.asarray(ctx.reference, float))
            u_center = u_ss
        else:
            x_ss, u_ss = self._targets(mode, np.asarray(ctx.reference, float))
            u_center = u_ss
        if (loe is None or not loe.active) and self.compensate and fa.size and np.any(fa):
            u_comp = -self._targets.pinv_B(mode) @ (mode.E @ fa)
            u_center = u_ss + u_comp
        d = self.model.delay.d_max
        hist = np.asarray(ctx.x_hist, float).reshape(-1, self.model.n)
        if hist.shape[0] < d + 1:
            hist = np.vstack([hist, np.repeat(hist[-1:], d + 1 - hist.shape[0], axis=0)])
        z = lmi_state(self.vset, hist[:d + 1] - x_ss)
        if not np.all(np.isfinite(z)):  # no ellipsoid holds a NaN: never "interpolated"
            u = np.clip(u_center, self._u_min, self._u_max)
            return ControlResult(u, "failed", 0.0, 0, False, float("nan"), "healthy",
                                 {"ellipsoid": -1}, error="the state estimate is not finite")
        t0 = time.perf_counter()
        F, i, alpha, steps = self.lookup(z)
        u = u_center + F @ z
        lookup_s = time.perf_counter() - t0
        u = np.clip(u, self._u_min, self._u_max)
        inside = i >= 0
        info: dict[str, Any] = {"F": F, "ellipsoid": i, "alpha": alpha,
                                "u_comp": self._zero_u if u_comp is None else u_comp}
        if loe is not None and loe.active:
            info["alpha_hat"] = loe.alpha.tolist()
        status = "interpolated" if inside else "outside_table"
        if not inside and float(z @ z) < AT_TARGET_NORM ** 2:
            status = "interpolated"
            inside = True
        return ControlResult(u, status, lookup_s, steps, bool(self.certified and inside),
                             float(self.gamma[max(i, 0)]), "healthy", info, gain=F,
                             event=event)

    def reset(self) -> None:
        """The table is the design; only the blended-model cache carries over steps."""
        self._targets = TargetCache(self.model, self.settings.reblend_tolerance)
        if self._loe is not None:
            self._loe.reset()

    def info(self) -> ControllerInfo:
        return ControllerInfo(solver=self.solver, route="table")

    def describe(self) -> dict:
        holds = (self.cond14 > 0) if self.cond14.size else np.zeros((0, self.vset.size), bool)
        failing = [(int(i), int(j)) for i, j in zip(*np.nonzero(~holds), strict=True)]
        return {
            "name": self.name,
            "settings": self.settings.model_dump(),
            "sdp_solver": self.solver,
            "vertex_set": self.vset.name,
            "vertices": self.vset.size,
            "n_ellipsoids": self.n_table,
            "table_source": self.table_source,
            "cache_file": self.cache_file,
            "build_s": self.build_s,
            "design_s": self.design_s,
            "table_solve_s_median": float(np.median(self.solve_s)) if self.solve_s.size
            else float("nan"),
            "gamma_0": float(self.gamma[0]),
            "condition14_holds": self.cond14_ok,
            "condition14_failing": failing[:50],
            "condition14_min": float(np.nanmin(self.cond14)) if self.cond14.size
            else float("nan"),
            "certified": self.certified,
            "reblend_tolerance": self._targets.reblend_tolerance,
            "blended_models": self._targets.blends,
            "loe_target": None if self._loe is None else self._loe.describe(),
            "notes": list(self.notes) + [
                "table designed for the bounds around the target at t = 0 and the healthy "
                "vertex set over all modes; LOE corners are not used after a fault"],
        }


@register("hftpc-offline", settings=OfflineSettings, aliases=("hftpc_offline",))
def build(scenario: Scenario) -> HFTPCOffline:
    """Factory for the registry: solves (or loads) the ellipsoid table."""
    return HFTPCOffline(scenario)


__all__ = ["HFTPCOffline", "TABLE_BUILDS", "build", "cache_dir", "cache_path", "condition14"]
