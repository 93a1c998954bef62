"""The min-gamma LMI problem: both solve routes agree, the split form and the scaling are
exact, the time limit reaches the solver, the scaling's fallback."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from hftpc_bench.backends.sdp import CLARABEL_FIRST
from hftpc_bench.controllers.hftpc.certificate import certify
from hftpc_bench.controllers.hftpc.lmi_problem import KothareProblem, state_scaling
from hftpc_bench.controllers.hftpc.online import HFTPC, build
from hftpc_bench.controllers.hftpc.polytope import build_vertex_set
from hftpc_bench.controllers.hftpc.step_data import lmi_structure
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.scenario import load_scenario, load_scenario_text

from .lmi_cases import SERVO_LIKE, VALIDATION, ctx, pendulum_step_data


@pytest.mark.slow
def test_time_limit_is_passed_as_the_solvers_own_option(monkeypatch) -> None:
    seen: list[dict] = []
    real = cp.Problem.solve

    def spy(self, *a, **kw):
        seen.append(kw)
        return real(self, *a, **kw)

    monkeypatch.setattr(cp.Problem, "solve", spy)
    sc = load_scenario(VALIDATION / "kothare1996_angular.yaml")
    for solver, key in (("clarabel", "time_limit"), ("scs", "time_limit_secs")):
        sc2 = with_settings(sc, "hftpc", sdp_solver=solver, time_limit_s=0.5)
        seen.clear()
        HFTPC(sc2, design=False).step(ctx([0.05, 0.0]))
        assert seen and 0.45 < seen[0][key] <= 0.5 and seen[0]["solver"] == solver.upper()


@pytest.mark.slow
def test_direct_and_cvxpy_backends_agree() -> None:
    """The direct Clarabel path solves the very cone program cvxpy builds: same gamma and F."""
    sc = load_scenario(VALIDATION / "kothare1996_angular.yaml")
    x = [0.05, 0.0]
    res = {}
    for backend in ("direct", "cvxpy"):
        sc2 = with_settings(sc, "hftpc", backend=backend)
        ctrl = build(sc2)
        assert ctrl.describe()["backend"] == backend
        r = ctrl.step(ctx(x))
        assert r.status == "optimal" and r.certified
        res[backend] = r
    assert res["direct"].gamma == pytest.approx(res["cvxpy"].gamma, rel=1e-5)
    assert np.array(res["direct"].info["F"]) == pytest.approx(res["cvxpy"].info["F"], rel=1e-5)
    # one pendulum step (faulty L-K set at x(0)), the same problem object through both paths
    struct, data, _ = pendulum_step_data("lk")
    prob = KothareProblem(struct)
    outs = {}
    for b in ("direct", "cvxpy"):
        prob.gamma_hint = 170.0  # about what the design solve leaves behind in a run
        outs[b] = prob.solve(data, "clarabel", options=CLARABEL_FIRST, backend=b)
    for out in outs.values():
        assert out.status == "optimal" and certify(struct, out.solution, data).certified
    d, c = outs["direct"].solution, outs["cvxpy"].solution
    assert d.gamma == pytest.approx(c.gamma, rel=1e-5)
    assert d.F == pytest.approx(c.F, rel=1e-5)
    assert outs["direct"].backend == "direct" and outs["cvxpy"].backend == "cvxpy"


@pytest.mark.slow
@pytest.mark.parametrize("method", ["lk", "augmented"])
def test_split_form_and_scaling_give_the_textbook_optimum(method: str) -> None:
    """The split LMIs (shared cost block + order-2nz vertex blocks) and the internal scaling
    are exact reformulations: the textbook problem's gamma, and a certified gain."""
    struct, data, s = pendulum_step_data(method)
    gammas = {}
    for form, scaling in (("kothare", "none"), ("split", "none"), ("split", "dare")):
        prob = KothareProblem(struct, form=form, scaling=scaling)
        prob.gamma_hint = 10.0
        out = prob.solve(data, "clarabel", options=CLARABEL_FIRST)
        for _ in range(2):  # once more with its own hint, as steps do
            if out.solution is not None:
                out = prob.solve(data, "clarabel", options=CLARABEL_FIRST)
        assert out.solution is not None, (form, scaling, out.status)
        assert certify(struct, out.solution, data).certified, (form, scaling)
        gammas[(form, scaling)] = out.solution.gamma * s ** 2
    ref = gammas[("kothare", "none")]
    for key, g in gammas.items():
        assert g == pytest.approx(ref, rel=1e-4), key
    # smaller cones: the split vertex cones have order 2 nz (L-K: also the delayed term)
    dims = {f: KothareProblem(struct, form=f).problem.get_problem_data(cp.CLARABEL)[0]["dims"]
            for f in ("kothare", "split")}
    assert max(dims["split"].psd) < max(dims["kothare"].psd)


def test_state_scaling_falls_back_to_ones_when_the_dare_has_no_solution() -> None:
    ctrl = HFTPC(load_scenario_text(SERVO_LIKE.replace("REMEDY", "true")), design=False)
    bad = build_vertex_set(ctrl.model, (1,))  # servo2: eigenvalue 1 uncontrollable
    assert np.allclose(state_scaling(lmi_structure(ctrl.model, bad)), 1.0)
    good = build_vertex_set(ctrl.model, (0,))
    d = state_scaling(lmi_structure(ctrl.model, good))
    assert d.shape == (3,) and np.all(d > 0) and np.isclose(np.prod(d), 1.0)
