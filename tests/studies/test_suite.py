"""Test sets and `suite`: loading, known answers, outcome and report on tiny problems."""

from __future__ import annotations

import json
import math
import textwrap

import numpy as np
import pytest
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.errors import InputError
from hftpc_bench.spec.testsets import Known, load_testset, set_names
from hftpc_bench.studies.suite import build_report, run_suite

from ..conftest import SCENARIOS


@pytest.mark.slow
def test_shipped_sets_load():
    assert {"literature", "random", "seed"} <= set(set_names())
    lit = load_testset("literature")
    assert len(lit.problems) >= 5 and all(p.provenance for p in lit.problems)
    assert sum(len(p.known) for p in lit.problems) >= 10
    rnd = load_testset("random")
    assert len(rnd.problems) >= 40
    tags = [p.tags for p in rnd.problems]
    assert {t["delay"] for t in tags} == {"none", "state", "input"}
    assert min(t["n"] for t in tags) >= 2 and max(t["n"] for t in tags) <= 8
    assert {t["plant"] for t in tags} == {"random", "switching", "adversarial"}
    # reproducible from the seed alone
    assert [p.text for p in load_testset("random").problems] == [p.text for p in rnd.problems]
    assert len(load_testset("seed").problems) == 4


@pytest.mark.slow
def test_fault_set_covers_the_fault_kinds_on_the_three_systems():
    """scenarios/sets/faults (docs/benchmark-sets.md): >= 12 problems, each with what it tests
    and its source; every kind of fault the issue names, on the arm, pendulum and process."""
    from hftpc_bench.spec.scenario import load_scenario_text

    fs = load_testset("faults")
    assert len(fs.problems) >= 12
    kinds, plants = set(), set()
    for p in fs.problems:
        assert p.provenance and p.note
        sc = load_scenario_text(p.text, file=p.id)
        plants.add(sc.plant.kind)
        for f in sc.faults:
            kinds.add((f.target, f.kind))
            loe_max = float(sc.model.loe_max[f.index]) if f.target == "actuator" else 0.0
            if f.kind == "loe" and f.magnitude > loe_max + 1e-9:
                kinds.add(("actuator", "beyond_loe_max"))
    assert {("actuator", k) for k in ("loe", "intermittent", "bias", "stuck")} <= kinds
    assert {("sensor", "drift"), ("sensor", "freeze"), ("actuator", "beyond_loe_max")} <= kinds
    assert {"hybrid_actuator_arm", "cart_pendulum", "linear"} <= plants


@pytest.mark.slow
def test_random_problems_are_open_loop_unstable():
    from hftpc_bench.spec.scenario import load_scenario_text

    for p in load_testset("random").problems[:9]:
        sc = load_scenario_text(p.text)
        A = np.asarray(sc.model.modes[0].A)
        assert np.abs(np.linalg.eigvals(A)).max() > 1.0
        assert len(sc.model.modes[0].vertices) == p.tags["L"]


def test_known_answer_check():
    k = Known("gamma0", "hftpc", (2.0,), 1e-3, 0.0, "", "")
    assert k.check(2.0015)[0] and not k.check(2.003)[0] and not k.check(None)[0]
    f = Known("F0", "hftpc", (1.0, -2.0), 0.0, 0.01, "", "")
    assert f.check([1.005, -1.995])[0] and not f.check([1.0])[0]


TINY = textwrap.dedent("""\
    name: NAME
    Ts: 0.1
    steps: 30
    model:
      modes:
        - A: [[1.0, 0.1], [0.0, 0.9]]
          B: [[0.0], [0.0787]]
          C: [[1.0, 0.0], [0.0, 1.0]]
          vertices:
            - {A: [[1.0, 0.1], [0.0, 0.99]]}
            - {A: [[1.0, 0.1], [0.0, 0.0]]}
      weights: {Q0: [[1.0, 0.0], [0.0, 0.0]], R0: 2.0e-5}
      bounds: {u_max: [2.0]}
    plant: {kind: linear, uncertainty: {kind: random}}
    initial: {x0: [X0, 0.0], x0_hat: [X0, 0.0]}
    observer: {design: measured_state, estimate: none}
    controllers: {hftpc: {fault_corners: false, compensate: false}}
    metrics: {band_abs: 0.05, band_rel: 0.0}
    """)


