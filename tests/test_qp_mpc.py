"""QP-MPC (`qp-mpc`): backends against each other and cvxpy, known closed loops, failures."""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import warnings

import numpy as np
import pytest
import qpsolvers

from hftpc_bench.backends.solvers import QP_WARM_START, installed_qp_solvers
from hftpc_bench.controllers.common import tracking_target
from hftpc_bench.controllers.qp_mpc import controller as Q
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.controllers.registry import entry
from hftpc_bench.errors import InputError, UnknownNameError
from hftpc_bench.model.records import Switching
from hftpc_bench.model.systems import blend_modes
from hftpc_bench.spec.scenario import load_scenario

from .qp_problems import (
    ROOT,
    base_scenario,
    context,
    cvxpy_mpc,
    dlqr,
    make_mode,
    make_model,
    scenario_with,
)

BACKENDS = installed_qp_solvers()
RTOL = 1e-5


def close_inputs(u, u_ref, scale: float) -> bool:
    """Relative agreement with an absolute floor of 1e-3 of the input scale."""
    return bool(np.all(np.abs(u - u_ref) <= RTOL * np.maximum(np.abs(u_ref), 1e-3 * scale)))


def feasibility(problem: qpsolvers.Problem, x: np.ndarray) -> float:
    """Max violation of lb <= x <= ub and G x <= h, by numpy only (not the module's helper)."""
    v = [0.0]
    if problem.lb is not None:
        v.append(np.max(problem.lb - x))
    if problem.ub is not None:
        v.append(np.max(x - problem.ub))
    if problem.G is not None:
        v.append(np.max(np.asarray(problem.G @ x) - problem.h))
    return float(max(v))


# ------------------------------------------------------------------ the QP cases


@dataclasses.dataclass
class Case:
    name: str
    model: object
    mode: object
    x_hist: np.ndarray
    fa_hat: np.ndarray
    preview: np.ndarray
    u_prev: np.ndarray
    settings: QPMPCSettings
    saturate: bool = False  # scale the state until an input bound is active


def _model_key(sc) -> str:
    md = sc.model
    parts = [np.asarray(v).tobytes() for mode in md.modes
             for v in (mode.A, mode.B, mode.C, mode.Ad, mode.E, mode.c)]
    parts += [np.asarray(v).tobytes() for v in (md.Q0, md.R0, md.bounds.u_max, md.bounds.y_max)]
    parts.append(repr((md.delay, sc.settings_of("qp-mpc"))).encode())
    return hashlib.sha256(b"".join(parts)).hexdigest()


def _reference_scale(sc) -> float:
    r = sc.references[0]
    vals = [r.value, r.final, 2 * r.amplitude, r.offset, *r.phase_values]
    return max([abs(v) for v in vals] + [0.1])


def _saturating(case: Case) -> Case:
    """Scale the state up until an input bound is active at the optimum (if feasible)."""
    b = case.model.bounds
    for alpha in (1.2, 1.4, 2.0, 3.0, 5.0, 10.0, 20.0, 50.0):
        trial = dataclasses.replace(case, x_hist=alpha * case.x_hist)
        out = Q.solve_qp(Q.build_qp(trial.model, trial.mode, trial.x_hist, trial.fa_hat,
                                    trial.preview, trial.u_prev, trial.settings), "daqp")
        if out.x is None:  # e.g. an output bound that this state already breaks
            continue
        U = out.x.reshape(-1, case.mode.m)
        if np.any(np.isclose(U, b.u_max, atol=1e-9) | np.isclose(U, b.u_min, atol=1e-9)):
            return trial
    return case


