"""QP-MPC: the block-wise prediction against a plain construction; T-S re-blending."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla
from typer.testing import CliRunner

from hftpc_bench.cli import app
from hftpc_bench.controllers.qp_mpc import controller as Q
from hftpc_bench.controllers.qp_mpc.settings import QPMPCSettings
from hftpc_bench.errors import InputError
from hftpc_bench.model.records import Switching
from hftpc_bench.model.systems import augment_cols, blend_modes, delay_augment
from hftpc_bench.spec.scenario import load_scenario, load_scenario_text
from tests.spec.test_scenario import MINIMAL

from .conftest import SCENARIOS
from .qp_problems import context, make_mode, make_model, scenario_with

# ------------------------------------------------------------------ prediction matrices


def reference_prediction(model, mode, settings: QPMPCSettings) -> dict[str, np.ndarray]:
    """docs/formulations.md section 7 written out densely: powers, block_diag, kron, row loops."""
    N, n, m = settings.horizon, mode.n, mode.m
    d_max = model.delay.d_max
    d = model.delay.nominal if d_max else 0
    Abar, Bbar = delay_augment(np.asarray(mode.A), np.asarray(mode.Ad), np.asarray(mode.B),
                               d, d_max)
    nz = Abar.shape[0]
    power = [np.linalg.matrix_power(Abar, i) for i in range(N + 1)]
    Phi = np.vstack(power[1:])
    Gamma = np.zeros((nz * N, m * N))
    for i in range(N):  # z_{i+1}
        for j in range(i + 1):  # u_j
            Gamma[i * nz:(i + 1) * nz, j * m:(j + 1) * m] = power[i - j] @ Bbar
    Gamma_o = np.vstack([sum(power[:i + 1])[:, :n] for i in range(N)])
    Qt = np.zeros((nz, nz))
    Qt[:n, :n] = model.Q0
    R0 = np.asarray(model.R0, float)
    P = sla.solve_discrete_are(Abar, Bbar, Qt, R0)
    P = 0.5 * (P + P.T)
    Qbar = sla.block_diag(*([Qt] * (N - 1) + [P]))
    Rbar = np.kron(np.eye(N), R0)
    H = Gamma.T @ Qbar @ Gamma + Rbar
    if settings.du_weight > 0:
        D = np.eye(m * N) - np.eye(m * N, k=-m)
        H = H + settings.du_weight * D.T @ D
    H = 0.5 * (H + H.T)
    # constraint rows: finite entries of mixed input bounds, then y <= y_max, then y >= y_min
    b = model.bounds
    E, c = np.asarray(mode.E), np.asarray(mode.c)
    rows, hw, h0 = [], [], []
    for bound, sign in ((np.tile(b.u_min, N), -1.0), (np.tile(b.u_max, N), 1.0)):
        if not np.all(np.isfinite(bound)):
            for j in np.flatnonzero(np.isfinite(bound)):
                rows.append(sign * np.eye(m * N)[j])
                hw.append(np.zeros(nz + m))
                h0.append(sign * bound[j])
    Cbig = np.kron(np.eye(N), augment_cols(np.asarray(mode.C), d_max))
    CG, CP, CO = Cbig @ Gamma, Cbig @ Phi, Cbig @ Gamma_o
    for bound, sign in ((np.tile(b.y_max, N), 1.0), (np.tile(b.y_min, N), -1.0)):
        for i in np.flatnonzero(np.isfinite(bound)):
            g = sign * CG[i]
            norm = np.linalg.norm(g)
            assert norm > 1e-9, "the reference does not handle output rows no input moves"
            rows.append(g / norm)
            hw.append(-sign * np.concatenate([CP[i], CO[i] @ E]) / norm)
            h0.append(sign * (bound[i] - CO[i] @ c) / norm)
    return {"Phi": Phi, "Gamma": Gamma, "Gamma_o": Gamma_o, "Qbar": Qbar, "Rbar": Rbar,
            "H": H, "GQ": Gamma.T @ Qbar, "G": np.array(rows), "Hw": np.array(hw),
            "h0": np.array(h0)}


def assert_prediction_matches(pred: Q.Prediction, ref: dict[str, np.ndarray]) -> None:
    got = {"Phi": pred.Phi, "Gamma": pred.Gamma, "Gamma_o": pred.Gamma_o, "Qbar": pred.Qbar,
           "Rbar": pred.Rbar, "H": pred.H / pred.scale, "GQ": pred.GQ / pred.scale,
           "G": pred.G, "Hw": pred.Hw, "h0": pred.h0}
    for name, want in ref.items():
        assert got[name].shape == want.shape, name
        tol = 1e-10 * max(1.0, float(np.abs(want).max()))
        assert np.abs(got[name] - want).max() <= tol, name
    assert pred.terminal == "dare"
    assert pred.scale == pytest.approx(1.0 / np.max(np.diag(ref["H"])), rel=1e-12)


def delayed_case():
    rng = np.random.default_rng(7)
    n, m = 3, 2
    A = 0.6 * rng.standard_normal((n, n))
    Ad = 0.2 * rng.standard_normal((n, n))
    mode = make_mode(A, rng.standard_normal((n, m)), [[1.0, 0.0, 0.5], [0.0, 1.0, 0.0]],
                     Ad=Ad, E=rng.standard_normal((n, m)), c=rng.standard_normal(n))
    model = make_model(mode, np.diag([1.0, 0.5, 2.0]), np.diag([0.3, 0.1]),
                       u_min=[-1.0, -np.inf], u_max=[1.0, 2.0], y_min=[-3.0, -np.inf],
                       y_max=[3.0, 1.5], delay=(1, 3))
    return model, mode


def test_fast_prediction_matrices_equal_the_dense_construction_with_delay() -> None:
    model, mode = delayed_case()
    assert model.delay.nominal == 2 and model.delay.d_max == 3  # nz = 12, Ad at x(k-2)
    for settings in (QPMPCSettings(horizon=7), QPMPCSettings(horizon=5, du_weight=0.3)):
        pred = Q.prediction_matrices(model, mode, settings)
        assert pred.nz == 12 and pred.lb is None and pred.ub is not None
        assert_prediction_matches(pred, reference_prediction(model, mode, settings))
        # the block-wise Qbar product is the dense one
        M = np.random.default_rng(1).standard_normal((pred.nz * pred.N, 3))
        assert np.allclose(pred.qbar_times(M), pred.Qbar @ M, rtol=1e-13, atol=1e-13)


@pytest.mark.slow
def test_fast_prediction_matrices_equal_the_dense_construction_blended_pendulum() -> None:
    sc = load_scenario(SCENARIOS / "fuzzy_pendulum.yaml")
    mode = blend_modes(sc.model.modes, np.array([0.37, 0.63]))
    assert mode.name == "blend"
    pred = Q.prediction_matrices(sc.model, mode, sc.settings_of("qp-mpc"), probe_target=False)
    assert pred.nz == 16 and pred.N == 20
    assert_prediction_matches(pred, reference_prediction(sc.model, mode, sc.settings_of("qp-mpc")))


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
            qp = Q.build_qp(model, mode, x, np.zeros(1), np.zeros((1, 1)), u, ctl.settings)
            u = Q.solve_qp(qp, "daqp").x[:1]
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
    qp = Q.build_qp(model, blend_modes(model.modes, np.asarray(weights)), x, np.zeros(1),
                    np.zeros((1, 1)), np.zeros(1), settings)
    return Q.solve_qp(qp, "daqp").x[:1]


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
    ctl.reset()  # a new run forgets the last prediction
    assert not ctl.step(context(model, x, weights=[0.33, 0.67])).info["prediction_reused"]
    assert ctl.describe()["blended_rebuilds"] == 3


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