def _tiny_set(tmp_path, known_gamma: float = 33.887):
    for name, x0 in (("tiny_a", "1.0"), ("tiny_b", "0.5")):
        (tmp_path / f"{name}.yaml").write_text(TINY.replace("NAME", name).replace("X0", x0))
    (tmp_path / "set.yaml").write_text(textwrap.dedent(f"""\
        name: tiny
        controllers: [qp-mpc, robust-qp-mpc, hftpc]
        problems:
          - file: tiny_a.yaml
            provenance: "Kothare 1996 ex. 1, constrained, shortened"
            known:
              - {{quantity: gamma0, value: {known_gamma}, rtol: 1.0e-3}}
              - {{quantity: max_abs_u, value: 2.0, atol: 1.0e-3}}
          - {{file: tiny_b.yaml, provenance: "half the initial state"}}
        """))
    return tmp_path / "set.yaml"


@pytest.mark.slow
def test_suite_on_two_tiny_problems(tmp_path):
    ts = load_testset(_tiny_set(tmp_path))
    out = run_suite(ts, workers=1, out=tmp_path / "out", figures=True)
    rep = json.loads((out.out_dir / "report.json").read_text())
    assert rep["n_problems"] == 2 and set(rep["controllers"]) == {"qp-mpc", "robust-qp-mpc",
                                                                   "hftpc"}
    # gamma(0) of the constrained example does not depend on the shortened run
    checks = {k["quantity"]: k for k in rep["known_answers"]}
    assert checks["gamma0"]["pass"] and abs(checks["gamma0"]["measured"] - 33.887) < 0.04
    assert checks["max_abs_u"]["pass"]
    for c, s in rep["per_controller"].items():
        assert s["problems"] == 2 and 0 <= s["success_rate"] <= 1, c
    for p, ratios in rep["step_time_ratios"].items():  # the best controller has ratio 1
        finite = [v for v in ratios.values() if v is not None]
        assert not finite or math.isclose(min(finite), 1.0), p
    md = (out.out_dir / "report.md").read_text()
    assert "Known answers: 2 of 2 pass" in md and "success rate" in md
    assert (out.out_dir / "figures" / "profile_cost.png").stat().st_size > 1000


def test_failures_are_listed_with_reasons():
    from hftpc_bench.spec.testsets import Problem, TestSet

    ts = TestSet("t", "", "t.yaml", ("a", "b"), (Problem("p", "", "f", "x", ("a", "b")),))
    rows = [{"problem": "p", "controller": "a", "success": True, "step_ms_median": 2.0,
             "cost": 4.0},
            {"problem": "p", "controller": "b", "success": False, "step_ms_median": 1.0,
             "cost": 1.0, "reasons": "run diverged"}]
    rep = build_report(ts, rows)
    assert rep["failures"] == [{"problem": "p", "controller": "b", "reasons": "run diverged"}]
    assert rep["step_time_ratios"]["p"] == {"a": 1.0, "b": math.inf}
    assert rep["per_controller"]["a"]["success_rate"] == 1.0
    assert rep["commonly_solved"] == 0


def test_bad_set_file_names_its_line(tmp_path):
    path = _tiny_set(tmp_path)
    path.write_text(path.read_text().replace("quantity: gamma0", "quantity: gamma_zero"))
    with pytest.raises(InputError) as info:
        load_testset(path)
    assert info.value.line == 7
    res = CliRunner().invoke(app, ["suite", str(tmp_path / "nothing-here")])
    assert res.exit_code == 2 and "unknown test set" in res.output


@pytest.mark.slow
def test_seed_set_references_the_shipped_scenarios():
    seed = load_testset("seed")
    files = {p.file for p in seed.problems}
    assert files == {str((SCENARIOS / f"{n}.yaml").resolve()) for n in
                     ("fuzzy_pendulum", "hybrid_arm", "switched_process", "servo_network")}