def scenario_cases() -> list[Case]:
    """A few steps' QPs of every shipped scenario (one per distinct model and mode)."""
    files = [str(ROOT / "scenarios" / "validation" / "kothare1996_constrained.yaml")]
    files += sorted(glob.glob(str(ROOT / "scenarios" / "*.yaml")))
    cases, seen = [], set()
    rng = np.random.default_rng(7)
    for f in files:
        try:
            sc = load_scenario(f)
        except InputError:  # a scenario being edited elsewhere; its own tests say why
            continue
        key = _model_key(sc)
        if key in seen:
            continue
        seen.add(key)
        md, st = sc.model, sc.settings_of("qp-mpc")
        name = f.rsplit("/", 1)[-1].removesuffix(".yaml")
        modes = list(md.modes)
        if md.switching.kind == "fuzzy":
            modes = [blend_modes(md.modes, np.array([0.4, 0.6])), md.modes[0]]
        x0 = np.asarray(sc.x0, float)
        if not np.any(x0):
            x0 = rng.standard_normal(md.n)
        scale = max(1.0, float(np.abs(x0).max()))
        ub = np.where(np.isfinite(md.bounds.u_max), md.bounds.u_max, 1.0)
        q, d1, N = len(md.tracked), md.delay.d_max + 1, st.horizon
        r = _reference_scale(sc)
        previews = (np.full((N, q), r), r * np.outer(np.linspace(0, 1, N // 2), np.ones(q)),
                    np.zeros((N, q)))
        for i, mode in enumerate(modes):
            for j, preview in enumerate(previews):
                x = x0 if j != 1 else 0.5 * x0 + 0.05 * scale * rng.standard_normal(md.n)
                x_hist = np.vstack([x] + [x + 0.01 * scale * rng.standard_normal(md.n)
                                          for _ in range(d1 - 1)])
                fa = np.zeros(md.m) if j == 0 else 0.05 * ub * rng.standard_normal(md.m)
                case = Case(f"{name}:{mode.name}:{j}", md, mode, x_hist, fa, preview,
                            0.3 * ub * rng.uniform(-1, 1, md.m), st)
                cases.append(dataclasses.replace(case, saturate=j == 2))
                if i > 0 and j == 1:  # later modes: two QPs each
                    break
    return cases


def handmade_cases() -> list[Case]:
    """Delay, offsets and fault, du weight, output bounds, mixed input bounds."""
    A = [[1.0, 0.1], [0.0, 0.95]]
    Ad = [[0.0, 0.0], [0.05, -0.02]]
    B = [[0.0], [0.1]]
    m1 = make_mode(A, B, [[1.0, 0.0], [0.0, 1.0]], Ad=Ad, c=[0.002, -0.01], name="delayed")
    delayed = make_model(m1, np.diag([1.0, 0.1]), 0.05, u_min=[-1.0], u_max=[1.0],
                         y_min=[-np.inf, -0.4], y_max=[np.inf, 0.4], delay=(2, 2))
    m2 = make_mode([[1.1, 0.2], [0.0, 0.9]], [[0.1, 0.0], [0.05, 0.1]], [[1.0, 0.0]], name="mimo")
    mixed = make_model(m2, np.eye(2), np.diag([0.1, 0.2]), u_min=[-np.inf, -np.inf],
                       u_max=[0.5, np.inf], y_min=[-0.8], y_max=[0.8])
    kot = base_scenario().model
    kot_y = dataclasses.replace(kot, bounds=dataclasses.replace(
        kot.bounds, y_min=np.array([-np.inf, -0.3]), y_max=np.array([np.inf, 0.3])))
    ramp = np.linspace(0.0, 0.5, 12)[:, None]
    return [
        Case("delayed", delayed, m1, np.array([[1.5, 0.3], [1.45, 0.2], [1.4, 0.1]]),
             np.array([0.1]), ramp, np.array([0.2]), QPMPCSettings(horizon=15, du_weight=0.2)),
        Case("mixed-bounds", mixed, m2, np.array([[-0.7, 0.4]]), np.array([0.05, -0.02]),
             np.array([[0.3]]), np.zeros(2), QPMPCSettings(horizon=10)),
        Case("kothare-velocity", kot_y, kot.modes[0], np.array([[1.0, 0.0]]), np.zeros(1),
             np.zeros((20, 1)), np.zeros(1), QPMPCSettings(horizon=20)),
        Case("kothare-no-terminal", kot, kot.modes[0], np.array([[0.3, -0.2]]), np.zeros(1),
             np.full((20, 1), 0.1), np.zeros(1), QPMPCSettings(horizon=12, terminal="none")),
    ]


CASES = scenario_cases() + handmade_cases()


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_every_backend_and_cvxpy_agree_on_the_first_input(case: Case) -> None:
    if case.saturate:
        case = _saturating(case)
    problem = Q.build_qp(case.model, case.mode, case.x_hist, case.fa_hat, case.preview,
                         case.u_prev, case.settings)
    ref = cvxpy_mpc(case.model, case.mode, case.x_hist, case.fa_hat, case.preview,
                    case.u_prev, case.settings)
    assert ref.status == "optimal", ref.status
    m = case.mode.m
    b = case.model.bounds
    finite = np.concatenate([b.u_min[np.isfinite(b.u_min)], b.u_max[np.isfinite(b.u_max)]])
    scale = max(1.0, float(np.abs(finite).max()) if finite.size else 1.0,
                float(np.abs(ref.U).max()))
    disagree = {}
    for backend in BACKENDS:
        out = Q.solve_qp(problem, backend)
        assert out.status == "optimal", (backend, out.status, out.error)
        viol = feasibility(problem, out.x)
        assert viol <= 1e-6 * max(1.0, float(np.abs(problem.h).max()) if problem.h is not None
                                  else 1.0, scale), (backend, viol)
        if not close_inputs(out.x[:m], ref.U[0], scale):
            disagree[backend] = (out.x[:m], ref.U[0])
    assert not disagree, disagree


@pytest.mark.slow
def test_objective_reported_is_the_mpc_cost() -> None:
    case = handmade_cases()[0]
    ref = cvxpy_mpc(case.model, case.mode, case.x_hist, case.fa_hat, case.preview,
                    case.u_prev, case.settings)
    for backend in ("daqp", "piqp"):  # solver's own objective / recomputed
        if backend not in BACKENDS:
            continue
        sc = scenario_with(case.model, **dict(case.settings.model_dump(),
                                              qp_solver=backend))
        ctl = Q.QPMPC(sc)
        ctx = dataclasses.replace(context(case.model, case.x_hist, case.u_prev, case.preview,
                                          case.fa_hat))
        res = ctl.step(ctx)
        assert res.status == "optimal"
        assert res.info["objective"] == pytest.approx(ref.cost, rel=1e-6, abs=1e-9)


# ------------------------------------------------------------------ closed loops


def run_loop(ctl: Q.QPMPC, model, mode, x0, steps: int, preview=None, fa=None,
             plant_fault=None):
    """Plant x+ = A x + Ad x(k-d) + B u + E f + c with the controller's own model."""
    m = mode.m
    d_max = model.delay.d_max
    d = model.delay.nominal if d_max else 0
    hist = [np.asarray(x0, float)] * (d_max + 1)
    u = np.zeros(m)
    xs, us, results = [], [], []
    f_true = np.zeros(m) if plant_fault is None else np.asarray(plant_fault, float)
    for k in range(steps):
        ctx = context(model, np.array(hist[:d_max + 1]), u, preview, fa, k=k)
        res = ctl.step(ctx)
        u = res.u
        x = hist[0]
        x_next = mode.A @ x + mode.Ad @ hist[d] + mode.B @ u + mode.E @ f_true + mode.c
        hist = [x_next] + hist[:d_max]
        xs.append(x)
        us.append(u)
        results.append(res)
    return np.array(xs), np.array(us), results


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
        qp = Q.build_qp(model, mode, x, np.zeros(1), np.zeros((1, 1)), np.zeros(1),
                        ctl.settings)
        assert res.vertex_set == mode.name
        assert np.allclose(res.u, Q.solve_qp(qp, "daqp").x[:1], rtol=1e-9, atol=1e-12)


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


def test_augmented_prediction_matches_direct_delayed_simulation() -> None:
    rng = np.random.default_rng(3)
    n, m, N, d = 3, 2, 9, 2
    A = 0.5 * rng.standard_normal((n, n))
    Ad = 0.3 * rng.standard_normal((n, n))
    B = rng.standard_normal((n, m))
    E = rng.standard_normal((n, m))
    c = rng.standard_normal(n)
    mode = make_mode(A, B, np.eye(n), Ad=Ad, E=E, c=c)
    model = make_model(mode, np.eye(n), np.eye(m), delay=(d, d))
    assert model.delay.nominal == d
    pred = Q.prediction_matrices(model, mode, QPMPCSettings(horizon=N))
    x_hist = rng.standard_normal((d + 1, n))  # x(k), x(k-1), x(k-2)
    U = rng.standard_normal(N * m)
    fa = rng.standard_normal(m)
    Z = pred.predict(x_hist.ravel(), U, E @ fa + c)
    traj = list(x_hist[::-1])  # oldest first: x(k-2), x(k-1), x(k)
    for i in range(N):
        x, x_del = traj[-1], traj[-1 - d]
        traj.append(A @ x + Ad @ x_del + B @ U[i * m:(i + 1) * m] + E @ fa + c)
    direct = np.array(traj[d + 1:])  # x(k+1) .. x(k+N)
    assert np.allclose(Z[:, :n], direct, rtol=1e-10, atol=1e-10)
    for j in range(1, d + 1):  # the delayed copies are the shifted states
        assert np.allclose(Z[:, j * n:(j + 1) * n], np.array(traj[d + 1 - j:d + 1 - j + N]))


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
    model = sc.model
    first = ctl.step(context(model, [[1.0, 0.0]]))
    assert first.status == "optimal"
    plan = Q.solve_qp(Q.build_qp(model, model.modes[0], [[1.0, 0.0]], np.zeros(1),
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
    res = fresh.step(context(model, [[1.0, 0.0]], u_prev=[5.0]))
    assert res.failed and res.info["fallback"] == "saturated_previous"
    assert np.array_equal(res.u, [2.0])


def test_a_solution_breaking_the_bounds_is_rejected(monkeypatch) -> None:
    sc = base_scenario()
    ctl = Q.QPMPC(sc)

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
    model = ctl.model
    ok = ctl.step(context(model, [[1.0, 0.0]]))
    monkeypatch.setattr(qpsolvers, "solve_problem",
                        lambda *a, **k: (_ for _ in ()).throw(ValueError("nope")))
    hows = [ctl.step(context(model, [[1.0, 0.0]], u_prev=ok.u)).info["fallback"]
            for _ in range(4)]
    assert hows == ["shifted_plan", "shifted_plan", "saturated_previous", "saturated_previous"]


@pytest.mark.parametrize("backend", BACKENDS)
def test_infeasible_output_bounds_fail_cleanly(backend: str) -> None:
    kot = base_scenario().model
    tight = dataclasses.replace(kot, bounds=dataclasses.replace(
        kot.bounds, y_min=np.array([-np.inf, -0.01]), y_max=np.array([np.inf, 0.01])))
    ctl = Q.QPMPC(scenario_with(tight, qp_solver=backend, horizon=10))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # backends warn about infeasibility in their own words
        res = ctl.step(context(tight, [[1.0, 2.0]], u_prev=[3.0]))  # x2+ >= 1.79
    assert res.failed and res.status in ("infeasible", "failed")
    assert res.info["fallback"] == "saturated_previous" and np.array_equal(res.u, [2.0])


def test_output_bound_no_input_can_meet_is_infeasible_without_a_solve() -> None:
    kot = base_scenario().model
    tight = dataclasses.replace(kot, bounds=dataclasses.replace(
        kot.bounds, y_min=np.array([-0.5, -np.inf]), y_max=np.array([0.5, np.inf])))
    res = Q.QPMPC(scenario_with(tight)).step(context(tight, [[1.0, 0.0]]))
    assert res.failed and res.status == "infeasible" and "whatever the input" in res.info["error"]


def test_unknown_solver_lists_the_installed_ones() -> None:
    with pytest.raises(UnknownNameError) as err:
        Q.QPMPC(scenario_with(base_scenario().model, qp_solver="no-such-qp"))
    for name in BACKENDS:
        assert name in str(err.value)
    with pytest.raises(UnknownNameError, match="not installed"):
        Q.QPMPC(scenario_with(base_scenario().model, qp_solver="gurobi"))


def test_dare_failure_falls_back_to_q0_and_is_described() -> None:
    mode = make_mode([[1.2, 0.0], [0.0, 0.5]], [[0.0], [1.0]], np.eye(2), name="stuck")
    model = make_model(mode, np.eye(2), 1.0, u_min=[-1.0], u_max=[1.0])
    ctl = Q.QPMPC(scenario_with(model, horizon=5))
    d = ctl.describe()
    assert d["terminal_per_mode"] == {"stuck": "Q0"} and "stuck" in d["terminal_fallbacks"]
    assert ctl.step(context(model, [[0.1, 0.1]])).status == "optimal"


# ------------------------------------------------------------------ warm start, options


@pytest.mark.parametrize("backend", BACKENDS)
def test_warm_start_only_where_used_and_no_warnings(backend: str) -> None:
    sc = scenario_with(base_scenario().model, qp_solver=backend, horizon=10)
    ctl = Q.QPMPC(sc)
    mode = sc.model.modes[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, _, results = run_loop(ctl, sc.model, mode, [1.0, 0.0], 3)
    assert all(r.status == "optimal" for r in results)
    assert [r.info["warm_started"] for r in results] == [False] + [backend in QP_WARM_START] * 2
    assert ctl.describe()["warm_start"] == (backend in QP_WARM_START)


def test_time_limit_is_passed_where_the_backend_has_one() -> None:
    ctl = Q.QPMPC(scenario_with(base_scenario().model, time_limit_s=0.5))
    assert ctl.options["time_limit"] == 0.5
    assert ctl.describe()["time_limit_option"] == "time_limit"
    assert ctl.step(context(ctl.model, [[1.0, 0.0]])).status == "optimal"
    if "proxqp" in BACKENDS:
        prox = Q.QPMPC(scenario_with(base_scenario().model, qp_solver="proxqp",
                                     time_limit_s=0.5))
        assert not prox.describe()["time_limit_supported"]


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
