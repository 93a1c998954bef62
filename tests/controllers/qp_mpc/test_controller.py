"""qp-mpc (controllers/qp_mpc/controller.py): known closed loops, modes, delay, failures."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import qpsolvers

from hftpc_bench.backends.qp_solve import solve_qp
from hftpc_bench.controllers.common import tracking_target
from hftpc_bench.controllers.qp_mpc import controller as Q
from hftpc_bench.controllers.qp_mpc.problem import build_qp
from hftpc_bench.controllers.registry import entry
from hftpc_bench.model.records import Switching
from hftpc_bench.model.systems import blend_modes

from .qp_problems import (
    base_scenario,
    close_inputs,
    context,
    cvxpy_mpc,
    dlqr,
    handmade_cases,
    make_mode,
    make_model,
    run_loop,
    scenario_with,
)


@pytest.mark.slow
def test_unconstrained_mpc_first_input_is_the_dlqr_gain() -> None:
    B = np.array([[0.0, 0.1], [0.1, 0.02]])
    Qw, R = np.diag([1.0, 0.5]), np.diag([0.5, 0.2])
    # unstable plant, DARE terminal: exact for any N; stable plant, no terminal: N long
    # (a long condensed horizon on an unstable plant is ill-conditioned: 1.2**120 ~ 3e9)
    for A, settings in (([[1.2, 0.1], [0.0, 0.95]], {"horizon": 8, "terminal": "dare"}),
                        ([[0.97, 0.1], [0.0, 0.9]], {"horizon": 80, "terminal": "none"})):
        A = np.array(A)
        mode = make_mode(A, B, np.eye(2))
        model = make_model(mode, Qw, R)
        K = dlqr(A, B, Qw, R)
        ctl = Q.QPMPC(scenario_with(model, **settings))
        xs, us, results = run_loop(ctl, model, mode, [1.0, -0.5], 10)
        assert all(r.status == "optimal" for r in results)
        for x, u in zip(xs, us, strict=True):
            assert np.allclose(u, -K @ x, rtol=1e-6, atol=1e-9 * np.abs(K @ xs[0]).max())


def test_saturated_case_keeps_inputs_within_bounds() -> None:
    sc = base_scenario()
    mode = sc.model.modes[0]
    ctl = Q.QPMPC(sc)
    xs, us, results = run_loop(ctl, sc.model, mode, [1.0, 0.0], 80)
    assert all(r.status == "optimal" and not r.failed for r in results)
    assert np.all(np.abs(us) <= 2.0)
    assert np.abs(us).max() >= 2.0 - 1e-9  # the bound was active
    assert abs(xs[-1, 0]) < 1e-3


def test_tracking_a_constant_reference_with_offset_and_known_fault() -> None:
    mode = make_mode([[0.9, 0.1], [0.0, 0.8]], [[0.0], [0.5]], [[1.0, 0.0]], c=[0.01, -0.02])
    model = make_model(mode, np.diag([1.0, 0.1]), 0.1, u_min=[-5.0], u_max=[5.0])
    ctl = Q.QPMPC(scenario_with(model, horizon=15))
    xs, us, _ = run_loop(ctl, model, mode, [0.0, 0.0], 200, preview=np.full((15, 1), 0.7),
                         fa=[0.3], plant_fault=[0.3])
    assert abs(mode.C[0] @ xs[-1] - 0.7) < 1e-6


def test_switched_modes_use_the_active_mode() -> None:
    m1 = make_mode([[1.0, 0.1], [0.0, 0.9]], [[0.0], [0.1]], [[1.0, 0.0]], name="a")
    m2 = make_mode([[0.8, 0.2], [0.0, 1.05]], [[0.05], [0.2]], [[1.0, 0.0]], name="b")
    model = make_model([m1, m2], np.eye(2), 0.1, u_min=[-1.0], u_max=[1.0],
                       switching=Switching(kind="schedule"))
    ctl = Q.QPMPC(scenario_with(model, horizon=10))
    x = np.array([[0.6, -0.3]])
    for w, mode in (([1.0, 0.0], m1), ([0.0, 1.0], m2)):
        res = ctl.step(context(model, x, weights=w))
        qp = build_qp(model, mode, x, np.zeros(1), np.zeros((1, 1)), np.zeros(1),
                        ctl.settings)
        assert res.vertex_set == mode.name
        assert np.allclose(res.u, solve_qp(qp, "daqp").x[:1], rtol=1e-9, atol=1e-12)


@pytest.mark.slow
def test_fuzzy_model_uses_the_blended_model() -> None:
    m1 = make_mode([[1.0, 0.1], [0.0, 0.9]], [[0.0], [0.1]], [[1.0, 0.0]], name="r1")
    m2 = make_mode([[1.0, 0.1], [0.3, 0.7]], [[0.0], [0.15]], [[1.0, 0.0]], name="r2")
    model = make_model([m1, m2], np.eye(2), 0.1, u_min=[-1.0], u_max=[1.0],
                       switching=Switching(kind="fuzzy"))
    ctl = Q.QPMPC(scenario_with(model, horizon=10))
    w = np.array([0.3, 0.7])
    x = np.array([[0.6, -0.3]])
    res = ctl.step(context(model, x, weights=w))
    ref = cvxpy_mpc(model, blend_modes(model.modes, w), x, np.zeros(1), np.zeros((1, 1)),
                    np.zeros(1), ctl.settings)
    assert close_inputs(res.u, ref.U[0], 1.0)
    assert ctl.describe()["blended_steps"] == 1


# ------------------------------------------------------------------ delay


def test_delayed_closed_loop_regulates() -> None:
    case = handmade_cases()[0]
    ctl = Q.QPMPC(scenario_with(case.model, horizon=15))
    xs, us, results = run_loop(ctl, case.model, case.mode, [0.5, 0.2], 150)
    assert all(r.status == "optimal" for r in results)
    x_ss, _ = tracking_target(case.model, case.mode, np.zeros(1), np.zeros(1))
    assert np.allclose(xs[-1], x_ss, atol=1e-6)
    assert ctl.describe()["delay_model"] == {"kind": "augmented (exact)", "d_nom": 2,
                                             "d_max": 2, "state_dim": 6}


# ------------------------------------------------------------------ failures


def test_solver_exception_is_recorded_and_the_shifted_plan_applied(monkeypatch) -> None:
    sc = base_scenario()
    ctl = Q.QPMPC(sc)
    ctl.route = "qpsolvers"  # the failure is injected into qpsolvers (direct: test_qp_direct)
    model = sc.model
    first = ctl.step(context(model, [[1.0, 0.0]]))
    assert first.status == "optimal"
    plan = solve_qp(build_qp(model, model.modes[0], [[1.0, 0.0]], np.zeros(1),
                                 np.zeros((1, 1)), np.zeros(1), sc.settings_of("qp-mpc")), "daqp").x

    def boom(*args, **kwargs):
        raise RuntimeError("boom from the test")

    monkeypatch.setattr(qpsolvers, "solve_problem", boom)
    res = ctl.step(context(model, [[0.9, -0.1]], u_prev=first.u, k=1))
    assert res.failed and res.status == "failed"
    assert "boom from the test" in res.info["error"]
    assert res.info["fallback"] == "shifted_plan"
    assert np.allclose(res.u, plan[1:2], atol=1e-8)

    fresh = Q.QPMPC(sc)
    fresh.route = "qpsolvers"
    res = fresh.step(context(model, [[1.0, 0.0]], u_prev=[5.0]))
    assert res.failed and res.info["fallback"] == "saturated_previous"
    assert np.array_equal(res.u, [2.0])


def test_a_solution_breaking_the_bounds_is_rejected(monkeypatch) -> None:
    sc = base_scenario()
    ctl = Q.QPMPC(sc)
    ctl.route = "qpsolvers"

    def liar(problem, solver, initvals=None, **kwargs):
        sol = qpsolvers.Solution(problem)
        sol.found, sol.x = True, np.full(problem.q.shape, 3.0)  # |u| <= 2 broken
        return sol

    monkeypatch.setattr(qpsolvers, "solve_problem", liar)
    res = ctl.step(context(sc.model, [[1.0, 0.0]], u_prev=[0.5]))
    assert res.failed and res.status == "failed" and "independent check" in res.info["error"]
    assert np.array_equal(res.u, [0.5])


def test_shifted_plan_runs_out_then_previous_input_is_held(monkeypatch) -> None:
    ctl = Q.QPMPC(scenario_with(base_scenario().model, horizon=3))
    ctl.route = "qpsolvers"
    model = ctl.model
    ok = ctl.step(context(model, [[1.0, 0.0]]))
    monkeypatch.setattr(qpsolvers, "solve_problem",
                        lambda *a, **k: (_ for _ in ()).throw(ValueError("nope")))
    hows = [ctl.step(context(model, [[1.0, 0.0]], u_prev=ok.u)).info["fallback"]
            for _ in range(4)]
    assert hows == ["shifted_plan", "shifted_plan", "saturated_previous", "saturated_previous"]


def test_output_bound_no_input_can_meet_is_infeasible_without_a_solve() -> None:
    kot = base_scenario().model
    tight = dataclasses.replace(kot, bounds=dataclasses.replace(
        kot.bounds, y_min=np.array([-0.5, -np.inf]), y_max=np.array([0.5, np.inf])))
    res = Q.QPMPC(scenario_with(tight)).step(context(tight, [[1.0, 0.0]]))
    assert res.failed and res.status == "infeasible" and "whatever the input" in res.info["error"]


def test_dare_failure_falls_back_to_q0_and_is_described() -> None:
    mode = make_mode([[1.2, 0.0], [0.0, 0.5]], [[0.0], [1.0]], np.eye(2), name="stuck")
    model = make_model(mode, np.eye(2), 1.0, u_min=[-1.0], u_max=[1.0])
    ctl = Q.QPMPC(scenario_with(model, horizon=5))
    d = ctl.describe()
    assert d["terminal_per_mode"] == {"stuck": "Q0"} and "stuck" in d["terminal_fallbacks"]
    assert ctl.step(context(model, [[0.1, 0.1]])).status == "optimal"


def test_registered_and_described() -> None:
    sc = base_scenario()
    assert entry("qp-mpc").factory is Q.build
    ctl = Q.build(sc)
    d = ctl.describe()
    st = sc.settings_of("qp-mpc")
    assert d["backend"] == st.qp_solver and d["horizon"] == st.horizon
    assert d["delay_model"] == {"kind": "none"} and d["terminal_per_mode"] == {"angular": "dare"}
    res = ctl.step(context(sc.model, [[1.0, 0.0]]))
    assert res.certified is None and res.info["fallback"] is None
    assert res.solve_time_s > 0 and isinstance(res.iterations, int)