def _rows(**succ):
    """Rows of two problems p, q for the controllers given as name=(p ok, q ok)."""
    rows = []
    for c, oks in succ.items():
        for pid, ok, ms, cost in (("p", oks[0], 2.0, 4.0), ("q", oks[1], 1.0, 1.0)):
            rows.append({"problem": pid, "controller": c, "success": ok, "Ts_ms": 100.0,
                         "step_ms_median": ms * (1 + (c == "b")), "cost": cost,
                         "reasons": "" if ok else "run diverged"})
    return rows


def test_sgm_is_over_every_problem_with_failures_at_the_budget():
    """qpbenchmark's rule: the same problems for every controller, a failure at the budget
    (step time at Ts = 100 ms, cost at 10 x the best success), one denominator (every
    problem of the set) for the success rate and the profiles."""
    from hftpc_bench.spec.testsets import Problem, TestSet

    ts = TestSet("t", "", "t.yaml", ("a", "b"), (Problem("p", "", "f", "x", ("a", "b")),
                                                 Problem("q", "", "f", "x", ("a",))))
    rows = [r for r in _rows(a=(True, True), b=(True, False)) if not (
        r["problem"] == "q" and r["controller"] == "b")]  # b was not run on q
    rep = build_report(ts, rows)
    a, b = rep["per_controller"]["a"], rep["per_controller"]["b"]
    assert a["sgm_problems"] == b["sgm_problems"] == 2  # the same set for both
    assert a["success_rate"] == 1.0 and b["success_rate"] == 0.5  # b: 1 of 2, not 1 of 1
    assert b["not_run"] == 1 and b["sgm_failures_at_budget"] == 1
    # b on q at the budget: 100 ms / 1 ms best, cost 10 x best
    assert rep["step_time_ratios_at_budget"]["q"]["b"] == pytest.approx(100.0)
    assert rep["cost_ratios_at_budget"]["q"]["b"] == pytest.approx(10.0)
    assert rep["step_time_ratios"]["q"].get("b", math.inf) == math.inf  # profile: never
    from hftpc_bench.evaluation.timing import shifted_geometric_mean
    assert b["sgm_step_time_ratio"] == pytest.approx(shifted_geometric_mean([2.0, 100.0]))
    assert "fewer than 10" in rep["sgm_warning"]
    from hftpc_bench.studies.suite import markdown

    md = markdown(rep)
    assert "(n = 2)" in md and "fewer than 10" in md


def test_a_wrong_known_answer_is_a_failure():
    """A task whose known answer fails is not a success, whatever its closed loop did."""
    from hftpc_bench.spec.testsets import Problem, TestSet

    k = Known("gamma0", "a", (2.0,), 1e-3, 0.0, "", "")
    ts = TestSet("t", "", "t.yaml", ("a", "b"),
                 (Problem("p", "", "f", "x", ("a", "b"), known=(k,)),))
    rows = [r for r in _rows(a=(True, True), b=(True, True)) if r["problem"] == "p"]
    rows[0]["known_values"] = {"gamma0": 2.5}
    rep = build_report(ts, rows)
    assert rep["per_controller"]["a"]["success_rate"] == 0.0
    assert rep["per_controller"]["b"]["success_rate"] == 1.0
    assert rep["failures"][0]["controller"] == "a"
    assert "known answer gamma0 wrong" in rep["failures"][0]["reasons"]
    assert rep["step_time_ratios"]["p"] == {"a": math.inf, "b": 1.0}


def test_converging_after_a_fault_in_the_initial_transient_counts_as_converged():
    """A fault during the swing-up ends the initial phase (convergence_time_s is None): the
    run converged if it entered the band for good after the fault (the faults set's
    pendulum problems, the seed pendulum)."""
    from hftpc_bench.spec.scenario import load_scenario
    from hftpc_bench.studies.suite import _reasons

    sc = load_scenario(SCENARIOS / "fuzzy_pendulum.yaml")
    base = {"run_status": "ok", "metrics": {"convergence_time_s": None, "max_violation": 0.0}}
    assert "not converged into the band" in _reasons(base, sc)
    after = {"run_status": "ok",
             "metrics": {"convergence_time_s": None, "convergence_time_faulty_s": 8.5,
                         "max_violation": 0.0}}
    assert "not converged into the band" not in _reasons(after, sc)
