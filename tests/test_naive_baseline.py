"""benchmarks/naive.py is the same problem as hftpc's (same gamma), and bench compares the
two over the steps both solved only, with the failures apart."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from benchmarks.naive import NaiveHFTPC
from benchmarks.run import naive_comparison
from hftpc_bench.controllers.hftpc.online import HFTPC
from hftpc_bench.loop.closed_loop import simulate_controller
from hftpc_bench.spec.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["validation/kothare1996_constrained", "hybrid_arm"])
def test_naive_baseline_solves_the_same_problem(name: str, monkeypatch) -> None:
    """Both stepped on the same recorded contexts: the same gamma to 1e-3 on every step
    both solve, and the naive one solves the steps hftpc solves."""
    from hftpc_bench.loop import closed_loop as simulate

    sc = load_scenario(ROOT / "scenarios" / f"{name}.yaml")
    contexts = []
    real = simulate.make_controller

    def recorder(ctrl_name, scenario):
        ctrl = real(ctrl_name, scenario)
        step = ctrl.step

        def rec(ctx):
            contexts.append(ctx)
            return step(ctx)

        ctrl.step = rec
        return ctrl

    monkeypatch.setattr(simulate, "make_controller", recorder)
    simulate_controller(sc, "hftpc", steps=12)
    fast, naive = HFTPC(sc), NaiveHFTPC(sc)
    both = 0
    for ctx in contexts:
        a, b = fast.step(ctx), naive.step(ctx)
        if np.isfinite(a.gamma):
            assert np.isfinite(b.gamma), ctx.k  # the naive baseline solves it too
            assert abs(a.gamma - b.gamma) <= 1e-3 * abs(a.gamma), ctx.k
            both += 1
    assert both >= 10


def _row(ms: float, gamma: float, failed: bool = False, status: str = "optimal") -> tuple:
    r = SimpleNamespace(failed=failed, solve_time_s=np.nan if failed else ms / 2e3,
                        gamma=np.nan if failed else gamma, status=status)
    return ms, r


def test_comparison_is_over_the_steps_both_solved() -> None:
    rows = [{"hftpc": _row(1.0, 10.0), "naive": _row(10.0, 10.0)},
            {"hftpc": _row(1.0, 10.0), "naive": _row(30.0, 10.0 * (1 + 2e-4))},
            {"hftpc": _row(1.0, 10.0), "naive": _row(0.5, 0.0, True, "failed_kept_previous")},
            {"hftpc": _row(0.2, 0.0, True, "failed_no_gain"), "naive": _row(20.0, 9.0)}]
    out = naive_comparison(rows)
    assert out["steps"] == 4 and out["common_steps"] == 2
    assert out["ratio_median"] == pytest.approx(20.0)  # median 20 ms / median 1 ms
    assert out["naive_failed"] == 1 and out["naive_failed_steps"] == [3]
    assert out["hftpc_failed"] == 1 and out["hftpc_failed_steps"] == [4]
    assert out["gamma_rel_diff_max"] == pytest.approx(2e-4)
    assert out["gamma_agree_1e-3"] is True
    assert out["naive_status_counts"] == {"failed_kept_previous": 1, "optimal": 3}


def _set_variables(kp, values: dict[str, np.ndarray]) -> None:
    """Give KothareProblem's vector variables the values of the matrices in `values`."""
    for name, M in values.items():
        v, _shape, E = kp.variables[name]
        v.value = M if E is None else (E.T @ M.reshape(-1, order="F")) / E.sum(axis=0)


@pytest.mark.parametrize("method", ["augmented", "lk"])
def test_naive_baseline_and_hftpc_build_the_same_output_blocks(method: str) -> None:
    """The pendulum's faulty vertex set at x(0): the output-bound LMIs of the naive problem
    and of hftpc's textbook-form problem are the same matrices at the same Q, Y, W, Z."""
    from benchmarks.naive import naive_problem
    from hftpc_bench.controllers.hftpc.lmi_problem import KothareProblem
    from tests.controllers.hftpc.lmi_cases import pendulum_step_data

    struct, data, _ = pendulum_step_data(method)
    assert struct.y_rows and struct.lk == (method == "lk")
    kp = KothareProblem(struct, form="kothare")
    kp.set_data(data)
    nb = naive_problem(struct, data, kp.gamma_hint)
    vs, pb = struct.vset, len(struct.y_rows)
    rng = np.random.default_rng(0)

    def spd(k: int) -> np.ndarray:
        G = rng.standard_normal((k, k))
        return G @ G.T + k * np.eye(k)

    values = {"Q": spd(vs.nz), "Y": rng.standard_normal((vs.m, vs.nz)), "Z": spd(pb)}
    if struct.lk:
        values["W"] = spd(vs.nz)
    _set_variables(kp, values)
    for name, M in values.items():
        getattr(nb, name).value = M
    n_out = vs.size + 1  # one block per vertex, then diag(Z) <= 1 - MARGIN: the last ones
    ours, theirs = kp.problem.constraints[-n_out:], nb.problem.constraints[-n_out:]
    order = pb + vs.nz * (2 if struct.lk else 1)
    assert all(c.args[0].shape == (order, order) for c in ours[:-1])
    for a, b in zip(ours, theirs, strict=True):
        A, B = np.asarray(a.args[0].value), np.asarray(b.args[0].value)
        assert A.shape == B.shape and np.abs(A).max() > 0
        assert np.allclose(A, B, rtol=1e-12, atol=1e-12 * np.abs(A).max())
