"""The direct DAQP route (backends/qp_direct.py) against qpsolvers' DAQP on the same QPs, and
the QP controllers' inputs by either route."""

from __future__ import annotations

import numpy as np
import pytest
import qpsolvers

from hftpc_bench.backends.qp_direct import PreparedDAQP, prepared_qp
from hftpc_bench.backends.qp_solve import as_sparse, solve_qp
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.model.records import with_settings
from hftpc_bench.spec.build import load_scenario
from hftpc_bench.spec.shipped import resolve_shipped


def _random_qp(rng: np.random.Generator, n: int = 12, rows: int = 6) -> qpsolvers.Problem:
    M = rng.standard_normal((n, n))
    G = rng.standard_normal((rows, n))
    return qpsolvers.Problem(M @ M.T + n * np.eye(n), rng.standard_normal(n) * 5, G,
                             np.abs(rng.standard_normal(rows)), None, None,
                             -np.ones(n), np.ones(n))


@pytest.mark.parametrize("with_rows", [True, False])
def test_the_prepared_problem_solves_what_qpsolvers_solves(with_rows: bool) -> None:
    rng = np.random.default_rng(7)
    qp = _random_qp(rng)
    if not with_rows:
        qp = qpsolvers.Problem(qp.P, qp.q, None, None, None, None, qp.lb, qp.ub)
    prep = prepared_qp("daqp", qp, {})
    assert isinstance(prep, PreparedDAQP)
    active = 0
    for _ in range(15):  # a sequence of steps: new q and h, the workspace kept
        qp.q = rng.standard_normal(qp.P.shape[0]) * 20
        if with_rows:
            qp.h = rng.standard_normal(qp.G.shape[0])
        ref = solve_qp(qp, "daqp")
        got = prep.solve(qp)
        # both find no solution, or the same one (qpsolvers passes no DAQP status word on:
        # "failed" there, "infeasible" by the direct route's exit flag)
        assert (ref.x is None) == (got.x is None)
        if ref.x is None:
            continue
        assert np.max(np.abs(got.x - ref.x)) < 1e-9
        assert got.obj == pytest.approx(ref.obj, rel=1e-9, abs=1e-9)
        assert got.iterations >= 0 and got.solve_time_s > 0
        active += int(np.any(np.isclose(np.abs(got.x), 1.0)))
    assert active > 0  # the bounds were active on some of the steps


def test_an_infeasible_qp_is_infeasible_and_sparse_or_other_backends_have_no_route() -> None:
    # x_0 <= -2 with -1 <= x_0: no solution
    qp = qpsolvers.Problem(np.eye(2), np.zeros(2), np.array([[1.0, 0.0]]), np.array([-2.0]),
                           None, None, -np.ones(2), np.ones(2))
    out = prepared_qp("daqp", qp, {}).solve(qp)
    assert out.x is None and out.status == "infeasible"
    assert prepared_qp("osqp", qp, {}) is None
    assert prepared_qp("daqp", as_sparse(qp), {}) is None


@pytest.mark.parametrize(("scenario", "controller"), [("hybrid_arm", "qp-mpc"),
                                                      ("switched_process", "robust-qp-mpc")])
def test_the_controllers_inputs_are_the_same_by_either_route(scenario: str,
                                                             controller: str) -> None:
    sc = load_scenario(resolve_shipped(scenario))
    frames = {}
    for route in ("auto", "qpsolvers"):
        run = simulate_controller(with_settings(sc, controller, qp_route=route), controller,
                                  steps=40)
        assert run.info is not None and run.info.route == (
            "direct" if route == "auto" else "qpsolvers")
        frames[route] = run.frame()
    u = [c for c in frames["auto"].columns if c.startswith("u_")]
    a, b = frames["auto"][u].to_numpy(), frames["qpsolvers"][u].to_numpy()
    assert (frames["auto"]["status"] == "optimal").all()
    assert np.max(np.abs(a - b)) < 1e-9


def test_an_exception_in_daqp_is_a_failed_result_and_the_next_call_sets_up_afresh() -> None:
    qp = qpsolvers.Problem(np.eye(2), np.array([-2.0, 0.0]), None, None, None, None,
                           -np.ones(2), np.ones(2))
    prep = prepared_qp("daqp", qp, {})
    assert np.allclose(prep.solve(qp).x, [1.0, 0.0])
    real = prep._model

    class Boom:
        def update(self, **kwargs):
            raise RuntimeError("boom")

    prep._model = Boom()
    out = prep.solve(qp)
    assert out.x is None and out.status == "failed" and out.error == "RuntimeError: boom"
    prep._model = real
    assert np.allclose(prep.solve(qp).x, [1.0, 0.0])  # set up again, solved
