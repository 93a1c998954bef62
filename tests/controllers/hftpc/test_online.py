"""HFTPC (online LMI min-max MPC): Kothare 1996 numbers, LQR limit, delays, the
uncertified gain, fault-triggered vertex sets and the design-time feasibility check."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import solve_discrete_are

from hftpc_bench.controllers.hftpc.lmi_problem import KothareProblem
from hftpc_bench.controllers.hftpc.lmi_records import SolveOutcome
from hftpc_bench.controllers.hftpc.online import HFTPC, build
from hftpc_bench.errors import DesignError
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.scenario import load_scenario, load_scenario_text

from .lmi_cases import ROOT, SERVO_LIKE, VALIDATION, ctx


def angular(alpha: float) -> tuple[np.ndarray, np.ndarray]:
    return np.array([[1.0, 0.1], [0.0, 1.0 - 0.1 * alpha]]), np.array([[0.0], [0.0787]])


@pytest.mark.slow
def test_kothare_example1_robust_unconstrained_reference_numbers() -> None:
    sc = load_scenario(VALIDATION / "kothare1996_angular.yaml")
    ctrl = build(sc)
    res = ctrl.step(ctx([0.05, 0.0]))
    assert res.status == "optimal" and res.certified is True and not res.failed
    assert res.gamma == pytest.approx(0.006456, rel=1e-3)
    F = np.array(res.info["F"]).reshape(1, 2)
    assert F.ravel() == pytest.approx([-86.34, -14.92], rel=1e-3)
    A9, B = angular(9.0)
    assert np.max(np.abs(np.linalg.eigvals(A9 + B @ F))) == pytest.approx(0.667, abs=1e-3)
    assert res.vertex_set == "healthy"
    assert res.info["min_eig_rel"] >= -1e-6
    assert res.iterations > 0 and res.solve_time_s > 0
    # the problem is parametrised (DPP), built once and reused
    prob = ctrl.problem(False, None)
    assert prob.problem.is_dcp(dpp=True)
    ctrl.step(ctx([0.04, -0.01], 1))
    assert ctrl.problem(False, None) is prob and prob.n_solves >= 2
    d = ctrl.describe()
    assert d["operation"] == "all-modes" and d["design_notes"] == []
    assert d["design_gamma"] == pytest.approx(0.006456, rel=1e-3)


@pytest.mark.slow
def test_kothare_example1_constrained_closed_loop() -> None:
    sc = load_scenario(VALIDATION / "kothare1996_constrained.yaml")
    ctrl = build(sc)
    alphas = np.random.default_rng(0).uniform(0.1, 10.0, size=80)
    x = np.array([1.0, 0.0])
    theta, u_all = [x[0]], []
    for k in range(80):
        res = ctrl.step(ctx(x, k))
        if k == 0:
            assert res.gamma == pytest.approx(33.887, rel=1e-3)
            assert np.linalg.norm(res.info["F"]) == pytest.approx(2.03, abs=5e-3)
        assert res.certified is not False and not res.failed
        u_all.append(res.u[0])
        A, B = angular(alphas[k])
        x = A @ x + B[:, 0] * res.u[0]
        theta.append(x[0])
    u_all, theta = np.array(u_all), np.array(theta)
    assert np.max(np.abs(u_all)) <= 2.0 + 1e-9
    assert np.max(np.abs(u_all)) == pytest.approx(2.0, abs=1e-3)
    outside = np.flatnonzero(np.abs(theta) >= 0.05)
    settle = (outside.max() + 1) * sc.Ts  # |theta| < 0.05 from this time on
    assert abs(settle - 3.8) <= sc.Ts + 1e-9


LQR_CASE = """
name: lqr_limit
Ts: 0.1
steps: 10
model:
  modes:
    - A: [[0.9, 0.2], [-0.1, 0.8]]
      B: [[0.0], [0.5]]
      C: [[1.0, 0.0], [0.0, 1.0]]
  weights: {Q0: [[1.0, 0.0], [0.0, 0.5]], R0: 0.3}
