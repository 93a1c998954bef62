"""HFTPC: online robust min-max MPC by LMIs (Kothare 1996) with fault-triggered vertex sets.

docs/formulations.md sections 2-5. Each step minimises an upper bound gamma on the worst-case
infinite-horizon cost over the current vertex set (polytope.py) at the current deviation from
the tracking target, and applies u = u_ss + F (x_hat - x_ss) + u_comp with F = Y Q^-1. Before
the fault detector fires the healthy set is used; afterwards the set with the LOE corners and
the estimated-fault compensation u_comp = -B^+ E f_a_hat (Algorithm 3.2, soundly). Every solve
is checked in numpy (certificate.py) and an uncertified gain is never applied. While a loss
of effectiveness is estimated, the target is the fault-aware, bounded one of
controllers/fault_targets.py (docs/formulations.md §7c) and u_comp is dropped.

One problem is built per vertex set with cvxpy Parameters (DPP) and re-solved each step
(lmi_problem.py): with Clarabel directly from its prebuilt cone program (backend "direct", the
default), or through cvxpy; the attempts and the certificate of one solve are in
solve_attempts.py. It is solved in coordinates scaled by s = ||x|| so that it stays
conditioned near the target (the LMIs are homogeneous: F is unchanged and gamma = s^2
gamma_scaled; step_data.py), and inside lmi_problem also per state component and in gamma.
The tracking target of a step is cached in targets.py.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from hftpc_bench.backends.sdp import check_sdp_solver
from hftpc_bench.controllers.base import ControlContext, ControllerInfo, ControlResult
from hftpc_bench.controllers.fault_targets import FaultTargets
from hftpc_bench.controllers.hftpc.lmi_problem import KothareProblem, settle_gc
from hftpc_bench.controllers.hftpc.lmi_records import LMIData, LMIStructure, SolveOutcome
from hftpc_bench.controllers.hftpc.polytope import (
    VertexSet,
    build_vertex_set,
    has_fault_corners,
    lmi_state,
    resolve_method,
)
from hftpc_bench.controllers.hftpc.reuse import CertifiedGain
from hftpc_bench.controllers.hftpc.settings import HFTPCSettings
from hftpc_bench.controllers.hftpc.solve_attempts import (
    CertifiedSolve,
    certified_solve,
    solver_attempts,
)
from hftpc_bench.controllers.hftpc.step_data import (
    AT_TARGET_NORM,
    deviation_bounds,
    initial_operating_point,
    lmi_state_weight,
    lmi_structure,
    scaled_data,
)
from hftpc_bench.controllers.hftpc.targets import TargetCache, TrajectoryTargets
from hftpc_bench.controllers.registry import register
from hftpc_bench.controllers.trajectory import resolve_target
from hftpc_bench.errors import DesignError
from hftpc_bench.evaluation.statuses import StepStatus
from hftpc_bench.model.records import Mode, Scenario
from hftpc_bench.model.systems import uncontrollable_modes, unobservable_modes


def _fmt_eig(lam: complex) -> str:
    if abs(lam.imag) < 1e-9:
        return str(round(lam.real, 4))
    return f"{lam.real:.4g}{lam.imag:+.4g}j"


class HFTPC:
    """Online LMI min-max MPC with a fault-triggered switch of the vertex set."""

    name = "hftpc"

    def __init__(self, scenario: Scenario, design: bool = True) -> None:
        t0 = time.perf_counter()
        self.scenario = scenario
        self.model = scenario.model
        self.settings: HFTPCSettings = scenario.settings_of("hftpc")
        st = self.settings
        self.solver = check_sdp_solver(st.sdp_solver)
        self.fallback = check_sdp_solver(st.fallback_solver) if st.fallback_solver else None
        self.method = resolve_method(self.model, st.delay_method)
        self.use_fault_corners = bool(st.fault_corners and has_fault_corners(self.model))
        self.solver_options: dict[str, dict] = {}  # extra per-solver options (tests, tuning)
        self._problems: dict[tuple, KothareProblem] = {}
        self.operation = "all-modes"
        self.design_notes: list[str] = []
        self.uncertifiable_modes: dict[int, str] = {}
        self.design_gamma = float("nan")
        self.design_certified: bool | None = None
        self._F: np.ndarray | None = None  # last certified gain
        self._last_faulty = False  # Algorithm 3.2 starts on the healthy set
        self._design_at_x0 = True
        self.counts = {"steps": 0, "solves": 0, "failed": 0, "uncertified": 0, "fallback": 0,
                       "over_budget": 0, "reused": 0}
        # resolve: when_needed (reuse.py): the last certified solve, while it still holds
        self._when_needed = st.resolve == "when_needed"
        self._certified: CertifiedGain | None = None
        # the solver calls' largest overrun of time_limit_s in a step: a solver checks its limit
        # between iterations and a call cannot be interrupted, so the budget can be exceeded
        # by up to one iteration (docs/methods.md); the overrun is recorded, not hidden
        self.max_over_budget_s = 0.0
        self._design_out_of_time = False
        self._targets = TargetCache(self.model, st.reblend_tolerance)
        # "auto": the reference trajectory for smooth references, the static target otherwise
        self.target = resolve_target(st.target, scenario.references)
        self._trajectory = TrajectoryTargets(self.model) if self.target == "trajectory" else None
        self._ref_past: list[np.ndarray] = []  # x_r(0) of the last d_max steps, newest first
        # §7c: a loss of effectiveness moves the target (inside the bounds), not u_comp
        self._loe = (FaultTargets(self.model) if st.loe_target and st.compensate else None)
        self._one_hot = self.model.switching.kind != "fuzzy" or len(self.model.modes) == 1
        if design:
            self.design_check()
            settle_gc()
        # what reset() returns the problems to: those the design built, with its warm starts
        self._designed = {key: (p.gamma_hint, p.last_scaled_gamma, p.n_solves)
                          for key, p in self._problems.items()}
        self.design_s = time.perf_counter() - t0  # construction: problems, design solves

    def reset(self) -> None:
        """Back to the state right after the design: no gain, the healthy set, no counts, no
        reference history; problems built by steps are dropped and the design's own get
        their warm start (gamma hint) back."""
        self._F = None
        self._certified = None
        self._last_faulty = False
        self.counts = dict.fromkeys(self.counts, 0)
        self.max_over_budget_s = 0.0
        self._ref_past = []
        if self._loe is not None:
            self._loe.reset()
        self._targets = TargetCache(self.model, self.settings.reblend_tolerance)
        self._trajectory = TrajectoryTargets(self.model) if self.target == "trajectory" else None
        for key in [k for k in self._problems if k not in self._designed]:
            del self._problems[key]
        for key, (hint, last, n) in self._designed.items():
            p = self._problems[key]
            p.gamma_hint, p.last_scaled_gamma, p.n_solves = hint, last, n

    def info(self) -> ControllerInfo:
        return ControllerInfo(solver=self.solver,
                              route=KothareProblem.backend_for(self.solver, self.settings.backend),
                              fallback_solver=self.fallback,
                              fallback_steps=int(self.counts["fallback"]),
                              design_notes=tuple(self.design_notes))

    # -- vertex sets and problems ------------------------------------------------------

    def problem(self, faulty: bool, modes: tuple[int, ...] | None) -> KothareProblem:
        """The (cached) problem of a vertex set; built on first use."""
        key = (bool(faulty), modes)
        if key not in self._problems:
            vs = build_vertex_set(self.model, modes, faulty=faulty, method=self.method,
                                  reduce_delay=self.settings.delay_reduce)
            self._problems[key] = KothareProblem(lmi_structure(self.model, vs))
        return self._problems[key]

    def _active_key(self, ctx: ControlContext) -> tuple[bool, tuple[int, ...] | None]:
        faulty = bool(ctx.fault_detected and self.use_fault_corners)
        modes = None if self.operation == "all-modes" else (ctx.mode,)
        return faulty, modes

    # -- one certified solve -------------------------------------------------------------

    def _attempts(self) -> list[tuple[str, dict, bool, bool]]:
        return solver_attempts(self.solver, self.fallback, self.solver_options)

    def solve_certified(self, prob: KothareProblem, data: LMIData) -> CertifiedSolve:
        """One certified solve with this controller's solvers and settings."""
        return certified_solve(prob, data, self._attempts(), self.settings.certificate_tol,
                               self.settings.time_limit_s,
                               self.settings.accept_certified_inaccurate,
                               self.settings.backend)

    # -- design time -------------------------------------------------------------------

    def design_history(self, struct: LMIStructure) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(history, input bounds, output bounds) of the design solve: at x_hat(0), or at a
        unit state when x_hat(0) is at the target."""
        _, mode, _, x_ss, u_ss = initial_operating_point(self.scenario)
        dev = np.asarray(self.scenario.x0_hat, float) - x_ss
        self._design_at_x0 = bool(np.linalg.norm(dev) >= AT_TARGET_NORM)
        if not self._design_at_x0:
            dev = np.eye(self.model.n)[0]
        hist = np.tile(dev, (self.model.delay.d_max + 1, 1))
        v, w = deviation_bounds(self.model, struct, mode, u_ss, x_ss)
        return hist, v, w

    def _design_solve(self, faulty: bool, modes: tuple[int, ...] | None
                      ) -> tuple[bool, str, float]:
        prob = self.problem(faulty, modes)
        hist, v, w = self.design_history(prob.struct)
        if (v <= 0).any() or (w <= 0).any():
            return False, "the target at t = 0 leaves no room inside the bounds", float("nan")
        data, s = scaled_data(prob.struct, hist, v, w)
        hint = prob.gamma_hint
        res = self.solve_certified(prob, data)
        if not res.accepted and prob.gamma_hint != hint:
            # the cold start scales the cost rows for gamma ~ 1 (no earlier solve to take
            # the scale from); once a solve has found gamma's size, solve again with the
            # rows scaled by it, as every online step is (measured on the Cuzzola
            # spring-mass case: a cold point at gamma 275.39 that the certificate rejects,
            # then 279.65, certified)
            res = self.solve_certified(prob, data)
        out, cert = res.outcome, res.cert
        if res.accepted:
            return True, "certified", cert.gamma_certified * s ** 2  # certified_bound.py
        if cert is not None and not cert.certified:
            return False, f"no certified solution ({cert.reason})", float("nan")
        if self.out_of_time(out):
            return False, self.out_of_time_words(out), float("nan")
        return False, f"{out.solver} returned '{out.status}'", float("nan")

    def out_of_time(self, out: SolveOutcome) -> bool:
        """The solver stopped at the step's time_limit_s (not an infeasible problem)."""
        lim = self.settings.time_limit_s
        return lim is not None and out.status == "user_limit" and out.wall_s >= lim

    def out_of_time_words(self, out: SolveOutcome) -> str:
        """Why a solve ran out of time, in the terms that tell a user what to change."""
        lim = float(self.settings.time_limit_s or math.nan)
        it = max(out.iterations, 0)
        setup = out.setup_s if math.isfinite(out.setup_s) else 0.0
        per = (out.solve_time_s - setup) / it if it else math.nan
        words = (f"{out.solver} ran out of the step's time_limit_s of {lim:g} s after {it} "
                 f"interior-point iteration(s) in {out.wall_s:.3g} s")
        if per > lim:
            return words + (f" ({per:.3g} s per iteration: the solver checks its limit between "
                            "iterations, and one iteration takes longer than the budget, so "
                            "no step can finish in time; raise time_limit_s or make the "
                            "problem smaller)")
        return words

    def _structural_problems(self) -> dict[int, tuple[str, bool]]:
        """Modes with an uncontrollable eigenvalue |lambda| >= 1: (plain words, weighted).

        weighted: the state weight sees the mode (it is observable through Wx^1/2), so the
        cost bound of any min-max over a set containing this mode is infinite.
        """
        found: dict[int, tuple[str, bool]] = {}
        for i, md in enumerate(self.model.modes):
            vs = build_vertex_set(self.model, (i,), faulty=False, method=self.method,
                                  reduce_delay=self.settings.delay_reduce)
            Wh = lmi_state_weight(self.model, vs)
            for j in range(vs.size):
                A = vs.A[j] + (vs.Ad[j] if vs.method == "lk" else 0.0)
                bad = [lam for lam in uncontrollable_modes(A, vs.B[j]) if abs(lam) >= 1 - 1e-9]
                if not bad:
                    continue
                hidden = unobservable_modes(A, Wh)
                weighted = [lam for lam in bad if not any(abs(lam - h) < 1e-6 for h in hidden)]
                lam = (weighted or bad)[0]
                msg = (f"mode {i + 1} ({md.name}) is not stabilizable: eigenvalue "
                       f"{_fmt_eig(lam)} is uncontrollable")
                msg += (" and carries a positive state weight" if weighted else
                        " (it carries no state weight, so the cost can stay finite)")
                found[i] = (msg, bool(weighted))
                break
        return found

    def design_check(self) -> None:
        """Design-time feasibility: stabilizability per mode and one solve at x_hat(0).

        Chooses all-modes or per-mode operation (Algorithm 3.1) and writes plain-words
        design notes; raises DesignError when infeasible and the per-mode remedy is off.
        """
        model = self.model
        n_modes = len(model.modes)
        structural = self._structural_problems()
        weighted = {i: msg for i, (msg, w) in structural.items() if w}
        self.design_notes += [msg for msg, w in structural.values() if not w]
        ok, why, gam = self._design_solve(False, None)
        self._design_out_of_time = why.startswith(f"{self.solver} ran out of")
        self.design_certified, self.design_gamma = ok, gam
        if not ok:
            what = ("both modes" if n_modes == 2 else f"all {n_modes} modes") if n_modes > 1 \
                else "the model"
            parts = list(weighted.values())
            where = "x̂(0)" if self._design_at_x0 else "a unit state (x̂(0) is at the target)"
            parts.append(f"the LMI over {what} is not solved at {where}: {why}"
                         if self._design_out_of_time else
                         f"the LMI over {what} is infeasible at {where}: {why}")
            if not self.settings.per_mode_remedy:
                raise DesignError("; ".join(parts) + "; per_mode_remedy is off, so hftpc "
                                  "cannot be designed for this scenario")
            if n_modes > 1:
                self.operation = "per-mode"
                parts.append("remedy: per-mode solve (Algorithm 3.1): each step solves the "
                             "min-max over the vertices of the active mode only")
                for i in range(n_modes):
                    label = f"mode {i + 1} ({model.modes[i].name})"
                    if i in weighted:
                        self.uncertifiable_modes[i] = weighted[i]
                        parts.append(f"{label} cannot be certified at all: its steps are "
                                     "counted as uncertified and keep the previous certified "
                                     "gain")
                        continue
                    ok_i, why_i, _ = self._design_solve(False, (i,))
                    if not ok_i:
                        parts.append(f"{label} alone is not certified at x̂(0) ({why_i}); it "
                                     "is retried every step")
            else:
                parts.append("steps without a certified solution keep the previous certified "
                             "gain (or apply the saturated steady-state input)")
            self.design_notes.append("; ".join(parts))
        if self.use_fault_corners:
            subsets: list[tuple[int, ...] | None] = (
                [None] if self.operation == "all-modes"
                else [(i,) for i in range(n_modes) if i not in self.uncertifiable_modes])
            for modes in subsets:
                ok_f, why_f, _ = self._design_solve(True, modes)
                if not ok_f:
                    vs = self.problem(True, modes).struct.vset
                    self.design_notes.append(
                        f"the faulty vertex set '{vs.name}' ({vs.size} vertices, with the LOE "
                        f"corners) is not certified at x̂(0) ({why_f}); after a detected "
                        "fault, steps without a certified solution keep the previous "
                        "certified gain")

    # -- per step ----------------------------------------------------------------------

    def _compensation(self, mode: Mode, ctx: ControlContext) -> np.ndarray:
        if not self.settings.compensate:
            return np.zeros(self.model.m)
        fa = np.asarray(ctx.fa_hat, float).reshape(-1)
        if fa.size == 0 or not fa.any():
            return np.zeros(self.model.m)
        return -self._targets.pinv_B(mode) @ (mode.E @ fa)

    def _padded_history(self, ctx: ControlContext) -> np.ndarray:
        """x_hat(k-j), j = 0..d_max, as rows (padded with the oldest known estimate)."""
        d = self.model.delay.d_max
        hist = np.asarray(ctx.x_hist, float).reshape(-1, self.model.n)
        if hist.shape[0] < d + 1:  # pad with the oldest known estimate
            base = hist if hist.size else np.asarray(ctx.x_hat, float)[None]
            hist = np.vstack([base, np.repeat(base[-1:], d + 1 - base.shape[0], axis=0)])
        return hist

    def _deviation_history(self, ctx: ControlContext, x_ss: np.ndarray) -> np.ndarray:
        """Rows x_hat(k-j) - target(k-j), j = 0..d_max: a static target is the same for
        every row; a trajectory's is x_r(0) of step k-j (its past, as it was followed)."""
        d = self.model.delay.d_max
        hist = self._padded_history(ctx)
        if self._trajectory is None:
            return hist[:d + 1] - x_ss
        past = [x_ss] + self._ref_past
        past += [past[-1]] * (d + 1 - len(past))  # before the first step: held at x_r(0)
        self._ref_past = past[:d]
        return hist[:d + 1] - np.array(past[:d + 1])

    @staticmethod
    def _preview(ctx: ControlContext) -> np.ndarray:
        preview = ctx.reference_preview
        if preview is None or len(preview) == 0:
            return np.atleast_2d(np.asarray(ctx.reference, float))
        return np.asarray(preview, float)

    def _apply(self, F: np.ndarray | None, vs: VertexSet, dev_hist: np.ndarray,
               center: np.ndarray) -> np.ndarray:
        u = center if F is None else center + F @ lmi_state(vs, dev_hist)
        b = self.model.bounds
        return np.minimum(np.maximum(u, b.u_min), b.u_max)  # np.clip, without its overhead

    def step(self, ctx: ControlContext) -> ControlResult:
        t_start = time.perf_counter()
        self.counts["steps"] += 1
        faulty, modes = self._active_key(ctx)
        prob = self.problem(faulty, modes)
        vs = prob.struct.vset
        info: dict[str, Any] = {}
        if faulty != self._last_faulty:
            info["event"] = "switched_to_faulty_set" if faulty else "switched_to_healthy_set"
        self._last_faulty = faulty
        mode_i = ctx.mode
        # switched systems: one-hot weights name the mode (what blend_modes would return)
        mode = (self.model.modes[mode_i] if self._one_hot
                else self._targets.mode_for(ctx.mode_weights))
        loe = self._loe
        if loe is not None:
            ev = loe.update(ctx.fa_hat, ctx.u_prev)
            if ev:
                info["event"] = f"{info['event']}; {ev}" if "event" in info else ev
        if loe is not None and loe.active:  # §7c: the fault is in the target, counted once
            x_ss, u_ss = (loe.static(mode, np.asarray(ctx.reference, float))
                          if self._trajectory is None else
                          loe.trajectory0(mode, self._preview(ctx), self._padded_history(ctx)))
            u_comp = np.zeros(self.model.m)
            info["alpha_hat"] = loe.alpha.tolist()
        elif self._trajectory is None:
            x_ss, u_ss = self._targets(mode, np.asarray(ctx.reference, float))
            u_comp = self._compensation(mode, ctx)
        else:  # x_ss, u_ss: the trajectory's x_r(0), u_r(0) from here on
            x_ss, u_ss = self._trajectory(mode, self._preview(ctx))
            u_comp = self._compensation(mode, ctx)
        center = u_ss + u_comp
        info["u_comp"] = u_comp.tolist()
        dev = self._deviation_history(ctx, x_ss)

        def result(u, status, *, certified, gamma=float("nan"), solve_time=float("nan"),
                   iterations=-1, F=None):
            if StepStatus.of(status).failed:
                self.counts["failed"] += 1
            if certified is False:
                self.counts["uncertified"] += 1
            info.setdefault("F", None if F is None else np.asarray(F).ravel().tolist())
            info.setdefault("min_eig_rel", float("nan"))
            info.setdefault("spectral_radius_max", float("nan"))
            info["step_s"] = time.perf_counter() - t_start
            return ControlResult(np.asarray(u, float), status, solve_time, iterations, certified,
                                 gamma, vs.name, info, event=info.get("event"),
                                 error=info.get("error"), gain=F,
                                 solver_status=info.get("solver_status") or None)

        v, w = deviation_bounds(self.model, prob.struct, mode, center, x_ss)
        if (v <= 0).any() or (w <= 0).any():
            return result(self._apply(None, vs, dev, center), "target_infeasible",
                          certified=False)
        data, s = scaled_data(prob.struct, dev, v, w)
        if s < AT_TARGET_NORM:
            return result(self._apply(self._F, vs, dev, center), "at_target",
                          certified=True if self._F is not None else None, F=self._F)
        if self.operation == "per-mode" and mode_i in self.uncertifiable_modes:
            info["reason"] = self.uncertifiable_modes[mode_i]
            status = ("uncertified_kept_previous" if self._F is not None else "failed_no_gain")
            return result(self._apply(self._F, vs, dev, center), status, certified=False,
                          F=self._F)
        fa = np.asarray(ctx.fa_hat, float)
        c = self._certified
        if c is not None and c.holds((faulty, modes), mode, data.x * s,
                                     None if data.G is None else data.G * s, x_ss, u_ss, fa,
                                     v, w):
            self.counts["reused"] += 1
            return result(self._apply(c.F, vs, dev, center), "reused_certified", certified=True,
                          gamma=c.gamma, F=c.F)
        self.counts["solves"] += 1
        res = self.solve_certified(prob, data)
        out, cert = res.outcome, res.cert
        info.update(solver=out.solver, solver_status=out.status, compile_s=out.compile_s,
                    setup_s=out.setup_s, solve_wall_s=out.wall_s, scale=s, attempts=res.tried,
                    certify_s=res.certify_s)
        if out.error:
            info["error"] = out.error
        lim = self.settings.time_limit_s
        if lim is not None and out.wall_s > lim:
            info["over_budget_s"] = out.wall_s - lim
            self.counts["over_budget"] += 1
            self.max_over_budget_s = max(self.max_over_budget_s, out.wall_s - lim)
        if cert is not None:
            info["min_eig_rel"] = cert.min_eig_rel
            info["spectral_radius_max"] = cert.spectral_radius_max
            if out.solution is not None:  # the solver's own variable, beside the certified
                info["gamma_solver"] = out.solution.gamma * s ** 2
            if not cert.certified:
                info["certificate"] = cert.reason
        if res.accepted:
            F = out.solution.F
            self._F = F
            if self._when_needed:
                self._certified = CertifiedGain.of(
                    (faulty, modes), mode, out.solution.Q,
                    out.solution.W if prob.struct.lk else None, s, F,
                    out.solution.gamma * s ** 2, x_ss, u_ss, fa, v, w)
            if res.fell_back:
                self.counts["fallback"] += 1
            status = ("fallback" if res.fell_back else "inaccurate_certified" if res.inaccurate
                      else "optimal")
            return result(self._apply(F, vs, dev, center), status, certified=True,
                          gamma=cert.gamma_certified * s ** 2, solve_time=out.solve_time_s,
                          iterations=out.iterations, F=F)
        if out.solution is not None and cert is not None and cert.q_min_eig > 0:
            info["rejected_F"] = out.solution.F.ravel().tolist()
        if self._F is None:
            status = "failed_no_gain"
        elif cert is not None and not cert.certified:
            status = "uncertified_kept_previous"
        else:
            status = "failed_kept_previous"
        return result(self._apply(self._F, vs, dev, center), status, certified=False,
                      solve_time=out.solve_time_s, iterations=out.iterations, F=self._F)

    def _delay_state(self) -> str:
        vs = next(iter(self._problems.values())).struct.vset if self._problems else \
            build_vertex_set(self.model, None, method=self.method,
                             reduce_delay=self.settings.delay_reduce)
        if vs.method == "none":
            return "x(k) (no delay)"
        if vs.method == "lk":
            return (f"x(k); delays {vs.d_min}..{vs.d_max} through the Lyapunov-Krasovskii "
                    "functional")
        if vs.delay_keep is None:
            return f"full history [x(k); ...; x(k-{vs.d_max})] (nz = {vs.nz})"
        return (f"x(k) and components {list(vs.delay_keep)} of x(k-1)..x(k-{vs.d_max}) (the "
                f"ones Ad reads; nz = {vs.nz})")

    def describe(self) -> dict:
        sets = {p.struct.vset.name: p.struct.vset.size for p in self._problems.values()}
        return {
            "name": self.name,
            "settings": self.settings.model_dump(),
            "sdp_solver": self.solver,
            "fallback_solver": self.fallback,
            "backend": KothareProblem.backend_for(self.solver, self.settings.backend),
            "delay_method": self.method,
            "delay_state": self._delay_state(),
            "fault_corners_used": self.use_fault_corners,
            "operation": self.operation,
            "design_notes": list(self.design_notes),
            "design_gamma": self.design_gamma,
            "design_certified": self.design_certified,
            "uncertifiable_modes": sorted(i + 1 for i in self.uncertifiable_modes),
            "vertex_sets": sets,
            "design_s": self.design_s,
            "counts": dict(self.counts),
            "time_limit_s": self.settings.time_limit_s,
            "max_over_budget_s": self.max_over_budget_s,
            "reblend_tolerance": self._targets.reblend_tolerance,
            "blended_models": self._targets.blends,
            "target": self.target,
            "target_setting": self.settings.target,
            "trajectory_maps_built": 0 if self._trajectory is None else self._trajectory.built,
            "resolve": ("when_needed (reuse the last certified solve while x'Q^-1x <= 1 and "
                        "the problem, target and fault estimate are unchanged)"
                        if self._when_needed else "every_step"),
            "loe_target": None if self._loe is None else self._loe.describe(),
        }


@register("hftpc", settings=HFTPCSettings)
def build(scenario: Scenario) -> HFTPC:
    """Factory for the registry: design-time checks run here (may raise DesignError)."""
    return HFTPC(scenario)



__all__ = ["HFTPC", "build"]
