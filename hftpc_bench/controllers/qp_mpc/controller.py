"""Classical condensed QP-MPC (docs/formulations.md section 7): the comparison controller `qp-mpc`.

The prediction and the weights of the condensed QP are built in condensing.py, one step's
vectors in problem.py, and the QP is solved by backends/qp_solve.py with the backend's
options from its record (backends/qp.py).

For switched (one-hot) modes every matrix is built once per mode at construction; a step
only forms the vectors f and h. For blended T-S models they are rebuilt (block by block, the
DARE included) when a membership has moved by more than `reblend_tolerance` since the last
rebuild, and reused as a whole otherwise (0: rebuilt every step).

While a loss of effectiveness is estimated (`loe_target`, docs/formulations.md §7c) a step
predicts with B (I - diag(alpha_hat)) and f_add, and tracks fault_targets.py's bounded
targets (qp_mpc/loe.py); its matrices are kept per (mode, alpha_hat).
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hftpc_bench.backends.qp import check_qp_solver, qp_backend
from hftpc_bench.backends.qp_direct import DIRECT_BACKENDS, prepared_qp
from hftpc_bench.backends.qp_solve import FEAS_TOL, QPOutcome, solve_qp
from hftpc_bench.controllers.base import ControlContext, ControllerInfo, ControlResult
from hftpc_bench.controllers.common import BlendKeeper
from hftpc_bench.controllers.fault_targets import FaultTargets
from hftpc_bench.controllers.qp_mpc.condensing import Prediction, prediction_matrices
from hftpc_bench.controllers.qp_mpc.loe import LOEPredictions, loe_stage_targets
from hftpc_bench.controllers.qp_mpc.problem import plan_cost, step_vectors, targeted_step_vectors
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.controllers.registry import register
from hftpc_bench.controllers.trajectory import resolve_target, static_target_map
from hftpc_bench.model.records import ControllerModel, Mode, Scenario

__all__ = ["QPMPC", "build"]


@dataclass
class _PlanState:
    U: np.ndarray | None = None  # last plan (fresh or shifted)
    age: int = 0  # shifts since it was fresh


@dataclass(slots=True)
class _Blend:
    """The T-S prediction built for the memberships `weights`, reused while they stay close."""

    mode: Mode  # the kept mode (BlendKeeper): the blended model, or one rule's own
    pred: Prediction
    probed: bool  # the affine probe of the target was tried (at the first reuse)
    blended: bool  # False: one rule's constant prediction (weights at a vertex)


class QPMPC:
    """Condensed QP-MPC with the nominal model of the current mode (docs/formulations.md §7)."""

    name = "qp-mpc"

    def __init__(self, scenario: Scenario, solver_options: Mapping[str, Any] | None = None,
                 settings: QPMPCSettings | None = None) -> None:
        self.scenario = scenario
        self.model: ControllerModel = scenario.model
        settings = settings or scenario.settings_of("qp-mpc")
        # "auto" resolved against the scenario's references (trajectory for smooth ones)
        self.target_setting = settings.target
        self.target = resolve_target(settings.target, scenario.references)
        self.settings: QPMPCSettings = settings.model_copy(update={"target": self.target})
        if int(self.settings.horizon) < 1:
            raise ValueError(f"qp-mpc horizon must be >= 1; found {self.settings.horizon}")
        self.backend = check_qp_solver(self.settings.qp_solver)
        backend = qp_backend(self.backend)
        if backend.prepare is not None:
            backend.prepare()
        self.sparse = backend.sparse
        opts = dict(backend.options)
        if solver_options:
            opts.update(solver_options)
        self.time_limit_option = backend.time_limit_option
        if self.settings.time_limit_s is not None and self.time_limit_option:
            opts[self.time_limit_option] = float(self.settings.time_limit_s)
        self.options = opts
        self.warm_start = bool(self.settings.warm_start) and backend.warm_start
        # the direct DAQP route (backends/qp_direct.py): one prepared QP per prediction
        self.route = ("direct" if self.settings.qp_route == "auto"
                      and self.backend in DIRECT_BACKENDS and not self.sparse else "qpsolvers")
        self._prepared: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
        self._preds = tuple(prediction_matrices(self.model, md, self.settings)
                            for md in self.model.modes)
        self._one_hot = self.model.switching.kind != "fuzzy"
        self._delayed = self.model.delay.d_max > 0
        self._n_modes = len(self.model.modes)
        self._warm = np.empty(self.model.m * int(self.settings.horizon))  # solvers copy it
        self._plan = _PlanState()
        self._cond: dict[str, float] | None = None
        self._blended_dare_failures = 0
        self._blended_steps = 0  # steps on a blended T-S model (rebuilt or reused)
        self._blended_rebuilds = 0  # blended predictions built
        self._keeper = BlendKeeper(self.model, self.settings.reblend_tolerance)
        self._reblend_tol = self._keeper.tolerance
        self._blend: _Blend | None = None  # the prediction of the keeper's mode
        b = self.model.bounds
        self._u_lo, self._u_hi = np.asarray(b.u_min, float), np.asarray(b.u_max, float)
        # §7c: a loss of effectiveness in the prediction and the targets, counted once
        loe = FaultTargets.for_qp(self.model) if self.settings.loe_target else None
        self._loe_described = loe
        # no channel that can lose effectiveness (loe_max = 0 everywhere): alpha_hat stays 0,
        # so the step skips the fit (measured ~19 us of a 0.1 ms step on kothare1996_angular)
        self._loe = loe if loe is not None and loe.loe.channels.size else None
        self._loe_preds = LOEPredictions(self.model, self.settings)

    # -- helpers ------------------------------------------------------------------------

    def _blended_prediction(self, weights: np.ndarray) -> tuple[_Blend, bool]:
        """The T-S prediction for memberships `weights` and whether an earlier one was
        reused: the one of the mode BlendKeeper keeps, as a whole (matrices, offsets,
        target). At its first reuse the target is probed for its affine map, so later
        reuses are one product.
        """
        mode, kept = self._keeper.mode_for(weights)
        b = self._blend
        if kept and b is not None and b.mode is mode:
            if not b.probed:
                b.probed = True
                target = static_target_map(self.model, b.mode)
                if target.affine:
                    b.pred = replace(b.pred, target=target, maps={})
            self._blended_steps += b.blended
            return b, True
        for md, pred in zip(self.model.modes, self._preds, strict=True):
            if mode is md:
                b = _Blend(md, pred, True, False)
                break
        else:
            pred = prediction_matrices(self.model, mode, self.settings, probe_target=False)
            self._blended_steps += 1
            self._blended_rebuilds += 1
            if pred.terminal_note is not None and self.settings.terminal == "dare":
                self._blended_dare_failures += 1
            b = _Blend(mode, pred, False, True)
        self._blend = b
        return b, False

    def _clip(self, u: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(u, self._u_lo), self._u_hi)

    def _fallback(self, ctx: ControlContext, m: int) -> tuple[np.ndarray, str]:
        plan = self._plan
        N = int(self.settings.horizon)
        if plan.U is not None and plan.age < N - 1:
            plan.U = np.concatenate([plan.U[m:], plan.U[-m:]])
            plan.age += 1
            return self._clip(plan.U[:m]), "shifted_plan"
        plan.U = None
        return self._clip(np.asarray(ctx.u_prev, float)), "saturated_previous"

    # -- interface ----------------------------------------------------------------------

    def step(self, ctx: ControlContext) -> ControlResult:
        """Solve this step's QP; on any solver problem apply the documented fallback."""
        model = self.model
        if self._one_hot:  # switched: weights are one-hot, current_mode would pick modes[k]
            idx = int(ctx.mode_weights.argmax()) if self._n_modes > 1 else 0  # = ctx.mode
            mode, pred = model.modes[idx], self._preds[idx]
            reused = False
        else:
            blend, reused = self._blended_prediction(ctx.mode_weights)
            mode, pred = blend.mode, blend.pred
        m = pred.m
        preview = ctx.reference_preview
        if preview is None or len(preview) == 0:
            preview = np.atleast_2d(ctx.reference)
        z = ctx.x_hist.ravel() if self._delayed else ctx.x_hat
        loe, event = self._loe, None
        if loe is not None:
            event = loe.update(ctx.fa_hat, ctx.u_prev)
        if loe is not None and loe.active:  # §7c: B (I - diag(alpha_hat)), f_add, targets
            pred = self._loe_preds.get(mode, loe.alpha)
            Zs, Us, _ = loe_stage_targets(loe, model, mode, np.asarray(preview, float), z,
                                          pred.N, pred.nz, self.target == "trajectory")
            sq = targeted_step_vectors(pred, z, loe.f_add, Zs, Us, ctx.u_prev)
        else:
            sq = step_vectors(pred, model, mode, z, ctx.fa_hat, preview, ctx.u_prev)
        problem = pred.step_problem(sq.f, sq.h, self.sparse)
        check = pred.step_check(sq.h)
        plan = self._plan
        initvals = None
        if self.warm_start and plan.U is not None:  # the shifted previous plan
            initvals = self._warm
            initvals[:-m] = plan.U[m:]
            initvals[-m:] = plan.U[-m:]
        if sq.fixed_violation > FEAS_TOL * sq.scale_rhs:
            out = QPOutcome(None, "infeasible", float("nan"),  # no solver was called
                            error=f"output bound violated whatever the input "
                                  f"(by {sq.fixed_violation:.3g})")
        elif self.route == "direct":
            prep = self._prepared.get(pred)
            if prep is None:
                prep = self._prepared[pred] = prepared_qp(self.backend, problem, self.options)
            out = (prep.solve(problem, initvals, sq.scale_rhs, check) if prep is not None else
                   solve_qp(problem, self.backend, initvals, self.options, sq.scale_rhs, check))
        else:
            out = solve_qp(problem, self.backend, initvals, self.options, sq.scale_rhs, check)
        if out.x is not None:
            U = out.x
            plan.U, plan.age = U, 0
            J = (2.0 * out.obj / pred.scale + sq.const if math.isfinite(out.obj)
                 else plan_cost(pred, sq, U))
            info = {"objective": J, "fallback": None, "warm_started": initvals is not None,
                    "prediction_reused": reused}
            if loe is not None and loe.active:
                info["alpha_hat"] = loe.alpha.tolist()
            return ControlResult(self._clip(U[:m]), "optimal", out.solve_time_s,
                                 out.iterations, None, vertex_set=pred.mode_name,
                                 info=info, event=event)
        u, how = self._fallback(ctx, m)
        info = {"objective": float("nan"), "fallback": how, "error": out.error,
                "backend_status": out.backend_status, "warm_started": initvals is not None,
                "prediction_reused": reused}
        if loe is not None and loe.active:
            info["alpha_hat"] = loe.alpha.tolist()
        return ControlResult(u, out.status, out.solve_time_s, out.iterations, None,
                             vertex_set=pred.mode_name, info=info,
                             error=out.error, solver_status=out.backend_status, event=event)

    def reset(self) -> None:
        """Forget the previous plan, the last blended prediction and the run's counters (a
        new run)."""
        self._plan = _PlanState()
        self._blended_dare_failures = self._blended_steps = self._blended_rebuilds = 0
        self._blend = None
        self._keeper.reset()
        if self._loe is not None:
            self._loe.reset()

    def _model_update_text(self) -> str:
        tol = self._reblend_tol
        if tol == 0:
            return "blended T-S model rebuilt each step (reblend_tolerance 0: exact)"
        return (f"blended T-S model rebuilt when a membership has moved by more than {tol:g} "
                "since the last rebuild, reused as a whole (matrices, offsets, target) "
                "otherwise")

    def _conditions(self) -> dict[str, float]:
        """cond(H) per mode: fixed after construction, computed once (describe is called
        again after the run for the counters)."""
        if self._cond is None:
            self._cond = {pr.mode_name: float(np.linalg.cond(pr.H)) for pr in self._preds}
        return self._cond

    def info(self) -> ControllerInfo:
        return ControllerInfo(solver=self.backend, route=self.route)

    def describe(self) -> dict:
        s = self.settings
        d_max = int(self.model.delay.d_max)
        p0 = self._preds[0]
        return {
            "controller": self.name,
            "formulation": "condensed QP over the nominal model of the current mode "
                           "(docs/formulations.md section 7)",
            "backend": self.backend,
            "qp_route": self.route,
            "backend_matrices": "scipy.sparse.csc_matrix" if self.sparse else "dense ndarray",
            "solver_options": dict(self.options),
            "horizon": int(s.horizon),
            "target": self.target,
            "target_setting": self.target_setting,
            "du_weight": float(s.du_weight),
            "terminal": s.terminal,
            "terminal_per_mode": {pr.mode_name: pr.terminal for pr in self._preds},
            "terminal_fallbacks": {pr.mode_name: pr.terminal_note for pr in self._preds
                                   if pr.terminal_note},
            "blended_dare_failures": self._blended_dare_failures,
            "blended_steps": self._blended_steps,
            "blended_rebuilds": self._blended_rebuilds,
            "reblend_tolerance": self._reblend_tol,
            "warm_start_requested": bool(s.warm_start),
            "warm_start": self.warm_start,
            "warm_start_note": None if self.warm_start or not s.warm_start else
            f"{self.backend} ignores initial guesses through qpsolvers",
            "time_limit_s": s.time_limit_s,
            "time_limit_option": self.time_limit_option if s.time_limit_s is not None else None,
            "time_limit_supported": self.time_limit_option is not None,
            "delay_model": ({"kind": "augmented (exact)", "d_nom": p0.d_nom, "d_max": d_max,
                             "state_dim": p0.nz} if d_max > 0 else {"kind": "none"}),
            "fault_in_prediction": "E fa_hat + c held constant over the horizon; while a loss "
                                   "of effectiveness is estimated, B (I - diag(alpha_hat)) and "
                                   "E f_add + c (docs/formulations.md §7c)",
            "loe_target": None if self._loe_described is None else {
                **self._loe_described.describe(), "loe_predictions_built": self._loe_preds.built,
                "loe_dare_failures": self._loe_preds.dare_failures},
            "model_update": (self._model_update_text() if self.model.switching.kind == "fuzzy"
                             else "matrices built once per mode"),
            "cost_scale_per_mode": {pr.mode_name: pr.scale for pr in self._preds},
            # condensing an unstable model over a long horizon is ill-conditioned
            "hessian_condition_per_mode": self._conditions(),
            "n_variables": p0.m * p0.N,
            "n_inequalities_per_mode": {pr.mode_name: 0 if pr.G is None else pr.G.shape[0]
                                        for pr in self._preds},
            "input_bounds_as": "lb/ub" if p0.lb is not None or p0.ub is not None else
            ("rows of G" if self.model.bounds.has_input_bounds else "none"),
            "failure_fallback": "previous plan shifted by one step, else previous input "
                                "saturated to the bounds",
        }


@register("qp-mpc", settings=QPMPCSettings, aliases=("qp_mpc",))
def build(scenario: Scenario) -> QPMPC:
    """Registry factory."""
    return QPMPC(scenario)