reference: {kind: constant, value: 0.0}
initial: {x0: [1.0, -0.5], x0_hat: [1.0, -0.5]}
observer: {design: measured_state, estimate: none}
controllers: {run: [hftpc], hftpc: {fault_corners: false, compensate: false}}
"""


def test_single_vertex_unconstrained_equals_lqr() -> None:
    """One vertex, no constraints: the LMI gives the infinite-horizon LQR (P = gamma Q^-1)."""
    ctrl = build(load_scenario_text(LQR_CASE))
    x = np.array([1.0, -0.5])
    res = ctrl.step(ctx(x))
    A = np.array([[0.9, 0.2], [-0.1, 0.8]])
    B = np.array([[0.0], [0.5]])
    Wx, R = np.diag([1.0, 0.5]), np.array([[0.3]])
    P = solve_discrete_are(A, B, Wx, R)
    K = -np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)
    # the reported gamma is the certified one (certified_bound.py): never below the optimum
    # x'Px, and above it only by what the solve's margins cost (VERTEX_MARGIN = 3e-6 in Q's
    # scale: measured 5.8e-6 relative here)
    assert res.gamma >= float(x @ P @ x) * (1 - 1e-9)
    assert res.gamma == pytest.approx(float(x @ P @ x), rel=2e-5)
    # gamma is flat in F near the optimum: at the solver's default 1e-8 gap F is ~4e-4 off
    # (it converges to K, 2e-7, at a 1e-12 gap), so F is held to the project's 1e-3
    assert np.array(res.info["F"]) == pytest.approx(K.ravel(), rel=1e-3)


def test_target_deviation_and_at_target() -> None:
    text = LQR_CASE.replace("C: [[1.0, 0.0], [0.0, 1.0]]", "C: [[1.0, 0.0]]")
    text = text.replace("design: measured_state", "design: kalman")
    ctrl = build(load_scenario_text(text))
    at = ctrl.step(ctx([0.0, 0.0], p=1))
    assert at.status == "at_target" and np.allclose(at.u, 0.0)
    # a reference of 0.5 on y = x1: u = u_ss + F (x - x_ss)
    mode = ctrl.model.modes[0]
    res = ctrl.step(ctx([0.5, 0.0], p=1, r=0.5))
    from hftpc_bench.controllers.common import tracking_target
    x_ss, u_ss = tracking_target(ctrl.model, mode, np.array([0.5]), None)
    F = np.array(res.info["F"]).reshape(1, 2)
    assert res.u == pytest.approx(u_ss + F @ (np.array([0.5, 0.0]) - x_ss))


DELAYED = """
name: delayed_small
Ts: 0.1
steps: 40
model:
  modes:
    - A: [[1.0, 0.1], [0.05, 0.95]]
      Ad: [[0.0, 0.0], [0.1, 0.05]]
      B: [[0.0], [0.1]]
      C: [[1.0, 0.0]]
  delay: {min: 1, max: 3}
  weights: {Q0: [[1.0, 0.0], [0.0, 0.1]], R0: 0.1}
  bounds: {u_max: [6.0]}
