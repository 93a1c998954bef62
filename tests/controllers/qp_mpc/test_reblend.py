"""qp-mpc on T-S models: the blended prediction rebuilt or reused (`reblend_tolerance`)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from typer.testing import CliRunner

from hftpc_bench.backends.qp_solve import solve_qp
from hftpc_bench.cli import app
from hftpc_bench.controllers.qp_mpc import controller as Q
from hftpc_bench.controllers.qp_mpc.problem import build_qp
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.errors import InputError
from hftpc_bench.model.records import Switching
from hftpc_bench.model.systems import blend_modes
from hftpc_bench.spec.scenario import load_scenario, load_scenario_text
from tests.scenario_text import MINIMAL

from ...conftest import SCENARIOS
from .qp_problems import context, make_mode, make_model, scenario_with

# ------------------------------------------------------------------ re-blending


def fuzzy_model():
    r1 = make_mode([[1.0, 0.1], [0.0, 0.9]], [[0.0], [0.1]], [[1.0, 0.0]], name="r1")
    r2 = make_mode([[1.0, 0.1], [0.4, 0.7]], [[0.0], [0.15]], [[1.0, 0.0]], name="r2",
                   c=[0.0, 0.01])
    return make_model([r1, r2], np.eye(2), 0.1, u_min=[-1.0], u_max=[1.0],
                      y_min=[-2.0], y_max=[2.0], switching=Switching(kind="fuzzy"))


def membership(x: np.ndarray) -> np.ndarray:
    h1 = 1.0 / (1.0 + np.exp(-4.0 * x[0]))
    return np.array([h1, 1.0 - h1])


def fuzzy_loop(ctl: Q.QPMPC, model, steps: int, exact: bool = False):
    """The T-S plant with the controller's own rules; `exact`: each step's QP from scratch
    (build_qp at the step's blended model, solved cold by DAQP) instead of the controller."""
    x, u = np.array([0.8, -0.2]), np.zeros(1)
    us, results = [], []
    for k in range(steps):
        w = membership(x)
        mode = blend_modes(model.modes, w)
        if exact:
            qp = build_qp(model, mode, x, np.zeros(1), np.zeros((1, 1)), u, ctl.settings)
            u = solve_qp(qp, "daqp").x[:1]
        else:
            res = ctl.step(context(model, [x], u_prev=u, weights=w, k=k))
            assert res.status == "optimal"
            results.append(res)
            u = res.u
        x = mode.A @ x + mode.B @ u + mode.c
        us.append(u)
    return np.array(us), results


@pytest.mark.slow
def test_zero_tolerance_rebuilds_every_step_like_the_exact_path() -> None:
    model = fuzzy_model()
    ctl = Q.QPMPC(scenario_with(model, horizon=8, reblend_tolerance=0.0, warm_start=False))
    us, results = fuzzy_loop(ctl, model, 40)
    ref, _ = fuzzy_loop(ctl, model, 40, exact=True)
    assert np.allclose(us, ref, rtol=1e-9, atol=1e-12)
    assert not any(r.info["prediction_reused"] for r in results)
    d = ctl.describe()
    assert d["reblend_tolerance"] == 0.0 and d["blended_rebuilds"] == 40
    assert d["blended_steps"] == 40 and "each step" in d["model_update"]


def solve_at(model, weights, x, settings) -> np.ndarray:
    qp = build_qp(model, blend_modes(model.modes, np.asarray(weights)), x, np.zeros(1),
                    np.zeros((1, 1)), np.zeros(1), settings)
    return solve_qp(qp, "daqp").x[:1]


@pytest.mark.slow
def test_positive_tolerance_reuses_within_and_rebuilds_beyond_it() -> None:
    model = fuzzy_model()
    ctl = Q.QPMPC(scenario_with(model, horizon=8, reblend_tolerance=0.05, warm_start=False))
    x = np.array([[0.6, -0.3]])
    built_at = [0.30, 0.70]
    # (weights, reused?, prediction's weights): measured from the last rebuild, not the
    # previous step: 0.33 and 0.34 are within 0.05 of 0.30, 0.36 is not
    plan = [([0.30, 0.70], False, [0.30, 0.70]), ([0.33, 0.67], True, built_at),
            ([0.34, 0.66], True, built_at), ([0.36, 0.64], False, [0.36, 0.64]),
            ([0.32, 0.68], True, [0.36, 0.64]), ([1.0, 0.0], False, [1.0, 0.0]),
            ([0.98, 0.02], True, [1.0, 0.0])]
    for k, (w, reused, at) in enumerate(plan):
        res = ctl.step(context(model, x, weights=w, k=k))
        assert res.status == "optimal" and res.info["prediction_reused"] is reused, (k, w)
        assert np.allclose(res.u, solve_at(model, at, x, ctl.settings), rtol=1e-9,
                           atol=1e-12), (k, w)
        assert res.vertex_set == ("r1" if at == [1.0, 0.0] else "blend")
    d = ctl.describe()
    assert d["reblend_tolerance"] == 0.05 and "0.05" in d["model_update"]
    assert d["blended_rebuilds"] == 2  # the rule vertex uses r1's own constant prediction
    assert d["blended_steps"] == 5
    ctl.reset()  # a new run forgets the last prediction and starts its counters again
    assert not ctl.step(context(model, x, weights=[0.33, 0.67])).info["prediction_reused"]
    assert ctl.describe()["blended_rebuilds"] == 1


def test_switched_models_do_not_reuse() -> None:
    m1 = make_mode([[1.0, 0.1], [0.0, 0.9]], [[0.0], [0.1]], [[1.0, 0.0]], name="a")
    m2 = make_mode([[0.8, 0.2], [0.0, 1.05]], [[0.05], [0.2]], [[1.0, 0.0]], name="b")
    model = make_model([m1, m2], np.eye(2), 0.1, u_min=[-1.0], u_max=[1.0],
                       switching=Switching(kind="schedule"))
    ctl = Q.QPMPC(scenario_with(model, horizon=6))
    res = ctl.step(context(model, [[0.6, -0.3]], weights=[0.0, 1.0]))
    assert res.vertex_set == "b" and res.info["prediction_reused"] is False
    assert ctl.describe()["model_update"] == "matrices built once per mode"


def test_negative_tolerance_is_refused() -> None:
    with pytest.raises(ValueError, match="reblend_tolerance"):
        Q.QPMPC(scenario_with(fuzzy_model(), reblend_tolerance=-1e-3))


# ------------------------------------------------------------------ scenario key


def test_scenario_key_default_value_and_negative_value() -> None:
    assert load_scenario_text(MINIMAL).settings_of("qp-mpc").reblend_tolerance == 1e-2
    assert QPMPCSettings().reblend_tolerance == 1e-2
    good = MINIMAL + "controllers:\n  qp-mpc: {reblend_tolerance: 0}\n"
    assert load_scenario_text(good).settings_of("qp-mpc").reblend_tolerance == 0.0
    text = MINIMAL + "controllers:\n  qp-mpc: {reblend_tolerance: -0.01}\n"
    with pytest.raises(InputError) as info:
        load_scenario_text(text, file="bad.yaml")
    e = info.value
    assert e.key == "controllers.qp-mpc.reblend_tolerance"
    assert e.line == len(text.splitlines())
    assert "reblend_tolerance must be >= 0" in str(e) and "-0.01" in str(e)
    with pytest.raises(InputError, match="finite"):
        load_scenario_text(MINIMAL + "controllers:\n  qp-mpc: {reblend_tolerance: .nan}\n")


@pytest.mark.parametrize("section", ["hftpc", "hftpc-offline"])
def test_the_lmi_controllers_take_the_same_key(section: str) -> None:
    sc = load_scenario_text(MINIMAL + f"controllers:\n  {section}: {{reblend_tolerance: 0}}\n")
    settings = sc.settings_of("hftpc") if section == "hftpc" else sc.settings_of("hftpc-offline")
    assert settings.reblend_tolerance == 0.0
    text = MINIMAL + f"controllers:\n  {section}: {{reblend_tolerance: -0.5}}\n"
    with pytest.raises(InputError) as info:
        load_scenario_text(text, file="bad.yaml")
    assert info.value.key == f"controllers.{section}.reblend_tolerance"
    assert "must be >= 0" in str(info.value)


def test_cli_validate_rejects_a_negative_tolerance(tmp_path) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text(MINIMAL + "controllers:\n  qp-mpc:\n    reblend_tolerance: -1\n")
    res = CliRunner().invoke(app, ["validate", "--no-design", str(bad)])
    assert res.exit_code == 2
    assert "key 'controllers.qp-mpc.reblend_tolerance'" in res.output
    assert "must be >= 0" in res.output and "Traceback" not in res.output


@pytest.mark.slow
def test_pendulum_default_reuses_most_steps(monkeypatch) -> None:
    from hftpc_bench.loop.closed_loop import simulate_controller

    sc = dataclasses.replace(load_scenario(SCENARIOS / "fuzzy_pendulum.yaml"), steps=120)
    made = []
    init = Q.QPMPC.__init__

    def spy(self, *args, **kwargs):
        init(self, *args, **kwargs)
        made.append(self)

    monkeypatch.setattr(Q.QPMPC, "__init__", spy)
    run = simulate_controller(sc, "qp-mpc")
    assert run.status == "ok" and not run.frame()["failed"].any()
    d = made[-1].describe()
    assert d["reblend_tolerance"] == 1e-2
    assert 0 < d["blended_rebuilds"] < 120 // 2
