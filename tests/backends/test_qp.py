"""The QP backends (backends/qp.py, backends/qp_solve.py): every installed backend on the
same QPs against each other and an independent cvxpy model, and what each record says."""

from __future__ import annotations

import dataclasses
import json
import warnings

import numpy as np
import pytest
from typer.testing import CliRunner

from hftpc_bench.backends.qp import BACKENDS as RECORDS
from hftpc_bench.backends.qp import (
    QPBackend,
    check_qp_solver,
    deterministic_iteration_backends,
    installed_qp_solvers,
    qp_backend,
)
from hftpc_bench.backends.qp_solve import solve_qp
from hftpc_bench.cli import app
from hftpc_bench.controllers.qp_mpc import controller as Q
from hftpc_bench.controllers.qp_mpc.problem import build_qp
from hftpc_bench.errors import UnknownNameError

from ..controllers.qp_mpc.qp_problems import (
    ROOT,
    Case,
    base_scenario,
    close_inputs,
    context,
    cvxpy_mpc,
    feasibility,
    handmade_cases,
    run_loop,
    saturating,
    scenario_cases,
    scenario_with,
)

BACKENDS = installed_qp_solvers()
CASES = scenario_cases() + handmade_cases()


@pytest.mark.slow
@pytest.mark.parametrize("case", CASES, ids=[c.name for c in CASES])
def test_every_backend_and_cvxpy_agree_on_the_first_input(case: Case) -> None:
    if case.saturate:
        case = saturating(case)
    problem = build_qp(case.model, case.mode, case.x_hist, case.fa_hat, case.preview,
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
        out = solve_qp(problem, backend)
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


def test_unknown_solver_lists_the_installed_ones() -> None:
    with pytest.raises(UnknownNameError) as err:
        Q.QPMPC(scenario_with(base_scenario().model, qp_solver="no-such-qp"))
    for name in BACKENDS:
        assert name in str(err.value)
    with pytest.raises(UnknownNameError, match="not installed"):
        Q.QPMPC(scenario_with(base_scenario().model, qp_solver="gurobi"))


@pytest.mark.parametrize("backend", BACKENDS)
def test_warm_start_only_where_used_and_no_warnings(backend: str) -> None:
    sc = scenario_with(base_scenario().model, qp_solver=backend, horizon=10)
    ctl = Q.QPMPC(sc)
    mode = sc.model.modes[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, _, results = run_loop(ctl, sc.model, mode, [1.0, 0.0], 3)
    assert all(r.status == "optimal" for r in results)
    warm = qp_backend(backend).warm_start
    assert [r.info["warm_started"] for r in results] == [False] + [warm] * 2
    assert ctl.describe()["warm_start"] == warm


def test_time_limit_is_passed_where_the_backend_has_one() -> None:
    ctl = Q.QPMPC(scenario_with(base_scenario().model, time_limit_s=0.5))
    assert ctl.options["time_limit"] == 0.5
    assert ctl.describe()["time_limit_option"] == "time_limit"
    assert ctl.step(context(ctl.model, [[1.0, 0.0]])).status == "optimal"
    if "proxqp" in BACKENDS:
        prox = Q.QPMPC(scenario_with(base_scenario().model, qp_solver="proxqp",
                                     time_limit_s=0.5))
        assert not prox.describe()["time_limit_supported"]


# ------------------------------------------------------------------ the registry


@pytest.mark.slow
def test_every_backend_and_cvxpy_agree_on_one_qp_with_every_constraint_kind() -> None:
    """The fast cross-check: delay, offsets, fault, du weight, output and input bounds."""
    case = handmade_cases()[0]
    problem = build_qp(case.model, case.mode, case.x_hist, case.fa_hat, case.preview,
                       case.u_prev, case.settings)
    ref = cvxpy_mpc(case.model, case.mode, case.x_hist, case.fa_hat, case.preview,
                    case.u_prev, case.settings)
    assert ref.status == "optimal"
    scale = max(1.0, float(np.abs(ref.U).max()))
    for backend in BACKENDS:
        out = solve_qp(problem, backend)
        assert out.status == "optimal", (backend, out.status, out.error)
        assert feasibility(problem, out.x) <= 1e-6 * scale, backend
        assert close_inputs(out.x[:case.mode.m], ref.U[0], scale), backend


@pytest.mark.slow
def test_every_installed_backend_has_a_record_whose_options_it_accepts() -> None:
    names = [b.name for b in RECORDS]
    assert len(names) == len(set(names))
    for backend in BACKENDS:
        spec = qp_backend(backend)
        assert spec.name in names, backend
        assert check_qp_solver(backend) == backend
        if spec.time_limit_option is not None:  # the option is accepted where it is named
            opts = {**spec.options, spec.time_limit_option: 1.0}
            qp = build_qp(*_one_qp(), base_scenario().settings_of("qp-mpc"))
            assert solve_qp(qp, backend, options=opts).status == "optimal", backend


def _one_qp():
    sc = base_scenario()
    return (sc.model, sc.model.modes[0], np.array([[1.0, 0.0]]), np.zeros(1),
            np.zeros((1, 1)), np.zeros(1))


def test_a_backend_missing_from_the_table_gets_a_plain_qpsolvers_call() -> None:
    spec = qp_backend("some-future-solver")
    assert spec == QPBackend("some-future-solver")
    assert dict(spec.options) == {} and spec.time_limit_option is None
    assert not spec.warm_start and not spec.sparse and not spec.objective_reported
    assert spec.read_iterations({"info": None}) == -1 and spec.status({}) is None


def test_iteration_counts_and_status_words_are_read_from_the_extras() -> None:
    class Info:
        iter = 7
        status = "solved"

    assert qp_backend("osqp").read_iterations({"info": Info()}) == 7
    assert qp_backend("osqp").status({"info": Info()}) == "solved"
    assert qp_backend("quadprog").read_iterations({"iterations": np.array([4, 0])}) == 4
    assert qp_backend("scs").read_iterations({"iter": 12}) == 12
    assert qp_backend("scs").read_iterations({}) == -1  # a missing key is no count
    assert qp_backend("highs").status({"status": "kInfeasible"}) == "kInfeasible"


def test_the_regress_gate_compares_iterations_of_the_deterministic_backends() -> None:
    from hftpc_bench.studies.regress.deterministic import DETERMINISTIC_ITERATIONS

    assert deterministic_iteration_backends() == {"clarabel", "daqp", "quadprog"}
    assert DETERMINISTIC_ITERATIONS == {"clarabel", "daqp", "quadprog"}


def test_solve_qp_reports_the_backend_objective_only_where_it_is_trusted() -> None:
    qp = build_qp(*_one_qp(), base_scenario().settings_of("qp-mpc"))
    for backend in BACKENDS:
        out = solve_qp(qp, backend)
        assert out.status == "optimal", backend
        assert np.isfinite(out.obj) == qp_backend(backend).objective_reported, backend
        if np.isfinite(out.obj):
            x = out.x
            assert out.obj == pytest.approx(0.5 * x @ qp.P @ x + qp.q @ x, rel=1e-7, abs=1e-12)


# ------------------------------------------------------------------ docs/extending.md


def _doc_example() -> str:
    text = (ROOT / "docs" / "extending.md").read_text()
    section = text.split("## A QP backend", 1)[1].split("\n## ", 1)[0]
    return section.split("```python\n", 1)[1].split("```", 1)[0]


@pytest.mark.slow
def test_the_documented_record_is_the_registry_entry_and_runs(tmp_path) -> None:
    import hftpc_bench.backends.qp as registry

    namespace = vars(registry).copy()
    body = _doc_example()
    exec(body.replace("\nQPBackend(", "\nrecord = QPBackend("), namespace)  # noqa: S102
    record = namespace["record"]
    want = qp_backend(record.name)
    assert dataclasses.replace(record, iterations=want.iterations) == want
    assert record.iterations({"iter": 5}) == want.iterations({"iter": 5}) == 5
    if record.name not in BACKENDS:
        pytest.skip(f"{record.name} is not installed")
    res = CliRunner().invoke(app, ["run", "kothare1996_constrained", "--controller", "qp-mpc",
                                   "--qp-solver", record.name, "--steps", "15", "--no-plots",
                                   "--quiet", "--out", str(tmp_path / "run")])
    assert res.exit_code == 0, res.output
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    design = summary["controllers"]["qp-mpc"]["design"]
    assert design["backend"] == record.name
    assert design["solver_options"] == dict(record.options)