reference: {kind: constant, value: 0.0}
delay: {kind: random, range: [1, 3]}
initial: {x0: [1.0, 0.0], x0_hat: [1.0, 0.0]}
observer: {design: kalman, estimate: none}
controllers: {run: [hftpc], hftpc: {fault_corners: false, compensate: false, delay_method: METHOD}}
"""


@pytest.mark.slow
@pytest.mark.parametrize("method", ["augmented", "lk"])
def test_delayed_plant_is_stabilized_with_certified_gains(method: str) -> None:
    A = np.array([[1.0, 0.1], [0.05, 0.95]])
    Ad = np.array([[0.0, 0.0], [0.1, 0.05]])
    B = np.array([0.0, 0.1])
    assert np.max(np.abs(np.linalg.eigvals(A + Ad))) > 1.1  # unstable without control
    ctrl = build(load_scenario_text(DELAYED.replace("METHOD", method)))
    assert ctrl.describe()["delay_method"] == method
    rng = np.random.default_rng(1)
    xs = [np.array([1.0, 0.0])] * 4  # oldest first
    for k in range(30):
        hist = np.array(xs[-1:-5:-1])  # x(k), x(k-1), x(k-2), x(k-3)
        res = ctrl.step(ctx(xs[-1], k, hist=hist, p=1))
        assert res.certified is True and res.status == "optimal", (k, res.status, res.info)
        assert abs(res.u[0]) <= 6.0 + 1e-9
        d = int(rng.integers(1, 4))
        xs.append(A @ xs[-1] + Ad @ xs[-1 - d] + B * res.u[0])
    assert np.linalg.norm(xs[-1]) < 0.05


PENDULUM_POLYTOPE = """
name: pendulum_polytope
Ts: 0.03
steps: 10
model:
  time: continuous
  modes:
    - name: ts_pendulum
      # the two T-S rules of docs/scenario-sources.md section 3 as the two vertices (ZOH at 0.03 s)
      A: [[0.0, 1.0, 0.0, 0.0], [18.419277, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0],
          [-2.479518, 0.0, 0.0, 0.0]]
      B: [[0.0], [-1.445783], [0.0], [0.963855]]
      C: [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
      vertices:
        - {}
        - A: [[0.0, 1.0, 0.0, 0.0], [14.720894, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0],
              [-1.401244, 0.0, 0.0, 0.0]]
          B: [[0.0], [-0.907517], [0.0], [0.605011]]
  weights: {Q0: 0.1, R0: 1.0}
  bounds: {u_max: [50.0]}
reference: {kind: constant, value: 0.0}
initial: {x0: [0.73, 0.0, 0.0, 0.0], x0_hat: [0.73, 0.0, 0.0, 0.0]}
observer: {design: kalman, estimate: none}
controllers: {run: [hftpc], hftpc: {compensate: false}}
"""


@pytest.mark.slow
def test_uncertified_scs_gain_is_not_applied() -> None:
    """SCS at loose tolerance says "optimal" on the badly conditioned pendulum polytope; the
    numpy certificate rejects the gain and the previous certified one is kept."""
    ctrl = build(load_scenario_text(PENDULUM_POLYTOPE))
    x0 = np.array([0.73, 0.0, 0.0, 0.0])
    first = ctrl.step(ctx(x0))
    assert first.status == "optimal" and first.certified is True
    F0 = np.array(first.info["F"]).reshape(1, 4)
    ctrl.solver = "scs"
    ctrl.solver_options["scs"] = {"eps_abs": 1e-3, "eps_rel": 1e-3}
    x1 = np.array([0.7, -0.2, 0.01, 0.05])
    res = ctrl.step(ctx(x1, 1))
    assert res.info["solver_status"] == "optimal"  # the solver's word ...
    assert res.info["min_eig_rel"] < -1e-6  # ... is not proof
    assert res.status == "uncertified_kept_previous"
    assert res.certified is False and res.failed is True
    assert res.u == pytest.approx(np.clip(F0 @ x1, -50, 50))
    assert res.info["spectral_radius_max"] > 1.0  # the rejected gain would be unstable
    assert ctrl.counts["uncertified"] == 1 and ctrl.counts["failed"] == 1


@pytest.mark.slow
def test_fallback_solver_rescues_a_rejected_solve() -> None:
    sc = load_scenario_text(PENDULUM_POLYTOPE.replace(
        "hftpc: {compensate: false}", "hftpc: {compensate: false, sdp_solver: scs, "
        "fallback_solver: clarabel}"))
    ctrl = HFTPC(sc, design=False)
    ctrl.solver_options["scs"] = {"eps_abs": 1e-3, "eps_rel": 1e-3}
    res = ctrl.step(ctx([0.73, 0.0, 0.0, 0.0]))
    assert res.status == "fallback" and res.certified is True and not res.failed
    assert res.info["attempts"][0] == "scs:optimal" and res.info["solver"] == "clarabel"
    assert res.u[0] == pytest.approx(25.8, abs=0.5)


@pytest.mark.slow
def test_corrupted_solution_and_solver_exception_are_caught(monkeypatch) -> None:
    sc = load_scenario(VALIDATION / "kothare1996_angular.yaml")
    ctrl = build(sc)
    good = ctrl.step(ctx([0.05, 0.0]))
    F0 = np.array(good.info["F"]).reshape(1, 2)
    real_solve = KothareProblem.solve

    def corrupted(self, *a, **kw):
        out = real_solve(self, *a, **kw)
        out.solution.Y = out.solution.Y * 3.0  # a wrong gain with an "optimal" status
        return out

    monkeypatch.setattr(KothareProblem, "solve", corrupted)
    x = np.array([0.03, -0.02])
    res = ctrl.step(ctx(x, 1))
    assert res.status == "uncertified_kept_previous" and res.certified is False
    assert res.u == pytest.approx(F0 @ x)

    def boom(*a, **kw):
        raise RuntimeError("backend crashed")

    monkeypatch.setattr(KothareProblem, "solve", real_solve)
    prob = ctrl.problem(False, None)
    monkeypatch.setattr(prob.problem, "solve", boom)
    res = ctrl.step(ctx(x, 2))
    assert res.status == "failed_kept_previous" and res.failed
    assert "backend crashed" in res.info["error"]
    assert res.u == pytest.approx(F0 @ x)


FAULTY_ANGULAR = """
name: angular_loe
Ts: 0.1
steps: 20
model:
  modes:
    - name: angular
      A: [[1.0, 0.1], [0.0, 0.9]]
      B: [[0.0], [0.0787]]
      C: [[1.0, 0.0], [0.0, 1.0]]
      vertices:
        - A: [[1.0, 0.1], [0.0, 0.99]]
        - A: [[1.0, 0.1], [0.0, 0.0]]
  faults: {loe_max: [0.5]}
  weights: {Q0: [[1.0, 0.0], [0.0, 0.0]], R0: 2.0e-5}
reference: {kind: constant, value: 0.0}
initial: {x0: [0.05, 0.0], x0_hat: [0.05, 0.0]}
observer: {design: kalman, estimate: actuator}
controllers: {run: [hftpc]}
"""


@pytest.mark.slow
def test_fault_detection_switches_the_vertex_set_and_compensates() -> None:
    ctrl = build(load_scenario_text(FAULTY_ANGULAR))
    x = np.array([0.05, 0.0])
    healthy = ctrl.step(ctx(x, 0))
    assert healthy.vertex_set == "healthy" and "event" not in healthy.info
    faulty = ctrl.step(ctx(x, 1, fault=True))
    assert faulty.vertex_set == "faulty" and faulty.info["event"] == "switched_to_faulty_set"
    assert faulty.certified is True
    assert ctrl.problem(True, None).struct.vset.size == 4
    # the robust bound over the larger set is larger
    assert faulty.gamma > healthy.gamma
    again = ctrl.step(ctx(x, 2, fault=True))
    assert "event" not in again.info
    # compensation u_comp = -B^+ E fa_hat (E = B here: u_comp = -fa_hat); unconstrained, so
    # the gain is unchanged and u moves by exactly u_comp
    comp = ctrl.step(ctx(x, 3, fault=True, fa=[0.2]))
    assert comp.info["u_comp"] == pytest.approx([-0.2])
    assert comp.u - again.u == pytest.approx([-0.2], abs=1e-4)


@pytest.mark.slow
def test_uncontrollable_mode_selects_the_per_mode_remedy() -> None:
    ctrl = build(load_scenario_text(SERVO_LIKE.replace("REMEDY", "true")))
    d = ctrl.describe()
    assert d["operation"] == "per-mode"
    notes = " ".join(d["design_notes"])
    assert "mode 2 (servo2) is not stabilizable" in notes
    assert "eigenvalue 1.0 is uncontrollable" in notes
    assert "both modes is infeasible" in notes and "Algorithm 3.1" in notes
    assert d["uncertifiable_modes"] == [2]
    x = np.array([1.0, -0.5, 0.5])
    r1 = ctrl.step(ctx(x, 0, weights=(1.0, 0.0), p=1))
    assert r1.status == "optimal" and r1.certified and r1.vertex_set == "healthy:servo1"
    F1 = np.array(r1.info["F"]).reshape(1, 3)
    x2 = np.array([-0.3, 0.2, 0.5])
    r2 = ctrl.step(ctx(x2, 1, weights=(0.0, 1.0), p=1))
    assert r2.status == "uncertified_kept_previous" and r2.certified is False and r2.failed
    assert r2.u == pytest.approx(np.clip(F1 @ x2, -5, 5))
    assert ctrl.counts["uncertified"] == 1


@pytest.mark.slow
def test_uncontrollable_mode_without_remedy_is_a_design_error() -> None:
    with pytest.raises(DesignError, match="mode 2 \\(servo2\\) is not stabilizable"):
        build(load_scenario_text(SERVO_LIKE.replace("REMEDY", "false")))


@pytest.mark.slow
def test_inaccurate_status_is_failed_unless_certified_inaccurate_is_accepted(monkeypatch) -> None:
    real_solve = KothareProblem.solve

    def inaccurate(self, *a, **kw):
        out = real_solve(self, *a, **kw)
        out.status = "optimal_inaccurate"  # values still satisfy every block
        return out

    for accept, expected in ((False, "failed_kept_previous"), (True, "inaccurate_certified")):
        sc = load_scenario(VALIDATION / "kothare1996_angular.yaml")
        sc = with_settings(sc, "hftpc", accept_certified_inaccurate=accept)
        ctrl = build(sc)
        ctrl.step(ctx([0.05, 0.0]))
        monkeypatch.setattr(KothareProblem, "solve", inaccurate)
        res = ctrl.step(ctx([0.04, 0.0], 1))
        monkeypatch.setattr(KothareProblem, "solve", real_solve)
        assert res.status == expected and res.info["solver_status"] == "optimal_inaccurate"
        assert res.certified is accept and res.failed is (not accept)


@pytest.mark.slow
def test_a_solve_past_the_budget_is_recorded_as_an_overrun(monkeypatch) -> None:
    """A solver call cannot be interrupted: its overrun of time_limit_s is data."""
    real_solve = KothareProblem.solve

    def slow(self, *a, **kw):
        out = real_solve(self, *a, **kw)
        out.wall_s += 40.0  # as if the call had returned 40 s late
        return out

    sc = load_scenario(VALIDATION / "kothare1996_angular.yaml")
    sc = with_settings(sc, "hftpc", time_limit_s=30.0)
    ctrl = build(sc)
    assert ctrl.step(ctx([0.05, 0.0])).info.get("over_budget_s") is None
    monkeypatch.setattr(KothareProblem, "solve", slow)
    res = ctrl.step(ctx([0.04, 0.0], 1))
    assert res.info["over_budget_s"] > 10.0
    d = ctrl.describe()
    assert d["counts"]["over_budget"] == 1 and d["max_over_budget_s"] == res.info["over_budget_s"]
    assert d["time_limit_s"] == 30.0


def test_a_design_solve_out_of_time_is_not_called_infeasible() -> None:
    sc = load_scenario(VALIDATION / "kothare1996_angular.yaml")
    sc = with_settings(sc, "hftpc", time_limit_s=30.0)
    ctrl = HFTPC(sc, design=False)
    out = SolveOutcome("clarabel", "user_limit", None, 34.0, 1, float("nan"), 2.0, 34.5)
    words = ctrl.out_of_time_words(out)
    assert ctrl.out_of_time(out) and "32 s per iteration" in words and "no step can" in words
    fast = SolveOutcome("clarabel", "user_limit", None, 30.2, 40, float("nan"), 0.0, 30.2)
    assert ctrl.out_of_time(fast) and "no step can" not in ctrl.out_of_time_words(fast)
    limit = SolveOutcome("clarabel", "user_limit", None, 1.0, 200, float("nan"), 0.0, 1.0)
    assert not ctrl.out_of_time(limit)  # stopped at its iteration limit, with time left


@pytest.mark.slow
def test_solver_time_is_this_solves_own_and_within_the_step() -> None:
    """solve_time is the work done in this call: never above the call's wall time (cvxpy's
    warm-started Clarabel reported the first setup again in every solve_time) and never
    above the controller step that contains it."""
    sc = load_scenario(VALIDATION / "kothare1996_constrained.yaml")
    for backend in ("direct", "cvxpy"):
        sc2 = with_settings(sc, "hftpc", backend=backend)
        ctrl = build(sc2)
        x = np.array([1.0, 0.0])
        for k in range(4):
            res = ctrl.step(ctx(x, k))
            assert res.certified and res.solve_time_s > 0
            assert res.solve_time_s <= res.info["solve_wall_s"] <= res.info["step_s"]
            x = 0.8 * x


@pytest.mark.slow
def test_shipped_pendulum_and_arm_use_lyapunov_krasovskii() -> None:
    for name in ("fuzzy_pendulum", "hybrid_arm", "hybrid_arm_1hz", "hybrid_arm_case_b"):
        sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
        st = sc.settings_of("hftpc")
        assert st.delay_method == "lk" and st.accept_certified_inaccurate
