"""solve_qp (backends/qp_solve.py): one backend call that never raises and whose solution is
checked by us, not only by the backend."""

from __future__ import annotations

import numpy as np
import qpsolvers
import scipy.sparse as spa

from hftpc_bench.backends.qp_solve import FEAS_TOL, as_sparse, max_violation, solve_qp


def box_qp() -> qpsolvers.Problem:
    """min 1/2 |x|^2 - 2 x_0  s.t.  -1 <= x <= 1, x_0 + x_1 <= 0.5: optimum (1, -0.5)."""
    return qpsolvers.Problem(np.eye(2), np.array([-2.0, 0.0]), np.array([[1.0, 1.0]]),
                             np.array([0.5]), None, None, -np.ones(2), np.ones(2))


def test_the_optimum_is_checked_and_returned() -> None:
    out = solve_qp(box_qp(), "daqp")
    assert out.status == "optimal" and np.allclose(out.x, [1.0, -0.5])
    assert out.violation <= FEAS_TOL and out.solve_time_s > 0


def test_an_exception_is_a_failed_result(monkeypatch) -> None:
    def boom(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(qpsolvers, "solve_problem", boom)
    out = solve_qp(box_qp(), "daqp")
    assert out.x is None and out.status == "failed" and out.error == "RuntimeError: boom"


def test_a_solution_the_independent_check_rejects_is_failed(monkeypatch) -> None:
    def liar(problem, solver, initvals=None, **kwargs):
        sol = qpsolvers.Solution(problem)
        sol.found, sol.x = True, np.array([1.0, 1.0])  # breaks x_0 + x_1 <= 0.5
        return sol

    monkeypatch.setattr(qpsolvers, "solve_problem", liar)
    out = solve_qp(box_qp(), "daqp")
    assert out.status == "failed" and "independent check" in out.error
    assert out.violation == 1.5


def test_max_violation_and_the_sparse_copy() -> None:
    qp = box_qp()
    assert max_violation(qp, np.array([1.0, -0.5])) == 0.0
    assert max_violation(qp, np.array([2.0, -2.0])) == 1.0
    assert np.isnan(max_violation(qp, np.array([np.nan, 0.0])))
    sp = as_sparse(qp)
    assert spa.issparse(sp.P) and spa.issparse(sp.G)
    assert np.array_equal(sp.P.toarray(), qp.P) and sp.h is qp.h
