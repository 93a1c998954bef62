"""The direct Clarabel route: its data equal cvxpy's, one solver object kept per option
set over the steps (the time limit is not part of its key), and a bounded number."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
import scipy.sparse as spa

from hftpc_bench.backends.sdp import CLARABEL_FIRST
from hftpc_bench.controllers.hftpc.lmi_problem import KothareProblem
from hftpc_bench.controllers.hftpc.lmi_records import LMIData
from hftpc_bench.controllers.hftpc.online import HFTPC, build
from hftpc_bench.controllers.hftpc.route_direct import MAX_SOLVER_OBJECTS
from hftpc_bench.controllers.hftpc.step_data import scaled_data
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.scenario import load_scenario

from .lmi_cases import VALIDATION, ctx, pendulum_step_data


def _clarabel_objects(ctrl: HFTPC) -> list:
    direct = ctrl.problem(False, None).direct_built  # the only vertex set of these tests
    return [] if direct is None else [obj for obj, _, _ in direct.kept_solvers]


@pytest.mark.slow
def test_time_limit_keeps_one_solver_object_over_the_steps() -> None:
    """The step's budget (a new float every step) is not part of the solver object's key.

    It was: every step then built and kept a new Clarabel object (its KKT system; ~0.4 GB
    per step on an n = 8, L = 8 state-delay problem of the random set) and paid its setup.
    """
    sc = load_scenario(VALIDATION / "kothare1996_angular.yaml")
    sc = with_settings(sc, "hftpc", time_limit_s=30.0)
    ctrl = build(sc)
    x = np.array([0.05, 0.0])
    res = ctrl.step(ctx(x))
    assert res.status == "optimal"
    first = _clarabel_objects(ctrl)
    assert len(first) == 1
    for k in range(1, 12):
        x = 0.9 * x + np.array([0.0, 0.002 * k])
        res = ctrl.step(ctx(x, k))
        assert res.status == "optimal"
    kept = _clarabel_objects(ctrl)
    assert len(kept) == 1 and kept[0] is first[0]  # updated in place, never rebuilt
    # the kept object runs with this step's budget (what is left of 30 s), plus the time
    # that built it (Clarabel counts that against every solve's limit), not the first one's
    _, in_effect, build_s = ctrl.problem(False, None).direct_built.kept_solvers[0]
    assert kept[0].get_settings().time_limit == in_effect
    assert 29.0 < in_effect - build_s <= 30.0
    ctrl.settings = ctrl.settings.model_copy(update={"time_limit_s": None})
    assert ctrl.step(ctx(0.5 * x, 12)).status == "optimal"
    assert _clarabel_objects(ctrl)[0].get_settings().time_limit == float("inf")


def test_solver_objects_per_problem_are_bounded() -> None:
    sc = load_scenario(VALIDATION / "kothare1996_angular.yaml")
    ctrl = build(sc)
    prob = ctrl.problem(False, None)
    data = ctrl.design_history(prob.struct)
    direct = prob.direct()
    lmi, _ = scaled_data(prob.struct, data[0], data[1], data[2])
    for i in range(MAX_SOLVER_OBJECTS + 3):  # distinct option sets: one object each
        # (options that allow data updates: only those objects are kept)
        direct.solve(lmi, {**CLARABEL_FIRST, "max_iter": 50 + i, "time_limit": 10.0 + i})
        assert len(direct.kept_solvers) <= MAX_SOLVER_OBJECTS
    assert len(direct.kept_solvers) == MAX_SOLVER_OBJECTS


@pytest.mark.slow
def test_direct_data_equal_cvxpy_problem_data_at_any_parameters() -> None:
    struct, data, _ = pendulum_step_data("lk")
    prob = KothareProblem(struct)
    direct = prob.direct()
    rng = np.random.default_rng(0)
    for _ in range(3):
        d = LMIData(rng.normal(size=4), rng.uniform(0.01, 1, 1), rng.uniform(0.01, 1, 1),
                    rng.normal(size=(4, 3)))
        prob.gamma_hint = float(rng.uniform(0.1, 100))
        A, b = direct.apply(d)
        prob.set_data(d)
        ref = prob.problem.get_problem_data(cp.CLARABEL)[0]
        assert abs(A - spa.csc_matrix(ref["A"])).max() <= 1e-12 * abs(ref["A"]).max()
        assert np.abs(b - ref["b"]).max() <= 1e-12 * max(1.0, np.abs(ref["b"]).max())
